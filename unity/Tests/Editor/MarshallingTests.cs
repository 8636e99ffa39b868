using System;
using System.Collections.Generic;
using System.Runtime.InteropServices;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// Every struct crosses the boundary intact: written by C# and read back by
    /// the plugin (VrpConfig and its VrpPose/VrpVec3/VrpQuat), or written by the
    /// plugin with values the test can predict (VrpStatusInfo, VrpResult,
    /// VrpCvPose through the OpenCV conversion).
    /// </summary>
    [TestFixture]
    public class MarshallingTests
    {
        [Test]
        public void ConfigWithDistinctValuesInEveryFieldRoundTrips()
        {
            using (var ctx = new VrParityContext())
            {
                var c = new VrpConfig();
                c.table_marker_id = 7;
                c.table_marker_size_m = 0.123f;
                c.head_marker_id = 11;
                c.head_marker_size_m = 0.0456f;
                c.world_from_table_marker = TestPoses.Pose(1.5f, -2.25f, 3.125f, new VrpQuat(0.5f, -0.5f, 0.5f, 0.5f));
                var q = new VrpQuat(0.1f, 0.2f, 0.3f, 0f);
                q.w = (float)Math.Sqrt(1 - 0.01 - 0.04 - 0.09);
                c.center_eye_from_head_marker = TestPoses.Pose(-0.01f, 0.02f, 0.07f, q);
                c.method = VrpConstants.VRP_METHOD_PAPER;
                c.sample_count = 321;
                ctx.Config = c;
                var back = ctx.Config;
                Assert.AreEqual(7, back.table_marker_id);
                Assert.AreEqual(0.123f, back.table_marker_size_m);
                Assert.AreEqual(11, back.head_marker_id);
                Assert.AreEqual(0.0456f, back.head_marker_size_m);
                AssertPose(c.world_from_table_marker, back.world_from_table_marker);
                AssertPose(c.center_eye_from_head_marker, back.center_eye_from_head_marker);
                Assert.AreEqual(VrpConstants.VRP_METHOD_PAPER, back.method);
                Assert.AreEqual(321u, back.sample_count);
                Assert.AreEqual(321u, ctx.Status.samples_required);
            }
        }

        private static void AssertPose(VrpPose expected, VrpPose actual)
        {
            Assert.AreEqual(expected.position.x, actual.position.x, 1e-6);
            Assert.AreEqual(expected.position.y, actual.position.y, 1e-6);
            Assert.AreEqual(expected.position.z, actual.position.z, 1e-6);
            // Renormalised by the plugin: equal within float rounding.
            Assert.AreEqual(expected.rotation.x, actual.rotation.x, 1e-6);
            Assert.AreEqual(expected.rotation.y, actual.rotation.y, 1e-6);
            Assert.AreEqual(expected.rotation.z, actual.rotation.z, 1e-6);
            Assert.AreEqual(expected.rotation.w, actual.rotation.w, 1e-6);
        }

        [Test]
        public void SessionSettingsWithDistinctValuesInEveryFieldRoundTrip()
        {
            using (var ctx = new VrParityContext())
            {
                var s = new VrpSessionSettings
                {
                    max_reprojection_error_px = 1.25,
                    min_marker_width_px = 17.5,
                    max_head_speed_m_s = 0.375,
                    max_head_angular_speed_deg_s = 33.3,
                    target_position_std_error_mm = 0.123456789,
                    target_yaw_std_error_deg = 0.0456,
                    timeout_us = 12345678,
                    camera_latency_us = 87654,
                    min_samples = 7,
                    reject_ambiguous = 1,
                    level_with_gravity = 1,
                };
                ctx.SessionSettings = s;
                Assert.AreEqual(s, ctx.SessionSettings, "f64 fields round-trip exactly");
                // The configuration is a separate struct: setting it keeps the settings.
                ctx.Config = ctx.Config;
                Assert.AreEqual(s, ctx.SessionSettings);
            }
        }

        [Test]
        public void DefaultSessionSettingsAreTheDocumentedOnes()
        {
            var s = VrParityContext.DefaultSessionSettings;
            Assert.AreEqual(1.0, s.max_reprojection_error_px);
            Assert.AreEqual(16.0, s.min_marker_width_px);
            Assert.AreEqual(0.6, s.max_head_speed_m_s);
            Assert.AreEqual(45.0, s.max_head_angular_speed_deg_s);
            Assert.AreEqual(0.5, s.target_position_std_error_mm);
            Assert.AreEqual(0.05, s.target_yaw_std_error_deg);
            Assert.AreEqual(10000000L, s.timeout_us);
            Assert.AreEqual(0L, s.camera_latency_us);
            Assert.AreEqual(10u, s.min_samples);
            Assert.AreEqual(0u, s.reject_ambiguous);
            Assert.AreEqual(0u, s.level_with_gravity, "levelling with gravity is off by default");
            Assert.AreEqual(0u, s.reserved);
            using (var ctx = new VrParityContext())
            {
                Assert.AreEqual(s, ctx.SessionSettings, "a new context starts with the defaults");
            }
        }

        [Test]
        public void InvalidSessionSettingsAreNamedAndKeepTheOldOnes()
        {
            using (var ctx = new VrParityContext())
            {
                var before = ctx.SessionSettings;
                var s = before;
                s.min_samples = 0;
                var e = Assert.Throws<VrParityConfigException>(() => ctx.SessionSettings = s);
                StringAssert.StartsWith("vrp_set_session_settings: ", e.Message);
                StringAssert.Contains("min_samples", e.Message);
                s = before;
                s.camera_latency_us = 3000000;
                e = Assert.Throws<VrParityConfigException>(() => ctx.SessionSettings = s);
                StringAssert.Contains("camera_latency_us", e.Message);
                s = before;
                s.max_head_speed_m_s = double.NaN;
                Assert.Throws<VrParityNotFiniteException>(() => ctx.SessionSettings = s);
                s = before;
                s.reject_ambiguous = 2;
                Assert.Throws<VrParityArgumentException>(() => ctx.SessionSettings = s);
                s = before;
                s.level_with_gravity = 2;
                var flag = Assert.Throws<VrParityArgumentException>(() => ctx.SessionSettings = s);
                StringAssert.Contains("level_with_gravity", flag.Message);
                Assert.AreEqual(before, ctx.SessionSettings);
                ctx.BeginCalibration();
                Assert.Throws<VrParityBusyException>(() => ctx.SessionSettings = before);
            }
        }

        [Test]
        public void StatusDetailsCountRejectionsAndCarryTheStandardErrors()
        {
            using (var ctx = new VrParityContext())
            {
                var d = ctx.StatusDetails;
                Assert.AreEqual(0u, d.has_std_errors);
                Assert.IsNaN(d.position_std_error_mm);
                Assert.IsNaN(d.yaw_std_error_deg);
                Assert.AreEqual(VrpFailureReason.None, d.failure_reason);
                Assert.AreEqual(VrpHint.None, d.hint);
                Assert.AreEqual(0u, d.reserved);

                var config = ctx.Config;
                config.sample_count = 30;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                var settings = ctx.SessionSettings;
                settings.min_samples = 4;
                settings.target_position_std_error_mm = 0; // never converges early: collects all 30
                ctx.SessionSettings = settings;
                ctx.BeginCalibration();
                // Two observations before any VR pose: no VR pose for them.
                ctx.FeedObservation(1, VrpPose.Identity, VrpPose.Identity);
                ctx.FeedObservation(2, VrpPose.Identity, VrpPose.Identity);
                rig.Feed(ctx, 3, 1000000);
                d = ctx.StatusDetails;
                Assert.AreEqual(2UL, d.rejected.no_vr_pose);
                Assert.AreEqual(ctx.Status.samples_without_vr_pose, d.rejected.no_vr_pose);
                Assert.AreEqual(0UL, d.rejected.table_marker_not_seen + d.rejected.head_marker_not_seen + d.rejected.duplicate_id
                    + d.rejected.reprojection_error + d.rejected.marker_too_small + d.rejected.ambiguous + d.rejected.head_moving + d.rejected.marker_not_refined);
                Assert.AreEqual(0u, d.has_std_errors, "3 samples, fewer than min_samples");

                rig.Feed(ctx, 5, 2000000);
                d = ctx.StatusDetails;
                Assert.AreEqual(VrpSessionState.Collecting, ctx.Status.state);
                Assert.AreEqual(1u, d.has_std_errors, "8 samples, more than min_samples");
                Assert.That(d.position_std_error_mm, Is.GreaterThanOrEqualTo(0f).And.LessThan(0.5f));
                Assert.That(d.yaw_std_error_deg, Is.GreaterThanOrEqualTo(0f).And.LessThan(0.05f));
                Assert.AreEqual(VrpFailureReason.None, d.failure_reason);
            }
        }

        [Test]
        public void BlankFramesAreCountedAndHintToShowTheMarkers()
        {
            using (var ctx = new VrParityContext())
            {
                ctx.SetCamera(new CameraModel { width = 64, height = 48, fx = 60, fy = 60, cx = 31.5, cy = 23.5 });
                ctx.BeginCalibration();
                var frame = new byte[64 * 48];
                for (int i = 0; i < 8; i++)
                {
                    ctx.FeedFrame(frame, 64, 48, 64, PixelFormat.Gray8, 1000 * i);
                    ctx.Flush(5000);
                }
                var d = ctx.StatusDetails;
                Assert.AreEqual(8UL, d.rejected.table_marker_not_seen, "a blank frame misses the table marker first");
                Assert.AreEqual(0UL, d.rejected.head_marker_not_seen);
                Assert.AreEqual(VrpHint.ShowMarkers, d.hint);
                ctx.CancelCalibration();
                Assert.AreEqual(VrpHint.None, ctx.StatusDetails.hint, "no hint unless collecting");
                Assert.AreEqual(8UL, ctx.StatusDetails.rejected.table_marker_not_seen, "counts stay until the next begin");
                ctx.BeginCalibration();
                Assert.AreEqual(0UL, ctx.StatusDetails.rejected.table_marker_not_seen, "reset by begin");
            }
        }

        [Test]
        public void ResultWarningsAreThePluginsFlags()
        {
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.sample_count = 12;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                ctx.BeginCalibration();
                rig.Feed(ctx, 12, 0);
                var first = ctx.Result;
                Assert.AreEqual(0u, first.warnings, "consistent samples, default targets");
                Assert.AreEqual(0u, first.reserved);
                Assert.Greater(first.position_std_error_mm, 0f);

                // Targets just below what these samples give (within 4 times): a warning, not a failure.
                var settings = ctx.SessionSettings;
                settings.target_position_std_error_mm = first.position_std_error_mm * 0.5;
                ctx.SessionSettings = settings;
                ctx.BeginCalibration();
                rig.Feed(ctx, 12, 1000000);
                var r = ctx.Result;
                Assert.AreEqual(2UL, r.generation);
                Assert.AreEqual(VrpConstants.VRP_WARNING_PRECISION_NOT_REACHED, r.warnings,
                    "stopped at sample_count short of unreachable targets (±" + r.position_std_error_mm + " mm)");
                CollectionAssert.AreEqual(new[] { Quality.Warnings(r)[0] }, Quality.Warnings(r));
                StringAssert.Contains("precision", Quality.Warnings(r)[0]);

                // Far beyond the targets: the calibration fails, and says why.
                settings.target_position_std_error_mm = first.position_std_error_mm * 0.01;
                ctx.SessionSettings = settings;
                ctx.BeginCalibration();
                Assert.Throws<VrParityCalibrationFailedException>(() => rig.Feed(ctx, 12, 2000000));
                Assert.AreEqual(VrpSessionState.Failed, ctx.Status.state);
                Assert.AreEqual(VrpFailureReason.SpreadTooLarge, ctx.StatusDetails.failure_reason);
                StringAssert.Contains("disagree", ctx.FailureReason);
            }
        }

        [Test]
        public void DefaultConfigIsTheDocumentedOne()
        {
            var c = VrParityContext.DefaultConfig;
            Assert.AreEqual(0, c.table_marker_id);
            Assert.AreEqual(1, c.head_marker_id);
            Assert.AreEqual(0.15f, c.table_marker_size_m);
            Assert.AreEqual(0.08f, c.head_marker_size_m);
            Assert.AreEqual(0.03f, c.center_eye_from_head_marker.position.y);
            Assert.AreEqual(0.07f, c.center_eye_from_head_marker.position.z);
            Assert.AreEqual(1.0, Math.Abs(c.center_eye_from_head_marker.rotation.y), 1e-6);
            Assert.AreEqual(VrpConstants.VRP_METHOD_WORLD_YAW, c.method);
            Assert.AreEqual(30u, c.sample_count);
        }

        [Test]
        public void StatusInfoAndResultCarryPredictableValuesInEveryField()
        {
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.sample_count = 8;
                config.method = VrpConstants.VRP_METHOD_WORLD_YAW;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                ctx.FeedObservation(0, VrpPose.Identity, VrpPose.Identity); // counted, not collected
                ctx.BeginCalibration();
                // Two observations before any VR pose: they cannot be paired.
                ctx.FeedObservation(1, VrpPose.Identity, VrpPose.Identity);
                ctx.FeedObservation(2, VrpPose.Identity, VrpPose.Identity);
                rig.Feed(ctx, 3, 1000000);
                var s = ctx.Status;
                Assert.AreEqual(6UL, s.observations_received);
                Assert.AreEqual(2UL, s.samples_without_vr_pose);
                Assert.AreEqual(3u, s.samples_collected);
                Assert.AreEqual(8u, s.samples_required);
                Assert.AreEqual(VrpSessionState.Collecting, s.state);
                Assert.AreEqual(3f / 8f, s.progress, 1e-6);

                rig.Feed(ctx, 5, 2000000);
                var r = ctx.Result;
                VrpPose pose;
                ulong generation;
                Assert.IsTrue(ctx.TryGetTransform(out pose, out generation));
                Assert.AreEqual(1UL, r.generation);
                Assert.AreEqual(generation, r.generation);
                Assert.AreEqual(pose.position.x, r.world_from_rig.position.x);
                Assert.AreEqual(pose.position.z, r.world_from_rig.position.z);
                Assert.AreEqual(pose.rotation.y, r.world_from_rig.rotation.y);
                Assert.AreEqual(pose.rotation.w, r.world_from_rig.rotation.w);
                Assert.AreEqual(VrpConstants.VRP_METHOD_WORLD_YAW, r.method);
                Assert.AreEqual(8u, r.samples_used + r.samples_rejected);
                Assert.AreEqual(8u, r.samples_used, "consistent samples are not rejected");
                Assert.Less(r.position_residual_rms_mm, 0.5f);
                Assert.Less(r.position_std_error_mm, 0.5f);
                Assert.Less(r.yaw_spread_deg, 0.01f);
                Assert.Less(r.yaw_std_error_deg, 0.01f);
                Assert.Less(r.discarded_tilt_deg, 0.01f);
                Assert.AreEqual(0f, r.floor_tilt_deg);
                double expectedYaw = TestPoses.YawDegrees(TestPoses.Multiply(rig.TrueWorldFromRig.rotation, TestPoses.Conjugate(rig.CurrentWorldFromRig.rotation)));
                Assert.AreEqual(expectedYaw, r.yaw_from_rotation_deg, 0.01);
                // The eye moves by centimetres: whether the trajectory gives a yaw is the plugin's call,
                // but the flag and the value agree.
                Assert.That(r.has_yaw_from_positions == 0u || r.has_yaw_from_positions == 1u);
                if (r.has_yaw_from_positions == 1u)
                {
                    Assert.AreEqual(expectedYaw, r.yaw_from_positions_deg, 1.0);
                }
                Assert.Greater(r.head_motion_m, 0f);
                Assert.Less(r.head_motion_m, 0.1f);
                // No accelerometer readings: the level was not checked (and nothing pretends it was).
                Assert.AreEqual(0u, r.has_level_check);
                Assert.AreEqual(0f, r.level_angle_deg);
                Assert.AreEqual(0u, r.level_readings);
                Assert.AreEqual(0u, r.levelled_with_gravity);
                StringAssert.Contains("not checked", Quality.Level(r));
            }
        }

        [Test]
        public void AccelerometerReadingsGiveTheLevelCheckAndItsWarning()
        {
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.sample_count = 10;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                // The rig's camera is level: true up in its OpenCV frame is -Y. The readings
                // say the world is tilted by 2 degrees about the camera's Z axis, i.e. the table
                // marker (which the virtual up comes from) is mounted 2 degrees off.
                const double tiltDeg = 2.0;
                double a = tiltDeg * Math.PI / 180.0;
                var readings = new VrpAccelSample[80];
                for (int i = 0; i < readings.Length; i++)
                {
                    readings[i] = new VrpAccelSample { timestamp_us = i * 5000L, x = 9.81 * Math.Sin(a), y = -9.81 * Math.Cos(a), z = 0 };
                }
                ctx.FeedAccel(readings, readings.Length);
                ctx.BeginCalibration();
                rig.Feed(ctx, 10, 0);
                var r = ctx.Result;
                Assert.AreEqual(1u, r.has_level_check);
                Assert.AreEqual(tiltDeg, r.level_angle_deg, 1e-3);
                Assert.AreEqual(80u, r.level_readings);
                Assert.AreEqual(0u, r.levelled_with_gravity);
                Assert.IsTrue(Quality.Has(r, VrpConstants.VRP_WARNING_TABLE_MARKER_TILTED));
                Assert.IsTrue(Quality.Warnings(r).Exists(w => w.Contains("2.00° off its virtual twin")), string.Join("; ", Quality.Warnings(r).ToArray()));
                StringAssert.Contains("2.00° off gravity (80 readings)", Quality.Level(r));

                // Levelling on: the result says it levelled.
                var settings = ctx.SessionSettings;
                settings.level_with_gravity = 1;
                ctx.SessionSettings = settings;
                for (int i = 0; i < readings.Length; i++)
                {
                    readings[i].timestamp_us += 1000000L;
                }
                ctx.FeedAccel(readings, readings.Length);
                ctx.BeginCalibration();
                rig.Feed(ctx, 10, 1000000);
                Assert.AreEqual(1u, ctx.Result.levelled_with_gravity);
                Assert.AreEqual(tiltDeg, ctx.Result.level_angle_deg, 1e-3, "the tilt as measured, before levelling");

                // Bad input: named, and nothing fed.
                readings[3].y = double.NaN;
                var e = Assert.Throws<VrParityNotFiniteException>(() => ctx.FeedAccel(readings, 5));
                StringAssert.Contains("readings[3]", e.Message);
                ctx.FeedAccel(readings, 0);
                Assert.Throws<ArgumentOutOfRangeException>(() => ctx.FeedAccel(readings, 81));
            }
        }

        [Test]
        public void OpenCvPoseIsConvertedLikeTheUnityOne()
        {
            // A marker straight ahead, facing the camera: R_cv = diag(1,-1,-1) (rvec = pi about X),
            // which is the identity rotation in Unity convention; t_unity = (x, -y, z).
            double pi = Math.PI;
            var cvTable = VrpCvPose.Create(pi, 0, 0, 0.1, 0.2, 2.0);
            var cvHead = VrpCvPose.Create(pi, 0, 0, -0.3, 0.05, 1.5);
            var unityTable = TestPoses.Pose(0.1f, -0.2f, 2.0f, VrpQuat.Identity);
            var unityHead = TestPoses.Pose(-0.3f, -0.05f, 1.5f, VrpQuat.Identity);
            VrpResult viaCv, viaUnity;
            using (var a = new VrParityContext())
            using (var b = new VrParityContext())
            {
                foreach (var ctx in new[] { a, b })
                {
                    var c = ctx.Config;
                    c.sample_count = 3;
                    ctx.Config = c;
                    ctx.BeginCalibration();
                }
                for (int i = 0; i < 3; i++)
                {
                    long t = 100000 * (i + 1);
                    a.FeedVrPose(t - 1, VrpPose.Identity, VrpPose.Identity);
                    b.FeedVrPose(t - 1, VrpPose.Identity, VrpPose.Identity);
                    a.FeedObservationOpenCv(t, cvTable, cvHead);
                    b.FeedObservation(t, unityTable, unityHead);
                    a.FeedVrPose(t + 1, VrpPose.Identity, VrpPose.Identity);
                    b.FeedVrPose(t + 1, VrpPose.Identity, VrpPose.Identity);
                }
                viaCv = a.Result;
                viaUnity = b.Result;
            }
            AssertPose(viaUnity.world_from_rig, viaCv.world_from_rig);
        }

        private static unsafe VrpCameraConfig GoodCamera()
        {
            var c = new VrpCameraConfig { width = 640, height = 480, fx = 600, fy = 600, cx = 319.5, cy = 239.5, dictionary = VrpConstants.VRP_DICTIONARY_APRILTAG_36H11 };
            for (int i = 0; i < 5; i++)
            {
                c.distortion[i] = 0;
            }
            return c;
        }

        [Test]
        public unsafe void EveryCameraConfigFieldReachesThePluginInItsPlace()
        {
            // One bad field at a time: the plugin's message must name exactly that field,
            // which it can only do if every field sits at the offset C expects.
            using (var ctx = new VrParityContext())
            {
                var good = GoodCamera();
                VrParityException.Check(NativeMethods.vrp_set_camera(ctx.Handle, ref good), ctx.Handle);
                var cases = new List<KeyValuePair<string, VrpCameraConfig>>();
                var c = GoodCamera(); c.width = 0; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.width 0", c));
                c = GoodCamera(); c.height = 20000; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.height 20000", c));
                c = GoodCamera(); c.fx = double.NaN; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.fx", c));
                c = GoodCamera(); c.fy = double.NaN; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.fy", c));
                c = GoodCamera(); c.cx = double.NaN; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.cx", c));
                c = GoodCamera(); c.cy = double.NaN; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.cy", c));
                c = GoodCamera(); c.distortion[4] = double.PositiveInfinity; cases.Add(new KeyValuePair<string, VrpCameraConfig>("camera.distortion", c));
                c = GoodCamera(); c.dictionary = 99; cases.Add(new KeyValuePair<string, VrpCameraConfig>("99", c));
                foreach (var kv in cases)
                {
                    var bad = kv.Value;
                    var s = NativeMethods.vrp_set_camera(ctx.Handle, ref bad);
                    Assert.AreNotEqual(VrpStatus.Ok, s, kv.Key);
                    var e = VrParityException.Create(s, VrParityException.LastErrorForTests(ctx.Handle));
                    StringAssert.StartsWith("vrp_set_camera: ", e.Message);
                    StringAssert.Contains(kv.Key, e.Message);
                    foreach (var other in new[] { "camera.fx", "camera.fy", "camera.cx", "camera.cy", "camera.distortion" })
                    {
                        if (other != kv.Key)
                        {
                            StringAssert.DoesNotContain(other + " ", e.Message + " ");
                        }
                    }
                }
                var stats = ctx.FrameStats;
                Assert.AreEqual(0UL, stats.frames_received);
                Assert.AreEqual(0u, stats.frames_pending);
                Assert.AreEqual(VrpStatus.Ok, stats.last_worker_status);
            }
        }

        [Test]
        public unsafe void ManagedLayoutRoundTripsThroughUnmanagedMemory()
        {
            // Every struct survives StructureToPtr/PtrToStructure bit for bit (blittable, no padding surprises).
            var cv = VrpCvPose.Create(1, 2, 3, 4, 5, 6);
            IntPtr p = Marshal.AllocHGlobal(Marshal.SizeOf(typeof(VrpCvPose)));
            try
            {
                Marshal.StructureToPtr(cv, p, false);
                double* d = (double*)p;
                for (int i = 0; i < 6; i++)
                {
                    Assert.AreEqual(i + 1.0, d[i]);
                }
                var back = (VrpCvPose)Marshal.PtrToStructure(p, typeof(VrpCvPose));
                Assert.AreEqual(6.0, back.tvec[2]);
            }
            finally
            {
                Marshal.FreeHGlobal(p);
            }
            var result = new VrpResult { generation = 0x0102030405060708UL, head_motion_m = 9.5f, has_yaw_from_positions = 1 };
            result.world_from_rig.rotation.w = 0.25f;
            byte* raw = (byte*)&result;
            Assert.AreEqual(0x08, raw[0]);
            Assert.AreEqual(0.25f, *(float*)(raw + 8 + 24));
            Assert.AreEqual(9.5f, *(float*)(raw + 84));
            var status = new VrpStatusInfo { state = VrpSessionState.Failed, progress = 0.5f };
            byte* rs = (byte*)&status;
            Assert.AreEqual(3u, *(uint*)(rs + 24));
            Assert.AreEqual(0.5f, *(float*)(rs + 28));
        }
    }
}
