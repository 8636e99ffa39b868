using System;
using System.IO;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The head-offset procedure (issue 15) through VrParityContext and the plain-C#
    /// measurement the calibrator's Inspector runs: a rendered head-offset session
    /// (scripts/test-csharp.sh writes it with `vrparity synth --scenario head-offset`
    /// and the CLI's own measurement of it) fed frame by frame, the result applied,
    /// saved and loaded.
    /// </summary>
    [TestFixture]
    public class HeadOffsetTests
    {
        [Test]
        public void TheLatencySettingFollowsHowFramesAreStamped()
        {
            // Webcam frames were fed as "arrival - setting": the measurement is what remains.
            Assert.AreEqual(125f, HeadOffsetMeasurement.LatencySettingMs(FrameSource.WebCamTexture, 80f, 45000), 1e-4);
            Assert.AreEqual(0f, HeadOffsetMeasurement.LatencySettingMs(FrameSource.WebCamTexture, 10f, -30000), 1e-4);
            // The plugin's camera stamps on arrival: the measurement is the whole latency.
            Assert.AreEqual(45f, HeadOffsetMeasurement.LatencySettingMs(FrameSource.PluginCamera, 80f, 45000), 1e-4);
            Assert.AreEqual(80f, HeadOffsetMeasurement.LatencySettingMs(FrameSource.RecordedSession, 80f, 45000), 1e-4);
        }

        [Test]
        public void BeforeAnyMeasurementTheCallsSayWhy()
        {
            using (var ctx = new VrParityContext())
            {
                Assert.Throws<VrParityCameraNotSetException>(() => ctx.BeginHeadOffset());
                Assert.AreEqual(VrpHeadOffsetState.Idle, ctx.HeadOffsetStatus.state);
                VrpHeadOffsetResult r;
                Assert.IsFalse(ctx.TryGetHeadOffsetResult(out r));
                Assert.Throws<VrParityNoResultException>(() => ctx.ApplyHeadOffset());
                Assert.AreEqual("not running", ctx.HeadOffsetGuidance);
            }
        }

        [Test]
        public void ARenderedSessionIsMeasuredAppliedSavedAndLoaded()
        {
            var session = RecordedSession.Load(Fixtures.File("VRPARITY_HEAD_OFFSET_SESSION", "target/csharp/session-head-offset"));
            string jsonPath = Fixtures.File("VRPARITY_HEAD_OFFSET_JSON", "target/csharp/head-offset.json");
            var cli = Json.Object(Json.Parse(System.IO.File.ReadAllText(jsonPath)), jsonPath);
            var pose = Json.Object(Json.Get(cli, "center_eye_from_head_marker", jsonPath), "center_eye_from_head_marker");
            var p = Json.GetNumbers(pose, "position", 3, "center_eye_from_head_marker");
            var q = Json.GetNumbers(pose, "rotation", 4, "center_eye_from_head_marker");
            double cliLatencyUs = Json.GetNumber(cli, "camera_latency_us", jsonPath);
            string file = Path.Combine(Path.GetTempPath(), "vrparity-head-offset-" + Guid.NewGuid().ToString("N") + ".json");
            try
            {
                VrpHeadOffsetResult result;
                using (var ctx = new VrParityContext())
                {
                    var player = new SessionPlayer(session);
                    player.Configure(ctx);
                    var measurement = new HeadOffsetMeasurement();
                    measurement.Begin(ctx, 0);
                    Assert.IsTrue(measurement.IsRunning);
                    bool ended = false, succeeded = false;
                    bool sawPartial = false;
                    result = default(VrpHeadOffsetResult);
                    while (!ended && player.Step(ctx))
                    {
                        ctx.Flush(10000);
                        ended = measurement.Poll(ctx, out succeeded, out result);
                        sawPartial |= measurement.IsRunning && measurement.Progress > 0.05f && measurement.Progress < 0.95f;
                    }
                    Assert.IsTrue(ended, "the procedure did not end: " + measurement.Text);
                    Assert.IsTrue(succeeded, measurement.Text);
                    Assert.IsTrue(sawPartial, "progress never showed partial coverage");
                    StringAssert.Contains("Head marker at", measurement.Text);

                    // The same estimator as `vrparity head-offset` on the same frames.
                    var got = result.center_eye_from_head_marker;
                    Assert.AreEqual(p[0], got.position.x, 1e-4);
                    Assert.AreEqual(p[1], got.position.y, 1e-4);
                    Assert.AreEqual(p[2], got.position.z, 1e-4);
                    double dot = Math.Abs(q[0] * got.rotation.x + q[1] * got.rotation.y + q[2] * got.rotation.z + q[3] * got.rotation.w);
                    Assert.Greater(dot, Math.Cos(0.01 * Math.PI / 180.0 / 2.0) - 1e-7);
                    Assert.AreEqual(cliLatencyUs, (double)result.camera_latency_us, 1000.0);

                    ctx.ApplyHeadOffset(true);
                    Assert.AreEqual(got, ctx.Config.center_eye_from_head_marker);
                    Assert.AreEqual(Math.Max(0L, result.camera_latency_us), ctx.SessionSettings.camera_latency_us);
                    ctx.Save(file);
                }
                using (var again = new VrParityContext())
                {
                    again.Load(file);
                    Assert.AreEqual(result.center_eye_from_head_marker, again.Config.center_eye_from_head_marker);
                    Assert.AreEqual(Math.Max(0L, result.camera_latency_us), again.SessionSettings.camera_latency_us);
                }
            }
            finally
            {
                System.IO.File.Delete(file);
            }
        }
    }
}
