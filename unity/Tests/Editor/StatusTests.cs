using System;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>Every status code becomes its own exception type carrying the plugin's message.</summary>
    [TestFixture]
    public class StatusTests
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

        private static Type ExpectedType(VrpStatus s)
        {
            switch (s)
            {
                case VrpStatus.NullPointer: return typeof(VrParityNullPointerException);
                case VrpStatus.InvalidArgument: return typeof(VrParityArgumentException);
                case VrpStatus.NotFinite: return typeof(VrParityNotFiniteException);
                case VrpStatus.NotUnitQuaternion: return typeof(VrParityNotUnitQuaternionException);
                case VrpStatus.Busy: return typeof(VrParityBusyException);
                case VrpStatus.NoResult: return typeof(VrParityNoResultException);
                case VrpStatus.NotEnoughSamples: return typeof(VrParityNotEnoughSamplesException);
                case VrpStatus.CalibrationFailed: return typeof(VrParityCalibrationFailedException);
                case VrpStatus.BufferTooSmall: return typeof(VrParityBufferTooSmallException);
                case VrpStatus.InvalidConfig: return typeof(VrParityConfigException);
                case VrpStatus.CameraNotSet: return typeof(VrParityCameraNotSetException);
                case VrpStatus.Timeout: return typeof(VrParityTimeoutException);
                case VrpStatus.IoError: return typeof(VrParityIoException);
                case VrpStatus.BadFile: return typeof(VrParityBadFileException);
                case VrpStatus.NotSupported: return typeof(VrParityNotSupportedException);
                case VrpStatus.Panic: return typeof(VrParityPanicException);
                case VrpStatus.Internal: return typeof(VrParityInternalException);
            }
            return null;
        }

        [Test]
        public void EveryNonOkStatusMapsToItsOwnExceptionType()
        {
            var seen = new System.Collections.Generic.HashSet<Type>();
            foreach (VrpStatus s in Enum.GetValues(typeof(VrpStatus)))
            {
                if (s == VrpStatus.Ok)
                {
                    continue;
                }
                Type expected = ExpectedType(s);
                Assert.IsNotNull(expected, "no exception type listed for " + s + ": add it to VrParityException.Create");
                var e = VrParityException.Create(s, "message of " + s);
                Assert.AreEqual(expected, e.GetType(), s.ToString());
                Assert.AreEqual(s, e.Status);
                Assert.AreEqual("message of " + s, e.Message);
                Assert.IsTrue(seen.Add(e.GetType()), "two codes share " + e.GetType().Name);
                // The native name of every C# enum member exists (it is not "UNKNOWN").
                StringAssert.StartsWith("VRP_STATUS_", VrParityException.StatusName(s));
                Assert.AreNotEqual("VRP_STATUS_UNKNOWN", VrParityException.StatusName(s));
            }
            Assert.AreEqual(typeof(VrParityException), VrParityException.Create((VrpStatus)12345, "x").GetType());
            Assert.AreEqual("VRP_STATUS_UNKNOWN", VrParityException.StatusName((VrpStatus)12345));
        }

        private static T Throws<T>(TestDelegate code, string messageStart, string messagePart) where T : VrParityException
        {
            var e = Assert.Throws<T>(code);
            StringAssert.StartsWith(messageStart, e.Message);
            StringAssert.Contains(messagePart, e.Message);
            return e;
        }

        private static VrpPose Good
        {
            get { return VrpPose.Identity; }
        }

        [Test]
        public void InvalidArgumentCarriesThePluginMessage()
        {
            ctx.FeedVrPose(1000, Good, Good);
            var e = Throws<VrParityArgumentException>(() => ctx.FeedVrPose(10, Good, Good), "vrp_feed_vr_pose: ", "");
            Assert.AreEqual(VrpStatus.InvalidArgument, e.Status);
            // The message is exactly what the plugin stored.
            Assert.AreEqual(VrParityException.LastErrorForTests(ctx.Handle), e.Message);
            var config = ctx.Config;
            config.method = 99;
            Throws<VrParityArgumentException>(() => ctx.Config = config, "vrp_set_config: ", "method");
        }

        [Test]
        public void NotFiniteNamesTheArgument()
        {
            var bad = Good;
            bad.position.y = float.NaN;
            Throws<VrParityNotFiniteException>(() => ctx.FeedVrPose(0, Good, bad), "vrp_feed_vr_pose: ", "rig_from_center_eye");
            Throws<VrParityNotFiniteException>(() => ctx.FeedObservation(0, bad, Good), "vrp_feed_observation: ", "camera_from_table_marker");
            var cv = VrpCvPose.Create(0, 0, double.PositiveInfinity, 0, 0, 1);
            var good = VrpCvPose.Create(0, 0, 0, 0, 0, 1);
            Throws<VrParityNotFiniteException>(() => ctx.FeedObservationOpenCv(0, good, cv), "vrp_feed_observation_opencv: ", "camera_from_head_marker");
        }

        [Test]
        public void NotUnitQuaternionNamesTheField()
        {
            var config = ctx.Config;
            config.center_eye_from_head_marker.rotation = new VrpQuat(0f, 0f, 0f, 0.5f);
            Throws<VrParityNotUnitQuaternionException>(() => ctx.Config = config, "vrp_set_config: ", "config.center_eye_from_head_marker.rotation");
        }

        [Test]
        public void InvalidConfigKeepsTheOldConfiguration()
        {
            var before = ctx.Config;
            var config = before;
            config.head_marker_id = config.table_marker_id;
            Throws<VrParityConfigException>(() => ctx.Config = config, "vrp_set_config: ", "");
            config = before;
            config.sample_count = 0;
            Throws<VrParityConfigException>(() => ctx.Config = config, "vrp_set_config: ", "");
            Assert.AreEqual(before.head_marker_id, ctx.Config.head_marker_id);
            Assert.AreEqual(before.sample_count, ctx.Config.sample_count);
        }

        [Test]
        public void BusyWhileCollecting()
        {
            ctx.BeginCalibration();
            Throws<VrParityBusyException>(() => ctx.BeginCalibration(), "vrp_calibration_begin: ", "");
            var config = ctx.Config;
            Throws<VrParityBusyException>(() => ctx.Config = config, "vrp_set_config: ", "");
        }

        [Test]
        public void NoResultBeforeTheFirstCalibration()
        {
            Throws<VrParityNoResultException>(() => { var r = ctx.Result; }, "vrp_calibration_result: ", "no calibration has converged");
        }

        [Test]
        public void CalibrationFailedForInconsistentInputNamesTheReason()
        {
            // The real head is the virtual one turned upside down (a half-turn about X):
            // the yaw of that correction is undefined, which the plugin reports as a failure.
            var config = ctx.Config;
            config.sample_count = 3;
            ctx.Config = config;
            ctx.BeginCalibration();
            string failed = null;
            ctx.CalibrationFailed += m => failed = m;
            VrParityCalibrationFailedException thrown = null;
            var virtualHead = config.center_eye_from_head_marker; // rig and eye at the identity
            var flipped = TestPoses.Pose(virtualHead.position.x, -virtualHead.position.y, -virtualHead.position.z,
                TestPoses.Multiply(new VrpQuat(1f, 0f, 0f, 0f), virtualHead.rotation));
            for (int i = 0; i < 3 && thrown == null; i++)
            {
                long t = 100000 + i * 30000;
                try
                {
                    ctx.FeedVrPose(t - 1000, Good, Good);
                    ctx.FeedObservation(t, Good, flipped);
                    ctx.FeedVrPose(t + 1000, Good, Good);
                }
                catch (VrParityCalibrationFailedException e)
                {
                    thrown = e;
                }
            }
            ctx.Poll();
            if (thrown == null)
            {
                Assert.Fail("the plugin accepted the upside-down head (state " + ctx.Status.state + ")");
            }
            StringAssert.StartsWith("vrp_feed_", thrown.Message);
            Assert.AreEqual(VrpSessionState.Failed, ctx.Status.state);
            Assert.IsNotNull(failed, "CalibrationFailed event");
            Assert.AreEqual(failed, ctx.FailureReason);
            StringAssert.Contains(failed, thrown.Message);
        }

        [Test]
        public void BufferTooSmallIsHandledInsideTheMessageCopy()
        {
            // A message far longer than any first guess still arrives whole.
            var bad = Good;
            bad.position.x = float.NaN;
            var e = Assert.Throws<VrParityNotFiniteException>(() => ctx.FeedObservation(0, Good, bad));
            UIntPtr needed;
            var small = new byte[4];
            var s = NativeMethods.vrp_last_error(ctx.Handle, small, new UIntPtr((uint)small.Length), out needed);
            Assert.AreEqual(VrpStatus.BufferTooSmall, s);
            Assert.AreEqual(e.Message.Length + 1, (int)needed.ToUInt32());
            Assert.AreEqual(0, small[3], "truncated copy is NUL-terminated");
            var ex = VrParityException.Create(s, "vrp_last_error: buffer too small");
            Assert.IsInstanceOf<VrParityBufferTooSmallException>(ex);
        }

        [Test]
        public void NullPointerFromTheRawApiIsReported()
        {
            // The safe API never passes NULL; the raw one can (buf NULL with a length).
            UIntPtr needed;
            var s = NativeMethods.vrp_last_error(ctx.Handle, null, new UIntPtr(8), out needed);
            Assert.AreEqual(VrpStatus.NullPointer, s);
            var e = Assert.Throws<VrParityNullPointerException>(() => VrParityException.CheckNoContext(s, "vrp_last_error"));
            Assert.AreEqual("vrp_last_error: VRP_STATUS_NULL_POINTER", e.Message);
        }
    }
}
