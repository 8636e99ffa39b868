using System;
using System.Collections.Generic;
using System.IO;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// A full calibration of a recorded synthetic session (rendered frames, VR
    /// poses) through the plain C# API — PNG decoding, vrp_feed_frame, the plugin's
    /// detection worker — agrees with `vrparity replay` on the same session.
    /// </summary>
    [TestFixture]
    public class ReplayTests
    {
        private const uint Samples = 20; // scripts/test-csharp.sh runs `vrparity replay --samples 20`

        private static Dictionary<string, object> ReplayJson()
        {
            string path = Fixtures.File("VRPARITY_REPLAY_JSON", "target/csharp/replay-still.json");
            return Json.Object(Json.Parse(File.ReadAllText(path)), path);
        }

        /// <summary>The <c>VRP_WARNING_*</c> flags of the "warnings" object of a `vrparity replay --json` quality.</summary>
        internal static uint WarningFlags(Dictionary<string, object> quality)
        {
            var w = Json.Object(Json.Get(quality, "warnings", "quality"), "quality.warnings");
            uint flags = 0;
            if ((bool)Json.Get(w, "large_tilt_discarded", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_LARGE_TILT_DISCARDED;
            if ((bool)Json.Get(w, "precision_not_reached", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_PRECISION_NOT_REACHED;
            if ((bool)Json.Get(w, "many_outliers", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_MANY_OUTLIERS;
            if ((bool)Json.Get(w, "table_marker_tilted", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_TABLE_MARKER_TILTED;
            if ((bool)Json.Get(w, "levelling_not_applied", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_LEVELLING_NOT_APPLIED;
            if ((bool)Json.Get(w, "rotation_yaw_discarded", "quality.warnings")) flags |= VrpConstants.VRP_WARNING_ROTATION_YAW_DISCARDED;
            return flags;
        }

        private static RecordedSession Session()
        {
            return RecordedSession.Load(Fixtures.File("VRPARITY_TEST_SESSION", "target/csharp/session-still"));
        }

        [Test]
        public void RecordedSessionCalibratesLikeTheRustReplay()
        {
            var replay = ReplayJson();
            var expectedPose = Json.Object(replay["world_from_rig"], "world_from_rig");
            var p = Json.GetNumbers(expectedPose, "position", 3, "world_from_rig");
            var q = Json.GetNumbers(expectedPose, "rotation", 4, "world_from_rig");
            var expectedPosition = new VrpVec3((float)p[0], (float)p[1], (float)p[2]);
            var expectedRotation = new VrpQuat((float)q[0], (float)q[1], (float)q[2], (float)q[3]);
            var expectedQuality = Json.Object(replay["quality"], "quality");

            var session = Session();
            Assert.AreEqual(30, session.Frames.Count);
            using (var ctx = new VrParityContext())
            {
                var player = new SessionPlayer(session);
                player.Configure(ctx);
                var config = ctx.Config;
                config.sample_count = Samples;
                config.method = VrpConstants.VRP_METHOD_WORLD_YAW;
                ctx.Config = config;
                VrpResult? succeeded = null;
                int progressEvents = 0;
                ctx.CalibrationSucceeded += r => succeeded = r;
                // At the sample limit without the precision targets the same
                // result is published as finished-imprecise (issue 13's honest states).
                ctx.CalibrationFinishedImprecise += r => succeeded = r;
                ctx.CalibrationProgress += s => progressEvents++;
                ctx.CalibrationFailed += m => Assert.Fail("calibration failed: " + m);
                ctx.BeginCalibration();
                while (player.Step(ctx))
                {
                    ctx.Flush(10000);
                    ctx.Poll();
                    if (!ctx.IsCalibrating)
                    {
                        break;
                    }
                }
                Assert.IsTrue(succeeded.HasValue, "no result after " + player.FramesFed + " frames; status " + ctx.Status.state
                    + ", frames usable " + ctx.FrameStats.frames_usable);
                Assert.Greater(progressEvents, 5);
                var stats = ctx.FrameStats;
                Assert.AreEqual((ulong)player.FramesFed, stats.frames_received);
                Assert.AreEqual(0UL, stats.frames_dropped, "Flush after each frame: nothing dropped");
                Assert.AreEqual(0UL, stats.detection_errors);

                var result = succeeded.Value;
                double positionErrorMm = TestPoses.Distance(result.world_from_rig.position, expectedPosition) * 1000.0;
                double rotationErrorDeg = TestPoses.AngleBetweenDegrees(result.world_from_rig.rotation, expectedRotation);
                Console.WriteLine("C# replay vs Rust replay: {0:F4} mm, {1:F5} deg; {2}", positionErrorMm, rotationErrorDeg, Quality.Summary(result));
                Assert.Less(positionErrorMm, 0.1, "position differs from the Rust replay");
                Assert.Less(rotationErrorDeg, 0.005, "rotation differs from the Rust replay");
                Assert.AreEqual(Json.GetNumber(expectedQuality, "samples_used", "quality"), (double)result.samples_used);
                Assert.AreEqual(Json.GetNumber(expectedQuality, "samples_rejected", "quality"), (double)result.samples_rejected);
                Assert.AreEqual(Json.GetNumber(expectedQuality, "position_residual_rms_mm", "quality"), result.position_residual_rms_mm, 0.05);
                Assert.AreEqual(Json.GetNumber(expectedQuality, "yaw_from_rotation_deg", "quality"), result.yaw_from_rotation_deg, 0.005);
                Assert.AreEqual(0f, result.floor_tilt_deg);
                Assert.AreEqual(WarningFlags(expectedQuality), result.warnings, "the plugin's warning flags are the replay's");

                // The transform the game reads every frame is that result.
                VrpPose pose;
                ulong generation;
                Assert.IsTrue(ctx.TryGetTransform(out pose, out generation));
                Assert.AreEqual(result.generation, generation);
                Assert.AreEqual(result.world_from_rig.position.x, pose.position.x);

                // The last processed frame showed both markers.
                var detections = new VrpDetection[8];
                long ts;
                int n = ctx.GetDetections(detections, out ts);
                Assert.AreEqual(session.Frames[player.FramesFed - 1].timestamp_us, ts);
                Assert.GreaterOrEqual(n, 1);
                bool table = false;
                for (int i = 0; i < Math.Min(n, detections.Length); i++)
                {
                    if (detections[i].id == session.TableMarkerId)
                    {
                        table = true;
                        Assert.AreEqual(1u, detections[i].has_pose);
                        for (int c = 0; c < 4; c++)
                        {
                            var corner = detections[i].Corner(c);
                            Assert.That(corner.x, Is.InRange(0.0, session.Camera.width - 1.0));
                            Assert.That(corner.y, Is.InRange(0.0, session.Camera.height - 1.0));
                        }
                        Assert.Less(detections[i].reprojection_error_px, 1f);
                    }
                }
                Assert.IsTrue(table, "table marker among the detections");
            }
        }

        [Test]
        public void BottomUpColor32FramesGiveTheSameDetectionsAsTopDownGrey()
        {
            // A Unity texture's Color32[] is bottom-up RGBA: the corners must come out identical.
            var session = Session();
            var image = session.LoadFrame(0);
            Assert.AreEqual(1, image.Channels);
            int w = image.Width, h = image.Height;
            var rgbaBottomUp = new byte[w * h * 4];
            for (int y = 0; y < h; y++)
            {
                for (int x = 0; x < w; x++)
                {
                    byte g = image.Pixels[y * w + x];
                    int o = ((h - 1 - y) * w + x) * 4;
                    rgbaBottomUp[o] = g;
                    rgbaBottomUp[o + 1] = g;
                    rgbaBottomUp[o + 2] = g;
                    rgbaBottomUp[o + 3] = 255;
                }
            }
            var grey = Detect(session, c => c.FeedFrame(image.Pixels, w, h, w, PixelFormat.Gray8, 1000));
            var color = Detect(session, c => c.FeedFrameBottomUpRgba32(rgbaBottomUp, w, h, 1000));
            Assert.Greater(grey.Count, 0);
            Assert.AreEqual(grey.Count, color.Count);
            for (int i = 0; i < grey.Count; i++)
            {
                Assert.AreEqual(grey[i].id, color[i].id);
                for (int c = 0; c < 4; c++)
                {
                    Assert.AreEqual(grey[i].Corner(c).x, color[i].Corner(c).x, 1e-9);
                    Assert.AreEqual(grey[i].Corner(c).y, color[i].Corner(c).y, 1e-9);
                }
            }
        }

        private static List<VrpDetection> Detect(RecordedSession session, Action<VrParityContext> feed)
        {
            using (var ctx = new VrParityContext())
            {
                new SessionPlayer(session).Configure(ctx);
                feed(ctx);
                ctx.Flush(10000);
                var buffer = new VrpDetection[16];
                long ts;
                int n = ctx.GetDetections(buffer, out ts);
                Assert.AreEqual(1000L, ts);
                var list = new List<VrpDetection>();
                for (int i = 0; i < n; i++)
                {
                    list.Add(buffer[i]);
                }
                list.Sort((a, b) => a.id.CompareTo(b.id));
                return list;
            }
        }

        [Test]
        public void FeedingAFrameAllocatesNothing()
        {
            var session = Session();
            var image = session.LoadFrame(0);
            var rgba = new byte[image.Width * image.Height * 4];
            using (var ctx = new VrParityContext())
            {
                new SessionPlayer(session).Configure(ctx);
                long t = 0;
                long bytes = AllocationTestsAccess.Measure(() =>
                {
                    ctx.FeedFrameBottomUpRgba32(rgba, image.Width, image.Height, t++);
                    ctx.FeedFrame(image.Pixels, image.Width, image.Height, image.Width, PixelFormat.Gray8, t++);
                }, 100);
                Assert.AreEqual(0L, bytes, "bytes allocated by feeding 200 frames");
                ctx.Flush(20000);
                Assert.AreEqual(204UL, ctx.FrameStats.frames_received);
            }
        }

        [Test]
        public void PluginRecordingReadsBackAsTheFedPosesAndGreyFrames()
        {
            var session = Session();
            string dir = Path.Combine(Path.GetTempPath(), "vrparity-recorder-" + Guid.NewGuid().ToString("N"));
            try
            {
                var image = session.LoadFrame(0);
                int w = image.Width, h = image.Height;
                // The same frame bottom-up BGRA with distinct channels: recorded as the grey the detection sees.
                var bgra = new byte[w * h * 4];
                for (int y = 0; y < h; y++)
                {
                    for (int x = 0; x < w; x++)
                    {
                        int o = ((h - 1 - y) * w + x) * 4;
                        byte g = image.Pixels[y * w + x];
                        bgra[o] = (byte)(g / 2);
                        bgra[o + 1] = g;
                        bgra[o + 2] = (byte)(255 - g);
                        bgra[o + 3] = 255;
                    }
                }
                using (var ctx = new VrParityContext())
                {
                    new SessionPlayer(session).Configure(ctx);
                    ctx.StartRecording(dir);
                    Assert.IsTrue(ctx.IsRecording);
                    foreach (var p in session.VrPoses)
                    {
                        ctx.FeedVrPose(p.timestamp_us, p.world_from_rig, p.rig_from_center_eye);
                    }
                    ctx.FeedFrame(image.Pixels, w, h, w, PixelFormat.Gray8, 10);
                    ctx.FeedFrame(bgra, w, h, -4 * w, PixelFormat.Bgra32, 20);
                    ctx.StopRecording();
                    Assert.IsFalse(ctx.IsRecording);
                    var stats = ctx.RecordStats;
                    Assert.AreEqual(2UL, stats.frames_received);
                    Assert.AreEqual(2UL, stats.frames_recorded);
                    Assert.AreEqual(0UL, stats.frames_dropped + stats.frames_failed + stats.frames_out_of_order);
                    Assert.AreEqual((ulong)session.VrPoses.Count, stats.vr_poses_recorded);
                    Assert.AreEqual(0u, stats.frames_pending);
                }
                var back = RecordedSession.Load(dir);
                Assert.AreEqual(session.VrPoses.Count, back.VrPoses.Count);
                for (int i = 0; i < back.VrPoses.Count; i++)
                {
                    Assert.AreEqual(session.VrPoses[i].timestamp_us, back.VrPoses[i].timestamp_us);
                    Assert.AreEqual(session.VrPoses[i].world_from_rig.rotation.y, back.VrPoses[i].world_from_rig.rotation.y);
                    Assert.AreEqual(session.VrPoses[i].rig_from_center_eye.position.z, back.VrPoses[i].rig_from_center_eye.position.z);
                }
                Assert.AreEqual(session.Camera.fx, back.Camera.fx);
                Assert.AreEqual(session.Camera.dictionary, back.Camera.dictionary);
                Assert.AreEqual(session.HeadMarkerSizeM, back.HeadMarkerSizeM);
                Assert.AreEqual(session.CenterEyeFromHeadMarker.rotation.y, back.CenterEyeFromHeadMarker.rotation.y, 1e-6);
                Assert.AreEqual(2, back.Frames.Count);
                Assert.AreEqual(10L, back.Frames[0].timestamp_us);
                Assert.AreEqual(20L, back.Frames[1].timestamp_us);
                var grey = back.LoadFrame(0);
                Assert.AreEqual(1, grey.Channels);
                CollectionAssert.AreEqual(image.Pixels, grey.Pixels);
                var converted = back.LoadFrame(1);
                Assert.AreEqual(1, converted.Channels);
                var expected = new byte[w * h];
                for (int i = 0; i < expected.Length; i++)
                {
                    int g = image.Pixels[i], r = 255 - g, b = g / 2;
                    expected[i] = (byte)((299 * r + 587 * g + 114 * b + 500) / 1000); // BT.601, top-down after the flip
                }
                CollectionAssert.AreEqual(expected, converted.Pixels);
            }
            finally
            {
                if (Directory.Exists(dir))
                {
                    Directory.Delete(dir, true);
                }
            }
        }
    }
}
