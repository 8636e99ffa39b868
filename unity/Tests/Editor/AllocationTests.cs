using System;
using System.Reflection;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The per-frame calls allocate nothing on the managed heap. Counted with
    /// GC.GetAllocatedBytesForCurrentThread (mono 6, .NET Standard 2.1), exact to
    /// the byte; a sanity check proves the counter sees a 1-object allocation.
    /// </summary>
    [TestFixture]
    public class AllocationTests
    {
        private static Func<long> allocatedBytes;

        private static long AllocatedBytes()
        {
            if (allocatedBytes == null)
            {
                MethodInfo m = typeof(GC).GetMethod("GetAllocatedBytesForCurrentThread", BindingFlags.Public | BindingFlags.Static);
                if (m == null)
                {
                    Assert.Ignore("GC.GetAllocatedBytesForCurrentThread is not available on this runtime");
                }
                allocatedBytes = (Func<long>)Delegate.CreateDelegate(typeof(Func<long>), m);
            }
            return allocatedBytes();
        }

        internal static long Measure(Action body, int iterations)
        {
            body(); // JIT, first-call caches
            body();
            long before = AllocatedBytes();
            for (int i = 0; i < iterations; i++)
            {
                body();
            }
            return AllocatedBytes() - before;
        }

        private static object sink;
        private static VrpHint hintSink;
        public static VrpHint HintSink { get { return hintSink; } }

        public static object Sink { get { return sink; } }

        [Test]
        public void TheCounterSeesASingleSmallAllocation()
        {
            long bytes = Measure(() => { sink = new object(); }, 100);
            Assert.GreaterOrEqual(bytes, 100 * 8, "the allocation counter does not work here");
        }

        [Test]
        public void FeedingVrPosesReadingTheTransformAndPollingAllocateNothing()
        {
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.sample_count = 5;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                ctx.BeginCalibration();
                rig.Feed(ctx, 5, 0);
                ctx.Poll();
                VrpPose pose;
                ulong generation;
                Assert.IsTrue(ctx.TryGetTransform(out pose, out generation), "calibrated");

                long t = 10000000;
                var eye = rig.RigFromCenterEye(0);
                var worldFromRig = rig.CurrentWorldFromRig;
                long bytes = Measure(() =>
                {
                    ctx.FeedVrPose(t++, worldFromRig, eye);
                    VrpPose p;
                    ulong g;
                    ctx.TryGetTransform(out p, out g);
                    ctx.Poll();
                    var details = ctx.StatusDetails; // the component reads the hint every frame
                    hintSink = details.hint;
                }, 2000);
                Assert.AreEqual(0L, bytes, "bytes allocated by 2000 frames of FeedVrPose + TryGetTransform + Poll + StatusDetails");
            }
        }

        [Test]
        public void FeedingObservationsWhileCollectingAllocatesNothing()
        {
            using (var ctx = new VrParityContext())
            {
                var config = ctx.Config;
                config.sample_count = 1000;
                var rig = new SimulatedRig(config);
                ctx.Config = rig.Config;
                ctx.BeginCalibration();
                int i = 0;
                int converged = 0;
                ctx.CalibrationSucceeded += r => converged++;
                long bytes = Measure(() =>
                {
                    if (!ctx.IsCalibrating)
                    {
                        ctx.BeginCalibration();
                    }
                    rig.FeedPrecomputed(ctx, i++);
                    ctx.Poll();
                    hintSink = ctx.StatusDetails.hint;
                }, 300);
                Assert.AreEqual(0L, bytes, "bytes allocated by 300 observations with their VR poses, calibrating again after each success");
                // Consistent samples converge after the plugin's minimum of 10: the success path ran many times.
                Assert.Greater(converged, 20);
            }
        }
    }

    internal static class AllocationTestsAccess
    {
        public static long Measure(Action body, int iterations)
        {
            return AllocationTests.Measure(body, iterations);
        }
    }
}
