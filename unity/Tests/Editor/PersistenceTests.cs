using System;
using System.Collections.Generic;
using System.Diagnostics;
using System.IO;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The plugin's own persistence through the plain C# API: save and load of a
    /// calibration (vrp_save / vrp_load) with their IO_ERROR and BAD_FILE errors,
    /// and a recording (vrp_record_*) of a replayed session that `vrparity replay`
    /// calibrates to the same result.
    /// </summary>
    [TestFixture]
    public class PersistenceTests
    {
        private string dir;

        [SetUp]
        public void MakeDir()
        {
            dir = Path.Combine(Path.GetTempPath(), "vrparity-persist-" + Guid.NewGuid().ToString("N"));
            Directory.CreateDirectory(dir);
        }

        [TearDown]
        public void RemoveDir()
        {
            Directory.Delete(dir, true);
        }

        private static VrpResult Calibrate(VrParityContext ctx, out SimulatedRig rig)
        {
            var config = ctx.Config;
            config.sample_count = 8;
            config.method = VrpConstants.VRP_METHOD_FULL; // not the default: the file must carry it
            rig = new SimulatedRig(config);
            ctx.Config = rig.Config;
            ctx.BeginCalibration();
            rig.Feed(ctx, 8, 0);
            return ctx.Result;
        }

        [Test]
        public void SaveThenLoadPublishesTheSameResultConfigAndSettings()
        {
            string path = Path.Combine(dir, "calibration.json");
            VrpResult saved;
            VrpConfig savedConfig;
            var settings = VrParityContext.DefaultSessionSettings;
            settings.camera_latency_us = 5432; // within the VR poses fed around each observation
            settings.max_head_speed_m_s = 0.45;
            settings.min_samples = 6;
            using (var ctx = new VrParityContext())
            {
                ctx.SessionSettings = settings;
                SimulatedRig rig;
                saved = Calibrate(ctx, out rig);
                savedConfig = ctx.Config;
                ctx.Save(path);
                ctx.Save(path); // replaces the file
            }
            Assert.IsTrue(File.Exists(path));
            Assert.AreEqual(1, Directory.GetFiles(dir).Length, "no temporary file left behind");

            using (var ctx = new VrParityContext())
            {
                VrpPose pose;
                ulong generation;
                Assert.IsFalse(ctx.TryGetTransform(out pose, out generation), "nothing published before the load");
                ctx.Load(path);
                Assert.IsTrue(ctx.TryGetTransform(out pose, out generation), "the load publishes the result");
                Assert.GreaterOrEqual(generation, 1UL);
                Assert.AreEqual(saved.world_from_rig, pose, "transform equal, bit for bit");
                Assert.AreEqual(VrpSessionState.Converged, ctx.Status.state);
                var loaded = ctx.Result;
                Assert.AreEqual(generation, loaded.generation);
                loaded.generation = saved.generation;
                Assert.AreEqual(saved, loaded, "every quality figure of the result");
                var config = ctx.Config;
                Assert.AreEqual(savedConfig.method, config.method);
                Assert.AreEqual(savedConfig.sample_count, config.sample_count);
                Assert.AreEqual(savedConfig.world_from_table_marker, config.world_from_table_marker);
                Assert.AreEqual(settings, ctx.SessionSettings);

                // Loading again republishes under a new generation.
                ctx.Load(path);
                ulong again;
                Assert.IsTrue(ctx.TryGetTransform(out pose, out again));
                Assert.Greater(again, generation);
            }
        }

        [Test]
        public void SaveWithoutAResultKeepsTheConfigurationOnly()
        {
            string path = Path.Combine(dir, "config-only.json");
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.table_marker_id = 9;
                config.sample_count = 17;
                ctx.Config = config;
                ctx.Save(path);
            }
            using (var ctx = new VrParityContext())
            {
                ctx.Load(path);
                Assert.AreEqual(9, ctx.Config.table_marker_id);
                Assert.AreEqual(17u, ctx.Config.sample_count);
                VrpPose pose;
                ulong generation;
                Assert.IsFalse(ctx.TryGetTransform(out pose, out generation));
                VrpResult r;
                Assert.IsFalse(ctx.TryGetResult(out r));
            }
        }

        [Test]
        public void SavingIntoAMissingFolderIsAnIoErrorNamingTheFile()
        {
            string path = Path.Combine(dir, "no-such-folder", "calibration.json");
            using (var ctx = new VrParityContext())
            {
                var e = Assert.Throws<VrParityIoException>(() => ctx.Save(path));
                Assert.AreEqual(VrpStatus.IoError, e.Status);
                StringAssert.StartsWith("vrp_save: ", e.Message);
                StringAssert.Contains("no-such-folder", e.Message);
                Assert.AreEqual(e.Message, VrParityException.LastErrorForTests(ctx.Handle), "the plugin's own message");
                Assert.IsFalse(Directory.Exists(Path.GetDirectoryName(path)));

                var missing = Assert.Throws<VrParityIoException>(() => ctx.Load(Path.Combine(dir, "missing.json")));
                StringAssert.StartsWith("vrp_load: ", missing.Message);
                StringAssert.Contains("missing.json", missing.Message);
            }
        }

        [Test]
        public void LoadingACorruptFileIsABadFileAndChangesNothing()
        {
            string good = Path.Combine(dir, "good.json");
            string corrupt = Path.Combine(dir, "corrupt.json");
            using (var ctx = new VrParityContext())
            {
                SimulatedRig rig;
                var result = Calibrate(ctx, out rig);
                ctx.Save(good);
                string text = File.ReadAllText(good);
                var before = ctx.Config;
                VrpPose pose;
                ulong generation;
                Assert.IsTrue(ctx.TryGetTransform(out pose, out generation));

                var cases = new List<string>
                {
                    text.Substring(0, text.Length / 2), // truncated
                    "this is not JSON",
                    "{\"format\": \"something-else\", \"version\": 1}",
                };
                foreach (string content in cases)
                {
                    File.WriteAllText(corrupt, content);
                    var e = Assert.Throws<VrParityBadFileException>(() => ctx.Load(corrupt), content);
                    Assert.AreEqual(VrpStatus.BadFile, e.Status);
                    StringAssert.StartsWith("vrp_load: ", e.Message);
                    StringAssert.Contains("corrupt.json", e.Message);
                    Assert.AreEqual(e.Message, VrParityException.LastErrorForTests(ctx.Handle));
                    // All or nothing: the old configuration and transform stay.
                    Assert.AreEqual(before, ctx.Config);
                    VrpPose after;
                    ulong afterGeneration;
                    Assert.IsTrue(ctx.TryGetTransform(out after, out afterGeneration));
                    Assert.AreEqual(generation, afterGeneration);
                    Assert.AreEqual(result.world_from_rig, after);
                }
            }
        }

        [Test]
        public void LoadWhileCollectingIsBusy()
        {
            string path = Path.Combine(dir, "calibration.json");
            using (var ctx = new VrParityContext())
            {
                ctx.Save(path);
                ctx.BeginCalibration();
                var e = Assert.Throws<VrParityBusyException>(() => ctx.Load(path));
                StringAssert.StartsWith("vrp_load: ", e.Message);
            }
        }

        [Test]
        public void RecordingOfAReplayedSessionCalibratesTheSameInTheRustReplay()
        {
            const uint samples = 20;
            var session = RecordedSession.Load(Fixtures.File("VRPARITY_TEST_SESSION", "target/csharp/session-still"));
            string cli = Fixtures.File("VRPARITY_CLI", "target/release/vrparity");
            string folder = Path.Combine(dir, "recorded");
            VrpResult result;
            VrpSessionState liveState;
            using (var ctx = new VrParityContext())
            {
                var player = new SessionPlayer(session);
                player.Configure(ctx);
                var config = ctx.Config;
                config.sample_count = samples;
                ctx.Config = config;
                ctx.StartRecording(folder);
                ctx.BeginCalibration();
                player.PlayToEnd(ctx, 10000);
                ctx.StopRecording();
                // A published result: converged, or finished at the sample limit
                // when the honest standard errors miss the targets.
                liveState = ctx.Status.state;
                Assert.That(liveState == VrpSessionState.Converged || liveState == VrpSessionState.Finished, ctx.FailureReason);
                result = ctx.Result;
                var stats = ctx.RecordStats;
                Assert.AreEqual((ulong)player.FramesFed, stats.frames_recorded);
                Assert.AreEqual(0UL, stats.frames_dropped + stats.frames_failed + stats.frames_out_of_order);
                Assert.AreEqual(0UL, stats.vr_poses_dropped);
                Assert.Greater(stats.vr_poses_recorded, 0UL);
            }

            var replay = RunReplay(cli, folder, samples);
            // The replay tells the same story as the live run.
            Assert.AreEqual(liveState == VrpSessionState.Converged ? "converged" : "finished", Json.GetString(replay, "state", "replay"));
            var pose = Json.Object(replay["world_from_rig"], "world_from_rig");
            var p = Json.GetNumbers(pose, "position", 3, "world_from_rig");
            var q = Json.GetNumbers(pose, "rotation", 4, "world_from_rig");
            // The same computation on the same frames and poses: equal to float rounding.
            Assert.AreEqual(p[0], result.world_from_rig.position.x, 1e-6);
            Assert.AreEqual(p[1], result.world_from_rig.position.y, 1e-6);
            Assert.AreEqual(p[2], result.world_from_rig.position.z, 1e-6);
            Assert.AreEqual(q[0], result.world_from_rig.rotation.x, 1e-6);
            Assert.AreEqual(q[1], result.world_from_rig.rotation.y, 1e-6);
            Assert.AreEqual(q[2], result.world_from_rig.rotation.z, 1e-6);
            Assert.AreEqual(q[3], result.world_from_rig.rotation.w, 1e-6);
            var quality = Json.Object(replay["quality"], "quality");
            Assert.AreEqual(Json.GetNumber(quality, "samples_used", "quality"), (double)result.samples_used);
            Assert.AreEqual(Json.GetNumber(quality, "position_std_error_mm", "quality"), result.position_std_error_mm, 1e-4);
            Assert.AreEqual(ReplayTests.WarningFlags(quality), result.warnings);
        }

        private static Dictionary<string, object> RunReplay(string cli, string folder, uint samples)
        {
            var start = new ProcessStartInfo(cli, "replay \"" + folder + "\" --samples " + samples + " --json")
            {
                UseShellExecute = false,
                RedirectStandardOutput = true,
                RedirectStandardError = true,
            };
            using (var process = Process.Start(start))
            {
                string stdout = process.StandardOutput.ReadToEnd();
                string stderr = process.StandardError.ReadToEnd();
                process.WaitForExit();
                Assert.AreEqual(0, process.ExitCode, "vrparity replay: " + stderr);
                return Json.Object(Json.Parse(stdout), "vrparity replay --json");
            }
        }
    }
}
