using System;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// The camera preview's pixels: RGBA32 rows bottom-up (Unity's texture layout),
    /// with the detections outlined. Redrawn only when a new frame or new detections
    /// arrived (<see cref="NeedsRedraw"/>); the buffer is reused, so a redraw allocates
    /// nothing unless the frame size changes.
    /// </summary>
    public sealed class PreviewCanvas
    {
        private long frameStamp = long.MinValue;
        private long detectionStamp = long.MinValue;

        public int Width { get; private set; }
        public int Height { get; private set; }
        /// <summary>RGBA32, rows bottom-up: for <c>Texture2D.SetPixelData</c>.</summary>
        public byte[] Pixels { get; private set; }

        /// <summary>
        /// True when the frame (by its stamp, any value that changes per frame) or the
        /// detections (their timestamp) changed since the last redraw; records them.
        /// </summary>
        public bool NeedsRedraw(long newFrameStamp, long newDetectionStamp)
        {
            if (newFrameStamp == frameStamp && newDetectionStamp == detectionStamp)
            {
                return false;
            }
            frameStamp = newFrameStamp;
            detectionStamp = newDetectionStamp;
            return true;
        }

        /// <summary>Forget the last frame (the source changed): the next call redraws.</summary>
        public void Invalidate()
        {
            frameStamp = long.MinValue;
            detectionStamp = long.MinValue;
        }

        private void Ensure(int w, int h)
        {
            if (Pixels == null || Width != w || Height != h)
            {
                Width = w;
                Height = h;
                Pixels = new byte[w * h * 4];
            }
        }

        /// <summary>Copies a top-down grey, RGB or RGBA image (a recorded frame) into the canvas.</summary>
        public void CopyTopDown(byte[] src, int w, int h, int channels)
        {
            Ensure(w, h);
            var dst = Pixels;
            for (int y = 0; y < h; y++)
            {
                int s = y * w * channels;
                int d = (h - 1 - y) * w * 4;
                if (channels == 4)
                {
                    Buffer.BlockCopy(src, s, dst, d, w * 4);
                    continue;
                }
                for (int x = 0; x < w; x++, s += channels, d += 4)
                {
                    byte r = src[s];
                    dst[d] = r;
                    dst[d + 1] = channels == 1 ? r : src[s + 1];
                    dst[d + 2] = channels == 1 ? r : src[s + 2];
                    dst[d + 3] = 255;
                }
            }
        }

        /// <summary>Copies RGBA32 rows that are already bottom-up (WebCamTexture.GetPixels32, as bytes).</summary>
        public void CopyBottomUpRgba(IntPtr src, int w, int h)
        {
            Ensure(w, h);
            System.Runtime.InteropServices.Marshal.Copy(src, Pixels, 0, w * h * 4);
        }

        /// <summary>Outlines each detection: table marker green, head marker blue, any other red.</summary>
        public void DrawDetections(VrpDetection[] detections, int count, int tableMarkerId, int headMarkerId)
        {
            for (int i = 0; i < count; i++)
            {
                var d = detections[i];
                byte r = 255, g = 64, b = 64;
                if (d.id == tableMarkerId) { r = 0; g = 255; b = 0; }
                else if (d.id == headMarkerId) { r = 0; g = 160; b = 255; }
                for (int c = 0; c < 4; c++)
                {
                    var p = d.Corner(c);
                    var q = d.Corner((c + 1) % 4);
                    // Detections are in top-down pixels; the canvas is bottom-up.
                    var line = new LinePixels((int)Math.Round(p.x), Height - 1 - (int)Math.Round(p.y), (int)Math.Round(q.x), Height - 1 - (int)Math.Round(q.y));
                    while (line.MoveNext())
                    {
                        if (line.X >= 0 && line.X < Width && line.Y >= 0 && line.Y < Height)
                        {
                            int o = (line.Y * Width + line.X) * 4;
                            Pixels[o] = r;
                            Pixels[o + 1] = g;
                            Pixels[o + 2] = b;
                            Pixels[o + 3] = 255;
                        }
                    }
                }
            }
        }
    }
}
