using System;
using System.Globalization;
using System.IO;
using System.Runtime.InteropServices;
using System.Text;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// Records a session folder in the format <c>vrparity replay</c> reads (DESIGN §7):
    /// every frame as a top-down PNG, the VR poses as CSV. Frames are written on the
    /// calling thread (PNG encoding allocates): a diagnostic tool, not for the hot path
    /// of a production build.
    /// </summary>
    public sealed class SessionRecorder : IDisposable
    {
        private readonly string folder;
        private StreamWriter frames;
        private StreamWriter poses;
        private byte[] scratch = new byte[0];
        private long lastPoseUs = long.MinValue;

        public int FrameCount { get; private set; }
        public int VrPoseCount { get; private set; }
        public string Folder { get { return folder; } }

        /// <summary>Creates <paramref name="folder"/> (which must be empty or missing) and writes session.json.</summary>
        public SessionRecorder(string folder, CameraModel camera, VrpConfig config)
        {
            if (Directory.Exists(folder) && Directory.GetFileSystemEntries(folder).Length > 0)
            {
                throw new IOException("recording folder " + folder + " is not empty");
            }
            this.folder = folder;
            Directory.CreateDirectory(Path.Combine(folder, "frames"));
            File.WriteAllText(Path.Combine(folder, "session.json"), SessionJson(camera, config));
            frames = new StreamWriter(Path.Combine(folder, "frames.csv"), false, new UTF8Encoding(false));
            frames.NewLine = "\n";
            frames.WriteLine("timestamp_us,file");
            poses = new StreamWriter(Path.Combine(folder, "vr_poses.csv"), false, new UTF8Encoding(false));
            poses.NewLine = "\n";
            poses.WriteLine("timestamp_us,rig_px,rig_py,rig_pz,rig_qx,rig_qy,rig_qz,rig_qw,eye_px,eye_py,eye_pz,eye_qx,eye_qy,eye_qz,eye_qw");
        }

        private static void Pose(StringBuilder sb, string name, VrpPose p)
        {
            sb.Append("  \"").Append(name).Append("\": {\"position\": [")
                .Append(Json.Number(p.position.x)).Append(", ").Append(Json.Number(p.position.y)).Append(", ").Append(Json.Number(p.position.z))
                .Append("], \"rotation\": [")
                .Append(Json.Number(p.rotation.x)).Append(", ").Append(Json.Number(p.rotation.y)).Append(", ")
                .Append(Json.Number(p.rotation.z)).Append(", ").Append(Json.Number(p.rotation.w)).Append("]}");
        }

        internal static string SessionJson(CameraModel c, VrpConfig config)
        {
            var d = c.distortion ?? new double[5];
            if (d.Length != 5)
            {
                throw new ArgumentException("camera distortion must have 5 values (k1, k2, p1, p2, k3)");
            }
            var sb = new StringBuilder();
            sb.Append("{\n  \"format\": \"vrparity-session\", \"version\": 1,\n");
            sb.AppendFormat(CultureInfo.InvariantCulture, "  \"camera\": {{\"width\": {0}, \"height\": {1}, \"fx\": {2}, \"fy\": {3}, \"cx\": {4}, \"cy\": {5}, \"distortion\": [{6}, {7}, {8}, {9}, {10}]}},\n",
                c.width, c.height, Json.Number(c.fx), Json.Number(c.fy), Json.Number(c.cx), Json.Number(c.cy),
                Json.Number(d[0]), Json.Number(d[1]), Json.Number(d[2]), Json.Number(d[3]), Json.Number(d[4]));
            sb.Append("  \"dictionary\": ");
            Json.WriteString(sb, c.dictionary);
            sb.Append(",\n");
            sb.AppendFormat(CultureInfo.InvariantCulture, "  \"table_marker\": {{\"id\": {0}, \"size_m\": {1}}},\n", config.table_marker_id, Json.Number(config.table_marker_size_m));
            sb.AppendFormat(CultureInfo.InvariantCulture, "  \"head_marker\": {{\"id\": {0}, \"size_m\": {1}}},\n", config.head_marker_id, Json.Number(config.head_marker_size_m));
            Pose(sb, "world_from_table_marker", config.world_from_table_marker);
            sb.Append(",\n");
            Pose(sb, "center_eye_from_head_marker", config.center_eye_from_head_marker);
            sb.Append("\n}\n");
            return sb.ToString();
        }

        private void CheckOpen()
        {
            if (frames == null)
            {
                throw new ObjectDisposedException("SessionRecorder", "the recording was closed");
            }
        }

        /// <summary>Appends the VR tracking state at <paramref name="timestampUs"/> (non-decreasing).</summary>
        public void AddVrPose(long timestampUs, VrpPose worldFromRig, VrpPose rigFromCenterEye)
        {
            CheckOpen();
            if (timestampUs < lastPoseUs)
            {
                throw new ArgumentException("VR pose timestamps must not decrease", "timestampUs");
            }
            lastPoseUs = timestampUs;
            var inv = CultureInfo.InvariantCulture;
            poses.Write(timestampUs.ToString(inv));
            foreach (var p in new[] { worldFromRig, rigFromCenterEye })
            {
                poses.Write(',');
                poses.Write(Json.Number(p.position.x)); poses.Write(',');
                poses.Write(Json.Number(p.position.y)); poses.Write(',');
                poses.Write(Json.Number(p.position.z)); poses.Write(',');
                poses.Write(Json.Number(p.rotation.x)); poses.Write(',');
                poses.Write(Json.Number(p.rotation.y)); poses.Write(',');
                poses.Write(Json.Number(p.rotation.z)); poses.Write(',');
                poses.Write(Json.Number(p.rotation.w));
            }
            poses.WriteLine();
            VrPoseCount++;
        }

        /// <summary>
        /// Appends one frame, laid out as for <c>vrp_feed_frame</c>: <paramref name="strideBytes"/>
        /// &lt; 0 for bottom-up rows (Unity textures). BGRA is stored as RGBA.
        /// </summary>
        public unsafe void AddFrame(IntPtr pixels, int width, int height, int strideBytes, PixelFormat format, long timestampUs)
        {
            CheckOpen();
            if (pixels == IntPtr.Zero)
            {
                throw new ArgumentNullException("pixels");
            }
            int bpp = PixelFormats.BytesPerPixel(format);
            int row = width * bpp;
            if (width <= 0 || height <= 0 || Math.Abs(strideBytes) < row)
            {
                throw new ArgumentException(string.Format("bad frame size {0}x{1}, stride {2}", width, height, strideBytes));
            }
            int channels = format == PixelFormat.Gray8 ? 1 : format == PixelFormat.Rgb24 ? 3 : 4;
            if (scratch.Length != row * height)
            {
                scratch = new byte[row * height];
            }
            byte* src = (byte*)pixels;
            for (int y = 0; y < height; y++)
            {
                // Memory row y is image row y (top-down) or height-1-y (bottom-up).
                int imageRow = strideBytes > 0 ? y : height - 1 - y;
                byte* s = src + (long)y * Math.Abs(strideBytes);
                int d = imageRow * row;
                if (format == PixelFormat.Bgra32)
                {
                    for (int x = 0; x < width; x++)
                    {
                        scratch[d + 4 * x] = s[4 * x + 2];
                        scratch[d + 4 * x + 1] = s[4 * x + 1];
                        scratch[d + 4 * x + 2] = s[4 * x];
                        scratch[d + 4 * x + 3] = s[4 * x + 3];
                    }
                }
                else
                {
                    for (int x = 0; x < row; x++)
                    {
                        scratch[d + x] = s[x];
                    }
                }
            }
            string file = string.Format(CultureInfo.InvariantCulture, "frames/{0:D6}.png", FrameCount);
            File.WriteAllBytes(Path.Combine(folder, file), Png.Encode(scratch, width, height, channels));
            frames.Write(timestampUs.ToString(CultureInfo.InvariantCulture));
            frames.Write(',');
            frames.WriteLine(file);
            FrameCount++;
        }

        /// <summary><see cref="AddFrame(IntPtr,int,int,int,PixelFormat,long)"/> for a managed array (byte[], Color32[], ...).</summary>
        public void AddFrame(Array pixels, int width, int height, int strideBytes, PixelFormat format, long timestampUs)
        {
            FrameBuffer.CheckSize(pixels, width, height, strideBytes, format);
            var pin = System.Runtime.InteropServices.GCHandle.Alloc(pixels, System.Runtime.InteropServices.GCHandleType.Pinned);
            try
            {
                AddFrame(pin.AddrOfPinnedObject(), width, height, strideBytes, format, timestampUs);
            }
            finally
            {
                pin.Free();
            }
        }

        /// <summary>Closes the CSV files. Safe to call more than once.</summary>
        public void Dispose()
        {
            if (frames != null)
            {
                frames.Dispose();
                poses.Dispose();
                frames = null;
                poses = null;
            }
        }
    }

    internal static class FrameBuffer
    {
        // Marshal.SizeOf of the last element type seen: the per-frame check allocates nothing.
        private static Type lastElementType;
        private static int lastElementSize;

        public static int ElementSize(Array pixels)
        {
            Type t = pixels.GetType().GetElementType();
            if (t != lastElementType)
            {
                if (!t.IsValueType)
                {
                    throw new ArgumentException("pixels must be an array of bytes or of pixel structs", "pixels");
                }
                lastElementSize = Marshal.SizeOf(t);
                lastElementType = t;
            }
            return lastElementSize;
        }

        public static long ByteLength(Array pixels)
        {
            return (long)pixels.Length * ElementSize(pixels);
        }

        /// <summary>Checks that a managed pixel array holds the bytes a frame of this layout reads.</summary>
        public static void CheckSize(Array pixels, int width, int height, int strideBytes, PixelFormat format)
        {
            if (pixels == null)
            {
                throw new ArgumentNullException("pixels");
            }
            if (width <= 0 || height <= 0)
            {
                throw new ArgumentException(string.Format("frame size {0}x{1} must be positive", width, height));
            }
            long need = (long)(height - 1) * Math.Abs((long)strideBytes) + (long)width * PixelFormats.BytesPerPixel(format);
            long have = ByteLength(pixels);
            if (have < need)
            {
                throw new ArgumentException(string.Format(
                    "pixels holds {0} bytes, a {1}x{2} {3} frame with stride {4} needs {5}", have, width, height, format, strideBytes, need), "pixels");
            }
        }
    }
}
