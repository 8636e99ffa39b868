using System;
using System.Runtime.InteropServices;

namespace VrParity
{
    /// <summary>Size checks of a managed pixel array before it is pinned for <c>vrp_feed_frame</c>.</summary>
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
