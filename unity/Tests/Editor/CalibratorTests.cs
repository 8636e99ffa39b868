using System;
using System.Collections.Generic;
using System.Linq;
using System.Runtime.InteropServices;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The calibrator component's decisions, which live in plain C# so they run here
    /// (the component only wires them to Unity): frame size, transform generation,
    /// latency per source, staleness, validation, inspector fields, rig choice,
    /// dictionary table, missing-library message, preview redraws (issue 14, findings 2-7).
    /// </summary>
    [TestFixture]
    public class CalibratorTests
    {
        private static CameraModel Model()
        {
            return new CameraModel { width = 1280, height = 720, fx = 910, fy = 905, cx = 639.5, cy = 359.5 };
        }

        [Test]
        public void AFrameOfTheSameAspectScalesTheIntrinsicsAndIsReportedOnce()
        {
            var check = new FrameSizeCheck(Model());
            Assert.AreEqual(FrameSizeVerdict.Match, check.Check(1280, 720));
            Assert.IsFalse(check.ShouldReport);

            Assert.AreEqual(FrameSizeVerdict.Scaled, check.Check(640, 360));
            Assert.IsTrue(check.ShouldReport);
            Assert.IsTrue(check.ModelChanged);
            StringAssert.Contains("640x360", check.Message);
            var m = check.Model;
            Assert.AreEqual(640, m.width);
            Assert.AreEqual(455.0, m.fx, 1e-12);
            Assert.AreEqual(452.5, m.fy, 1e-12);
            // Pixel centres: the centre of the image stays the centre.
            Assert.AreEqual(319.5, m.cx, 1e-12);
            Assert.AreEqual(179.5, m.cy, 1e-12);

            for (int i = 0; i < 100; i++)
            {
                Assert.AreEqual(FrameSizeVerdict.Scaled, check.Check(640, 360));
                Assert.IsFalse(check.ShouldReport, "reported once, not per frame");
                Assert.IsFalse(check.ModelChanged);
            }
            // The plugin takes the scaled model.
            using (var ctx = new VrParityContext())
            {
                ctx.SetCamera(m);
            }
        }

        [Test]
        public void AFrameOfAnotherAspectIsSkippedAndReportedOnceWithWhatToDo()
        {
            var check = new FrameSizeCheck(Model());
            Assert.AreEqual(FrameSizeVerdict.Mismatch, check.Check(640, 480));
            Assert.IsTrue(check.ShouldReport);
            StringAssert.Contains("Camera Model", check.Message);
            StringAssert.Contains("640x480", check.Message);
            Assert.AreEqual(FrameSizeVerdict.Mismatch, check.Check(640, 480));
            Assert.IsFalse(check.ShouldReport);
            // Back to the model's size: the configured model again.
            Assert.AreEqual(FrameSizeVerdict.Match, check.Check(1280, 720));
            Assert.AreEqual(910.0, check.Model.fx);
        }

        [Test]
        public void ANewContextsFirstTransformIsAppliedAfterTheGenerationIsReset()
        {
            var applied = new AppliedGeneration();
            ulong first, second;
            VrpPose pose;
            using (var ctx = new VrParityContext())
            {
                CalibrateSimulated(ctx);
                Assert.IsTrue(ctx.TryGetTransform(out pose, out first));
                Assert.IsTrue(applied.TryTake(first));
                Assert.IsFalse(applied.TryTake(first), "the same generation is applied once");
            }
            using (var ctx = new VrParityContext())
            {
                CalibrateSimulated(ctx);
                Assert.IsTrue(ctx.TryGetTransform(out pose, out second));
            }
            // A new context numbers from the start: without the reset (the component
            // before the fix) its first transform would never reach the rig.
            Assert.AreEqual(first, second);
            Assert.IsFalse(applied.TryTake(second));
            applied.Reset();
            Assert.IsTrue(applied.TryTake(second));
        }

        private static void CalibrateSimulated(VrParityContext ctx)
        {
            var config = ctx.Config;
            config.sample_count = 8;
            var rig = new SimulatedRig(config);
            ctx.Config = rig.Config;
            ctx.BeginCalibration();
            rig.Feed(ctx, 8, 0);
            Assert.AreEqual(VrpSessionState.Converged, ctx.Status.state);
        }

        [Test]
        public void CameraLatencyReachesThePluginForEveryLiveSource()
        {
            var web = LatencyPlan.For(FrameSource.WebCamTexture, 80f);
            Assert.AreEqual(80000, web.SubtractUs, "the component stamps WebCamTexture frames with their exposure");
            Assert.AreEqual(0, web.SettingsUs);
            var plugin = LatencyPlan.For(FrameSource.PluginCamera, 80f);
            Assert.AreEqual(0, plugin.SubtractUs);
            Assert.AreEqual(80000, plugin.SettingsUs, "the plugin stamps its own frames on arrival: it must subtract");
            // Recorded frames carry exposure times already; Manual callers pass the exposure time.
            Assert.AreEqual(new LatencyPlan(), LatencyPlan.For(FrameSource.RecordedSession, 80f));
            Assert.AreEqual(new LatencyPlan(), LatencyPlan.For(FrameSource.Manual, 80f));
            using (var ctx = new VrParityContext())
            {
                ctx.SessionSettings = plugin.ApplyTo(ctx.SessionSettings);
                Assert.AreEqual(80000, ctx.SessionSettings.camera_latency_us);
            }
        }

        [Test]
        public void MethodIsANamedEnumOfTheHeaderValues()
        {
            Assert.AreEqual(VrpConstants.VRP_METHOD_WORLD_YAW, (uint)CalibrationMethod.WorldYaw);
            Assert.AreEqual(VrpConstants.VRP_METHOD_PAPER, (uint)CalibrationMethod.Paper);
            Assert.AreEqual(VrpConstants.VRP_METHOD_FULL, (uint)CalibrationMethod.Full);
            var constants = typeof(VrpConstants).GetFields().Where(f => f.Name.StartsWith("VRP_METHOD_")).ToList();
            Assert.AreEqual(constants.Count, Enum.GetValues(typeof(CalibrationMethod)).Length, "one name per method");
            Assert.AreEqual(default(CalibrationMethod), CalibrationMethod.WorldYaw, "the default is world-yaw");
        }

        [Test]
        public void MissingReferencesAndSourceSettingsAreNamed()
        {
            Assert.IsEmpty(CalibratorChecks.Problems(true, true, true, true, FrameSource.WebCamTexture, "", ""));
            var p = CalibratorChecks.Problems(false, true, false, true, FrameSource.WebCamTexture, "", "");
            Assert.AreEqual(2, p.Count);
            StringAssert.StartsWith("Rig is not set", p[0]);
            StringAssert.StartsWith("Head Marker is not set", p[1]);
            var plugin = CalibratorChecks.Problems(true, true, true, true, FrameSource.PluginCamera, "", "");
            Assert.AreEqual(1, plugin.Count);
            StringAssert.Contains("--features realsense", plugin[0]);
            Assert.IsEmpty(CalibratorChecks.Problems(true, true, true, true, FrameSource.PluginCamera, "", "uvc:0"));
            Assert.AreEqual(1, CalibratorChecks.Problems(true, true, true, true, FrameSource.RecordedSession, "", "").Count);
        }

        [Test]
        public void TheInspectorShowsOnlyTheFieldsOfTheChosenSource()
        {
            Assert.IsTrue(FrameSourceFields.Shows(FrameSource.WebCamTexture, "webCamDevice"));
            Assert.IsFalse(FrameSourceFields.Shows(FrameSource.WebCamTexture, "recordedSessionFolder"));
            Assert.IsFalse(FrameSourceFields.Shows(FrameSource.WebCamTexture, "pluginCameraSource"));
            Assert.IsTrue(FrameSourceFields.Shows(FrameSource.RecordedSession, "recordedSessionFolder"));
            Assert.IsFalse(FrameSourceFields.Shows(FrameSource.RecordedSession, "cameraModel"), "a session carries its camera");
            Assert.IsFalse(FrameSourceFields.Shows(FrameSource.RecordedSession, "cameraLatencyMs"), "its frames carry exposure times");
            Assert.IsTrue(FrameSourceFields.Shows(FrameSource.PluginCamera, "pluginCameraSource"));
            Assert.IsTrue(FrameSourceFields.Shows(FrameSource.PluginCamera, "cameraLatencyMs"));
            Assert.IsFalse(FrameSourceFields.Shows(FrameSource.Manual, "cameraLatencyMs"));
            foreach (FrameSource s in Enum.GetValues(typeof(FrameSource)))
            {
                Assert.IsTrue(FrameSourceFields.Shows(s, "rig"), "common fields always show");
                CollectionAssert.IsSubsetOf(FrameSourceFields.For(s), FrameSourceFields.All);
            }
        }

        [Test]
        public void TheRigIsTheXROriginNotItsCameraOffset()
        {
            RigKind kind;
            // Main Camera > Camera Offset > XR Origin.
            var xr = new List<string[]>
            {
                new[] { "UnityEngine.Transform" },
                new[] { "UnityEngine.Transform", RigChoice.XROriginType, "UnityEngine.XR.Interaction.Toolkit.XRInteractionManager" },
                new[] { "UnityEngine.Transform" },
            };
            Assert.AreEqual(1, RigChoice.Choose(xr, out kind));
            Assert.AreEqual(RigKind.XROrigin, kind);
            Assert.IsEmpty(RigChoice.Warning(kind, "XR Origin"));

            // CenterEyeAnchor > TrackingSpace > OVRCameraRig.
            var ovr = new List<string[]> { new[] { "UnityEngine.Transform" }, new[] { "UnityEngine.Transform", RigChoice.OvrCameraRigType, "OVRManager" } };
            Assert.AreEqual(0, RigChoice.Choose(ovr, out kind));
            Assert.AreEqual(RigKind.OvrCameraRig, kind);

            var plain = new List<string[]> { new[] { "UnityEngine.Transform" }, new[] { "UnityEngine.Transform" } };
            Assert.AreEqual(0, RigChoice.Choose(plain, out kind));
            Assert.AreEqual(RigKind.CameraParent, kind);
            StringAssert.Contains("'Rig'", RigChoice.Warning(kind, "Rig"));

            Assert.AreEqual(-1, RigChoice.Choose(new List<string[]>(), out kind));
            Assert.AreEqual(RigKind.None, kind);
            Assert.IsNotEmpty(RigChoice.Warning(kind, ""));
        }

        [Test]
        public void ATrackingOriginChangeMakesAResultStaleOnceUntilTheNextCalibration()
        {
            var s = new CalibrationStaleness();
            Assert.IsFalse(s.TrackingOriginChanged(false, "recenter"), "nothing to make stale without a result");
            Assert.IsFalse(s.IsStale);
            Assert.IsTrue(s.TrackingOriginChanged(true, "recenter"));
            Assert.IsTrue(s.IsStale);
            StringAssert.Contains("calibrate again", s.Reason);
            Assert.IsFalse(s.TrackingOriginChanged(true, "recenter"), "warned once");
            s.Calibrated();
            Assert.IsFalse(s.IsStale);
            Assert.IsTrue(s.TrackingOriginChanged(true, "recenter"));
        }

        [Test]
        public void EveryHeaderDictionaryIsInTheTableWithoutReflection()
        {
            var constants = typeof(VrpConstants).GetFields().Where(f => f.Name.StartsWith("VRP_DICTIONARY_")).ToList();
            Assert.Greater(constants.Count, 20);
            CollectionAssert.AreEquivalent(constants.Select(f => f.Name.Substring("VRP_DICTIONARY_".Length)), Dictionaries.Names);
            foreach (var f in constants)
            {
                Assert.AreEqual((uint)f.GetRawConstantValue(), Dictionaries.FromName(f.Name.Substring("VRP_DICTIONARY_".Length)), f.Name);
            }
        }

        [DllImport("vrparity_not_installed")]
        private static extern uint vrp_abi_version_of_a_missing_library();

        [Test]
        public void AMissingLibraryBecomesOneMessageNamingTheFileAndWhatItNeeds()
        {
            var raw = Assert.Throws<DllNotFoundException>(() => vrp_abi_version_of_a_missing_library());
            var e = new VrParityLibraryNotFoundException(raw);
            StringAssert.Contains("libvrparity.so", e.Message);
            StringAssert.Contains("Plugins/Linux/x86_64", e.Message);
            StringAssert.Contains("glibc", e.Message);
            StringAssert.Contains("restart the Editor", e.Message);
            Assert.AreSame(raw, e.InnerException);
            Assert.IsInstanceOf<DllNotFoundException>(e, "callers catching DllNotFoundException still do");
            var old = new VrParityLibraryNotFoundException(new EntryPointNotFoundException("vrp_abi_version"));
            StringAssert.Contains("older than this package", old.Message);
        }

        [Test]
        public void ThePreviewIsRedrawnOnlyForANewFrameOrNewDetections()
        {
            var canvas = new PreviewCanvas();
            Assert.IsTrue(canvas.NeedsRedraw(1, 0));
            Assert.IsFalse(canvas.NeedsRedraw(1, 0), "same frame, same detections: no copy, no upload");
            Assert.IsTrue(canvas.NeedsRedraw(1, 500), "new detections of the same frame");
            Assert.IsTrue(canvas.NeedsRedraw(2, 500));
            canvas.Invalidate();
            Assert.IsTrue(canvas.NeedsRedraw(2, 500));
        }

        [Test]
        public void ThePreviewIsSampledDownToAnInspectorsWidth()
        {
            var canvas = new PreviewCanvas();
            var frame = new byte[1280 * 720];
            frame[(719 - 3) * 1280 + 8] = 77; // sampled: row 716, column 8 (step 4)
            canvas.CopyTopDown(frame, 1280, 720, 1);
            Assert.AreEqual(4, canvas.Step);
            Assert.AreEqual(320, canvas.Width);
            Assert.AreEqual(180, canvas.Height);
            // Frame row 716 is preview row 179 top-down, row 0 of the bottom-up canvas.
            Assert.AreEqual(77, canvas.Pixels[(0 * 320 + 2) * 4]);
        }

        [Test]
        public void ThePreviewFlipsTopDownFramesAndOutlinesDetections()
        {
            var canvas = new PreviewCanvas();
            // 4x2 grey, top row 10, bottom row 20.
            canvas.CopyTopDown(new byte[] { 10, 10, 10, 10, 20, 20, 20, 20 }, 4, 2, 1);
            Assert.AreEqual(20, canvas.Pixels[0], "bottom-up: the first row is the image's last");
            Assert.AreEqual(10, canvas.Pixels[4 * 4]);
            Assert.AreEqual(255, canvas.Pixels[3]);
            byte[] before = canvas.Pixels;
            canvas.CopyTopDown(new byte[8], 4, 2, 1);
            Assert.AreSame(before, canvas.Pixels, "the buffer is reused");

            var d = new VrpDetection[1];
            d[0].id = 7;
            d[0].corners_px_0 = new VrpPoint2 { x = 0, y = 0 };
            d[0].corners_px_1 = new VrpPoint2 { x = 3, y = 0 };
            d[0].corners_px_2 = new VrpPoint2 { x = 3, y = 1 };
            d[0].corners_px_3 = new VrpPoint2 { x = 0, y = 1 };
            canvas.DrawDetections(d, 1, 0, 1);
            Assert.AreEqual(255, canvas.Pixels[0], "another marker: red");
            Assert.AreEqual(64, canvas.Pixels[1]);
        }
    }
}
