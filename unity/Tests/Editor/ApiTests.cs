using System;
using System.Collections.Generic;
using System.IO;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>The plain API's helpers: PNG, JSON, save/load, warnings, overlay lines, frame checks.</summary>
    [TestFixture]
    public class ApiTests
    {
        private string dir;

        [SetUp]
        public void MakeDir()
        {
            dir = Path.Combine(Path.GetTempPath(), "vrparity-api-" + Guid.NewGuid().ToString("N"));
            Directory.CreateDirectory(dir);
        }

        [TearDown]
        public void RemoveDir()
        {
            Directory.Delete(dir, true);
        }

        [Test]
        public void PngRoundTripsGreyRgbAndRgba()
        {
            var rng = new Random(5);
            foreach (int channels in new[] { 1, 3, 4 })
            {
                int w = 37, h = 23;
                var pixels = new byte[w * h * channels];
                rng.NextBytes(pixels);
                var back = Png.Decode(Png.Encode(pixels, w, h, channels));
                Assert.AreEqual(w, back.Width);
                Assert.AreEqual(h, back.Height);
                Assert.AreEqual(channels, back.Channels);
                CollectionAssert.AreEqual(pixels, back.Pixels, channels + " channels");
            }
        }

        [Test]
        public void PngRejectsWhatItCannotRead()
        {
            var e = Assert.Throws<FormatException>(() => Png.Decode(new byte[] { 1, 2, 3, 4, 5, 6, 7, 8, 9 }));
            StringAssert.Contains("not a PNG", e.Message);
            var png = Png.Encode(new byte[16], 4, 4, 1);
            png[24] = 16; // IHDR bit depth
            e = Assert.Throws<FormatException>(() => Png.Decode(png));
            StringAssert.Contains("bit depth 16", e.Message);
        }

        [Test]
        public void JsonParsesNestedValuesAndNamesTheLineOfAnError()
        {
            var o = Json.Object(Json.Parse("{\"a\": [1, -2.5e-3, true, null], \"b\": {\"s\": \"x\\\"\\u0041\"}}"), "root");
            var a = (List<object>)o["a"];
            Assert.AreEqual(1.0, a[0]);
            Assert.AreEqual(-2.5e-3, a[1]);
            Assert.AreEqual(true, a[2]);
            Assert.IsNull(a[3]);
            Assert.AreEqual("x\"A", Json.GetString(Json.Object(o["b"], "b"), "s", "b"));
            var e = Assert.Throws<FormatException>(() => Json.Parse("{\n\"a\": 1,\n\"b\": }"));
            StringAssert.StartsWith("JSON line 3", e.Message);
            e = Assert.Throws<FormatException>(() => Json.GetNumbers(o, "a", 4, "root"));
            StringAssert.Contains("root.a[2] must be a number", e.Message);
        }

        [Test]
        public void SavedCalibrationLoadsBackExactly()
        {
            var r = new VrpResult();
            r.generation = 3;
            r.world_from_rig = TestPoses.Pose(0.765f, -0.00025f, -0.289f, TestPoses.Yaw(170.7));
            r.method = VrpConstants.VRP_METHOD_PAPER;
            r.samples_used = 26;
            r.samples_rejected = 2;
            r.position_residual_rms_mm = 1.72f;
            r.position_std_error_mm = 0.337f;
            r.yaw_spread_deg = 0.2936f;
            r.yaw_std_error_deg = 0.0576f;
            r.discarded_tilt_deg = 0.24f;
            r.floor_tilt_deg = 0.01f;
            r.yaw_from_rotation_deg = 116.77f;
            r.yaw_from_positions_deg = 116.5f;
            r.has_yaw_from_positions = 1;
            r.head_motion_m = 0.031f;
            string path = Path.Combine(dir, "sub", "calibration.json");
            CalibrationStore.Save(path, r);
            CalibrationStore.Save(path, r); // overwrites
            var back = CalibrationStore.Load(path);
            Assert.AreEqual(r, back, "every field, bit for bit");
            Assert.IsFalse(File.Exists(path + ".tmp"));

            File.WriteAllText(path, File.ReadAllText(path).Replace("\"samples_used\"", "\"samples_usd\""));
            var e = Assert.Throws<FormatException>(() => CalibrationStore.Load(path));
            StringAssert.StartsWith(path + ": ", e.Message);
            StringAssert.Contains("samples_used", e.Message);
        }

        [Test]
        public void QualityWarningsFireOnTheirThresholdsOnly()
        {
            var good = new VrpResult { samples_used = 30, position_std_error_mm = 0.3f, yaw_std_error_deg = 0.03f, discarded_tilt_deg = 0.5f };
            Assert.IsEmpty(Quality.Warnings(good));
            var tilted = good;
            tilted.discarded_tilt_deg = 2.5f;
            StringAssert.Contains("2.5° of tilt", Quality.Warnings(tilted)[0]);
            var imprecise = good;
            imprecise.yaw_std_error_deg = 0.2f;
            StringAssert.Contains("precision", Quality.Warnings(imprecise)[0]);
            var outliers = good;
            outliers.samples_rejected = 11;
            StringAssert.Contains("11 of 41", Quality.Warnings(outliers)[0]);
            var floor = good;
            floor.floor_tilt_deg = 3f;
            StringAssert.Contains("floor tilts", Quality.Warnings(floor)[0]);
            StringAssert.Contains("30 samples", Quality.Summary(good));
        }

        [Test]
        public void LinePixelsRunFromEndToEndWithoutGaps()
        {
            foreach (var seg in new[] { new[] { 0, 0, 5, 2 }, new[] { 7, 7, 7, 7 }, new[] { 3, 9, -4, 0 }, new[] { 0, 0, 0, -6 } })
            {
                var line = new LinePixels(seg[0], seg[1], seg[2], seg[3]);
                int n = 0, px = 0, py = 0;
                while (line.MoveNext())
                {
                    if (n == 0)
                    {
                        Assert.AreEqual(seg[0], line.X);
                        Assert.AreEqual(seg[1], line.Y);
                    }
                    else
                    {
                        Assert.LessOrEqual(Math.Abs(line.X - px), 1);
                        Assert.LessOrEqual(Math.Abs(line.Y - py), 1);
                    }
                    px = line.X;
                    py = line.Y;
                    n++;
                }
                Assert.AreEqual(seg[2], px);
                Assert.AreEqual(seg[3], py);
                Assert.AreEqual(Math.Max(Math.Abs(seg[2] - seg[0]), Math.Abs(seg[3] - seg[1])) + 1, n);
            }
        }

        [Test]
        public void DictionaryNamesMapToTheHeaderValues()
        {
            Assert.AreEqual(VrpConstants.VRP_DICTIONARY_APRILTAG_36H11, Dictionaries.FromName("APRILTAG_36h11"));
            Assert.AreEqual(VrpConstants.VRP_DICTIONARY_4X4_50, Dictionaries.FromName("DICT_4X4_50"));
            var e = Assert.Throws<ArgumentException>(() => Dictionaries.FromName("APRILTAG_99"));
            StringAssert.Contains("APRILTAG_99", e.Message);
            // PixelFormat is the header's VRP_PIXEL_FORMAT_*.
            Assert.AreEqual(VrpConstants.VRP_PIXEL_FORMAT_GRAY8, (uint)PixelFormat.Gray8);
            Assert.AreEqual(VrpConstants.VRP_PIXEL_FORMAT_RGB24, (uint)PixelFormat.Rgb24);
            Assert.AreEqual(VrpConstants.VRP_PIXEL_FORMAT_RGBA32, (uint)PixelFormat.Rgba32);
            Assert.AreEqual(VrpConstants.VRP_PIXEL_FORMAT_BGRA32, (uint)PixelFormat.Bgra32);
        }

        [Test]
        public void FrameErrorsAreNamed()
        {
            using (var ctx = new VrParityContext())
            {
                var frame = new byte[64 * 48];
                var e1 = Assert.Throws<VrParityCameraNotSetException>(() => ctx.FeedFrame(frame, 64, 48, 64, PixelFormat.Gray8, 0));
                StringAssert.StartsWith("vrp_feed_frame: ", e1.Message);
                ctx.SetCamera(new CameraModel { width = 64, height = 48, fx = 60, fy = 60, cx = 31.5, cy = 23.5 });
                var e2 = Assert.Throws<VrParityArgumentException>(() => ctx.FeedFrame(new byte[32 * 48], 32, 48, 32, PixelFormat.Gray8, 0));
                StringAssert.StartsWith("vrp_feed_frame: ", e2.Message);
                var e3 = Assert.Throws<ArgumentException>(() => ctx.FeedFrame(frame, 64, 48, 256, PixelFormat.Rgba32, 0));
                StringAssert.Contains("needs 12288", e3.Message);
                var e4 = Assert.Throws<VrParityArgumentException>(() => ctx.SetCamera(new CameraModel { width = 64, height = 48, fx = -1, fy = 60, cx = 31.5, cy = 23.5 }));
                StringAssert.Contains("fx = -1", e4.Message);
                ctx.FeedFrame(frame, 64, 48, -64, PixelFormat.Gray8, 0);
                ctx.Flush(5000);
                var stats = ctx.FrameStats;
                Assert.AreEqual(1UL, stats.frames_received);
                Assert.AreEqual(1UL, stats.frames_processed);
                Assert.AreEqual(0UL, stats.frames_usable, "a blank frame shows no marker");
                long ts;
                Assert.AreEqual(0, ctx.GetDetections(new VrpDetection[4], out ts));
            }
        }

        [Test]
        public void RecordedSessionErrorsNameTheFileAndLine()
        {
            var camera = new CameraModel();
            using (var rec = new SessionRecorder(dir, camera, VrParityContext.DefaultConfig))
            {
                rec.AddVrPose(0, VrpPose.Identity, VrpPose.Identity);
                Assert.Throws<ArgumentException>(() => rec.AddVrPose(-1, VrpPose.Identity, VrpPose.Identity));
            }
            Assert.Throws<IOException>(() => new SessionRecorder(dir, camera, VrParityContext.DefaultConfig));
            string poses = Path.Combine(dir, "vr_poses.csv");
            File.AppendAllText(poses, "10,0,0,0,0,0,0,1,0,0,nan,0,0,0,1\n");
            var e = Assert.Throws<FormatException>(() => RecordedSession.Load(dir));
            StringAssert.StartsWith(poses + " line 3: column 11", e.Message);
            File.WriteAllText(poses, "timestamp_us,wrong\n");
            e = Assert.Throws<FormatException>(() => RecordedSession.Load(dir));
            StringAssert.Contains("line 1: the header must be", e.Message);
        }
    }
}
