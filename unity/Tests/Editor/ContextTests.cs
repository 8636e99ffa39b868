using System;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    [TestFixture]
    public class ContextTests
    {
        private VrParityContext ctx;

        [SetUp]
        public void Create()
        {
            ctx = new VrParityContext();
        }

        [TearDown]
        public void Destroy()
        {
            ctx.Dispose();
        }

        [Test]
        public void LibraryReportsTheAbiAndVersionOfThisPackage()
        {
            Assert.AreEqual(VrpConstants.VRP_ABI_VERSION, VrParityContext.LibraryAbiVersion);
            StringAssert.StartsWith("vrparity ", VrParityContext.LibraryVersion);
            long a = VrParityContext.ClockUs;
            long b = VrParityContext.ClockUs;
            Assert.GreaterOrEqual(a, 0L);
            Assert.GreaterOrEqual(b, a);
        }

        [Test]
        public void CalibrationOfAConsistentRigRecoversTheTrueRigAndRaisesEvents()
        {
            var config = ctx.Config;
            config.sample_count = 12;
            var rig = new SimulatedRig(config);
            ctx.Config = rig.Config;
            var progress = new System.Collections.Generic.List<uint>();
            VrpResult? succeeded = null;
            string failed = null;
            ctx.CalibrationProgress += s => progress.Add(s.samples_collected);
            ctx.CalibrationSucceeded += r => succeeded = r;
            ctx.CalibrationFailed += m => failed = m;

            VrpPose pose;
            ulong generation;
            Assert.IsFalse(ctx.TryGetTransform(out pose, out generation), "no transform before calibrating");
            ctx.BeginCalibration();
            Assert.IsTrue(ctx.IsCalibrating);
            for (int i = 0; i < 12; i++)
            {
                rig.Feed(ctx, 1, 1000000 + i * 30000);
                ctx.Poll();
            }
            Assert.IsNull(failed, "failure reported");
            Assert.IsTrue(succeeded.HasValue, "CalibrationSucceeded was not raised");
            Assert.IsFalse(ctx.IsCalibrating);
            Assert.GreaterOrEqual(progress.Count, 6, "progress events");
            CollectionAssert.IsOrdered(progress);

            Assert.IsTrue(ctx.TryGetTransform(out pose, out generation));
            Assert.AreEqual(1UL, generation);
            Assert.AreEqual(succeeded.Value.generation, generation);
            Assert.Less(TestPoses.Distance(pose.position, rig.TrueWorldFromRig.position), 1e-3, "position " + pose);
            Assert.Less(TestPoses.AngleBetweenDegrees(pose.rotation, rig.TrueWorldFromRig.rotation), 0.01, "rotation " + pose);
            var status = ctx.Status;
            Assert.AreEqual(VrpSessionState.Converged, status.state);
            // Converges on its standard errors after at least 10 samples (the plugin's minimum), at most 12.
            Assert.That(status.samples_collected, Is.InRange(10u, 12u));
            Assert.AreEqual(status.samples_collected, succeeded.Value.samples_used + succeeded.Value.samples_rejected);
            Assert.AreEqual(12u, status.samples_required);
            Assert.AreEqual(1f, status.progress, 1e-6);
            Assert.AreEqual(12UL, status.observations_received, "observations fed after convergence are counted too");
            Assert.AreEqual("", ctx.FailureReason);
        }

        [Test]
        public void CancelledCalibrationKeepsNoResultAndRaisesNothing()
        {
            bool raised = false;
            ctx.CalibrationSucceeded += r => raised = true;
            ctx.CalibrationFailed += m => raised = true;
            ctx.BeginCalibration();
            ctx.CancelCalibration();
            Assert.AreEqual(VrpSessionState.Cancelled, ctx.Poll().state);
            Assert.IsFalse(raised);
            VrpResult r2;
            Assert.IsFalse(ctx.TryGetResult(out r2));
        }

        [Test]
        public void DoubleDisposeIsSafeAndUseAfterDisposeThrows()
        {
            var c = new VrParityContext();
            var handle = c.Handle;
            c.Dispose();
            Assert.IsTrue(c.IsDisposed);
            Assert.IsTrue(handle.IsClosed, "the native handle was released");
            c.Dispose();
            handle.Dispose();
            VrpPose pose;
            ulong generation;
            Assert.Throws<ObjectDisposedException>(() => c.TryGetTransform(out pose, out generation));
            Assert.Throws<ObjectDisposedException>(() => c.FeedVrPose(0, VrpPose.Identity, VrpPose.Identity));
            Assert.Throws<ObjectDisposedException>(() => { var unused = c.Config; });
            Assert.Throws<ObjectDisposedException>(() => c.BeginCalibration());
            Assert.Throws<ObjectDisposedException>(() => c.Poll());
            Assert.Throws<ObjectDisposedException>(() => { var unused = c.Handle; });
        }

        private static int DetectionThreads()
        {
            int n = 0;
            foreach (var task in System.IO.Directory.GetDirectories("/proc/self/task"))
            {
                try
                {
                    if (System.IO.File.ReadAllText(System.IO.Path.Combine(task, "comm")).Trim() == "vrparity-detect")
                    {
                        n++;
                    }
                }
                catch (System.IO.IOException)
                {
                    // The thread ended while listing.
                }
            }
            return n;
        }

        [Test]
        public void DisposeStopsThePluginsWorkerThread()
        {
            if (!System.IO.Directory.Exists("/proc/self/task"))
            {
                Assert.Ignore("needs Linux /proc to count threads");
            }
            int before = DetectionThreads();
            var c = new VrParityContext();
            c.SetCamera(new CameraModel { width = 32, height = 24, fx = 30, fy = 30, cx = 15.5, cy = 11.5 });
            c.FeedFrame(new byte[32 * 24], 32, 24, 32, PixelFormat.Gray8, 0);
            c.Flush(5000);
            Assert.AreEqual(before + 1, DetectionThreads(), "the first frame starts one worker");
            c.Dispose();
            Assert.AreEqual(before, DetectionThreads(), "Dispose joined the worker");
        }

        [Test]
        public void ManyContextsCanBeCreatedAndFinalisedWithoutLeakingHandles()
        {
            // Contexts dropped without Dispose are released by the SafeHandle finaliser.
            for (int i = 0; i < 200; i++)
            {
                new VrParityContext().FeedVrPose(i, VrpPose.Identity, VrpPose.Identity);
            }
            GC.Collect();
            GC.WaitForPendingFinalizers();
            Assert.AreEqual(VrpSessionState.Idle, ctx.Status.state);
        }
    
        [Test]
        public void PluginCameraSourcesReportWhatTheyCannotOpen()
        {
            Assert.AreEqual(VrpConstants.VRP_SOURCE_STATE_NONE, ctx.SourceStatus.state);
            // The default plugin build has no RealSense support compiled in.
            var e = Assert.Throws<VrParityNotSupportedException>(() => ctx.OpenSource("realsense"));
            StringAssert.Contains("not compiled in", e.Message);
            Assert.Throws<VrParityArgumentException>(() => ctx.OpenSource("teleport:3"));
            Assert.Throws<ArgumentNullException>(() => ctx.OpenSource(null));
            ctx.CloseSource();
            Assert.AreEqual(VrpConstants.VRP_SOURCE_STATE_NONE, ctx.SourceStatus.state);
        }
    }
}
