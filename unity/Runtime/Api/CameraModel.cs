using System;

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
    }

    /// <summary>Marker dictionaries by OpenCV name (without <c>DICT_</c>), as in session.json.</summary>
    public static class Dictionaries
    {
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
            var field = typeof(VrParity.Interop.VrpConstants).GetField("VRP_DICTIONARY_" + key);
            if (field == null)
            {
                throw new ArgumentException("unknown marker dictionary '" + name + "' (expected an OpenCV name such as APRILTAG_36h11 or 4X4_50)", "name");
            }
            return (uint)field.GetRawConstantValue();
        }
    }
}
