using System;
using System.Collections.Generic;
using System.IO;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>The plain API's helpers: PNG, JSON, warning texts, overlay lines, frame checks.</summary>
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
        public void QualityWordsThePluginsWarningFlagsOnly()
        {
            // The thresholds are the plugin's: figures beyond them without a flag give no warning.
            var good = new VrpResult { samples_used = 30, samples_rejected = 20, position_std_error_mm = 3f, discarded_tilt_deg = 2.5f };
            Assert.IsEmpty(Quality.Warnings(good), "no flag, no warning");
            var tilted = good;
            tilted.warnings = VrpConstants.VRP_WARNING_LARGE_TILT_DISCARDED;
            Assert.AreEqual(1, Quality.Warnings(tilted).Count);
            StringAssert.Contains("2.5° of tilt", Quality.Warnings(tilted)[0]);
            var imprecise = good;
            imprecise.warnings = VrpConstants.VRP_WARNING_PRECISION_NOT_REACHED;
            StringAssert.Contains("precision", Quality.Warnings(imprecise)[0]);
            var outliers = good;
            outliers.warnings = VrpConstants.VRP_WARNING_MANY_OUTLIERS;
            StringAssert.Contains("20 of 50", Quality.Warnings(outliers)[0]);
            var all = good;
            all.warnings = 7u | 0x100u; // an unknown future bit is ignored
            Assert.AreEqual(3, Quality.Warnings(all).Count);
            Assert.IsTrue(Quality.Has(all, VrpConstants.VRP_WARNING_MANY_OUTLIERS));
            StringAssert.Contains("30 samples", Quality.Summary(good));
            Assert.AreEqual("", Quality.HintText(VrpHint.None));
            foreach (VrpHint h in Enum.GetValues(typeof(VrpHint)))
            {
                Assert.AreEqual(h != VrpHint.None, Quality.HintText(h).Length > 0, h.ToString());
            }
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
            string folder = Path.Combine(dir, "session");
            using (var ctx = new VrParityContext())
            {
                ctx.SetCamera(new CameraModel());
                ctx.StartRecording(folder);
                ctx.FeedVrPose(0, VrpPose.Identity, VrpPose.Identity);
                ctx.FeedVrPose(5, VrpPose.Identity, VrpPose.Identity);
                ctx.StopRecording();
                Assert.AreEqual(2UL, ctx.RecordStats.vr_poses_recorded);
                // A folder holding a session is not overwritten.
                var exists = Assert.Throws<VrParityArgumentException>(() => ctx.StartRecording(folder));
                StringAssert.StartsWith("vrp_record_start: ", exists.Message);
            }
            string poses = Path.Combine(folder, "vr_poses.csv");
            File.AppendAllText(poses, "10,0,0,0,0,0,0,1,0,0,nan,0,0,0,1\n");
            var e = Assert.Throws<FormatException>(() => RecordedSession.Load(folder));
            StringAssert.StartsWith(poses + " line 4: column 11", e.Message);
            File.WriteAllText(poses, "timestamp_us,wrong\n");
            e = Assert.Throws<FormatException>(() => RecordedSession.Load(folder));
            StringAssert.Contains("line 1: the header must be", e.Message);
        }
    }
}
