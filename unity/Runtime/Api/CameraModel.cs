using System;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>Layout of the pixels of a frame; the values of <c>VRP_PIXEL_FORMAT_*</c>.</summary>
    public enum PixelFormat : uint
    {
        Gray8 = 1,
        Rgb24 = 2,
        /// <summary>Unity's Color32 / TextureFormat.RGBA32.</summary>
        Rgba32 = 3,
        /// <summary>TextureFormat.BGRA32.</summary>
        Bgra32 = 4,
    }

    public static class PixelFormats
    {
        public static int BytesPerPixel(PixelFormat format)
        {
            switch (format)
            {
                case PixelFormat.Gray8: return 1;
                case PixelFormat.Rgb24: return 3;
                case PixelFormat.Rgba32: return 4;
                case PixelFormat.Bgra32: return 4;
            }
            throw new ArgumentException("unknown pixel format " + (uint)format, "format");
        }
    }

    /// <summary>
    /// The physical camera: size, OpenCV pinhole intrinsics (pixel (0, 0) is the
    /// centre of the top-left pixel, rows top-down) and distortion (k1, k2, p1, p2, k3),
    /// and the marker dictionary by OpenCV name without <c>DICT_</c> (DESIGN §7).
    /// </summary>
    [Serializable]
    public sealed class CameraModel
    {
        public int width = 1280;
        public int height = 720;
        public double fx = 910.0;
        public double fy = 910.0;
        public double cx = 639.5;
        public double cy = 359.5;
        public double[] distortion = new double[5];
        public string dictionary = "APRILTAG_36h11";

        public CameraModel Clone()
        {
            var c = (CameraModel)MemberwiseClone();
            c.distortion = (double[])(distortion ?? new double[5]).Clone();
            return c;
        }

        /// <summary>
        /// The same camera at another resolution of the same field of view: focal
        /// lengths scale with the size, and the principal point with it around the
        /// pixel-centre convention (pixel (0, 0) is the centre of the top-left pixel).
        /// Distortion coefficients are resolution-independent.
        /// </summary>
        public CameraModel ScaledTo(int newWidth, int newHeight)
        {
            double sx = (double)newWidth / width, sy = (double)newHeight / height;
            var c = Clone();
            c.width = newWidth;
            c.height = newHeight;
            c.fx = fx * sx;
            c.fy = fy * sy;
            c.cx = (cx + 0.5) * sx - 0.5;
            c.cy = (cy + 0.5) * sy - 0.5;
            return c;
        }
    }

    /// <summary>Marker dictionaries by OpenCV name (without <c>DICT_</c>), as in session.json.</summary>
    public static class Dictionaries
    {
        // A table, not reflection over VrpConstants: IL2CPP's managed code stripping
        // may drop const fields looked up by name. HeaderTests checks it against the header.
        private static readonly System.Collections.Generic.Dictionary<string, uint> Table = new System.Collections.Generic.Dictionary<string, uint>
        {
            { "4X4_50", VrpConstants.VRP_DICTIONARY_4X4_50 },
            { "4X4_100", VrpConstants.VRP_DICTIONARY_4X4_100 },
            { "4X4_250", VrpConstants.VRP_DICTIONARY_4X4_250 },
            { "4X4_1000", VrpConstants.VRP_DICTIONARY_4X4_1000 },
            { "5X5_50", VrpConstants.VRP_DICTIONARY_5X5_50 },
            { "5X5_100", VrpConstants.VRP_DICTIONARY_5X5_100 },
            { "5X5_250", VrpConstants.VRP_DICTIONARY_5X5_250 },
            { "5X5_1000", VrpConstants.VRP_DICTIONARY_5X5_1000 },
            { "6X6_50", VrpConstants.VRP_DICTIONARY_6X6_50 },
            { "6X6_100", VrpConstants.VRP_DICTIONARY_6X6_100 },
            { "6X6_250", VrpConstants.VRP_DICTIONARY_6X6_250 },
            { "6X6_1000", VrpConstants.VRP_DICTIONARY_6X6_1000 },
            { "7X7_50", VrpConstants.VRP_DICTIONARY_7X7_50 },
            { "7X7_100", VrpConstants.VRP_DICTIONARY_7X7_100 },
            { "7X7_250", VrpConstants.VRP_DICTIONARY_7X7_250 },
            { "7X7_1000", VrpConstants.VRP_DICTIONARY_7X7_1000 },
            { "ARUCO_ORIGINAL", VrpConstants.VRP_DICTIONARY_ARUCO_ORIGINAL },
            { "APRILTAG_16H5", VrpConstants.VRP_DICTIONARY_APRILTAG_16H5 },
            { "APRILTAG_25H9", VrpConstants.VRP_DICTIONARY_APRILTAG_25H9 },
            { "APRILTAG_36H10", VrpConstants.VRP_DICTIONARY_APRILTAG_36H10 },
            { "APRILTAG_36H11", VrpConstants.VRP_DICTIONARY_APRILTAG_36H11 },
        };

        /// <summary>The names the table knows (upper case, without DICT_).</summary>
        public static System.Collections.Generic.IEnumerable<string> Names { get { return Table.Keys; } }

        /// <summary>The <c>VRP_DICTIONARY_*</c> value of a name such as "APRILTAG_36h11" or "4X4_50".</summary>
        public static uint FromName(string name)
        {
            if (string.IsNullOrEmpty(name))
            {
                throw new ArgumentException("the marker dictionary name is empty", "name");
            }
            string key = name.ToUpperInvariant();
            if (key.StartsWith("DICT_"))
            {
                key = key.Substring(5);
            }
            uint value;
            if (!Table.TryGetValue(key, out value))
            {
                throw new ArgumentException("unknown marker dictionary '" + name + "' (expected an OpenCV name such as APRILTAG_36h11 or 4X4_50)", "name");
            }
            return value;
        }
    }
}
