using System;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// The camera preview's pixels: RGBA32 rows bottom-up (Unity's texture layout),
    /// the frame sampled down to at most <see cref="MaxWidth"/> pixels wide, with the
    /// detections outlined. Redrawn only when a new frame or new detections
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

        /// <summary>Widest preview, pixels: an inspector shows it at about this size, and a smaller
        /// picture keeps the copy and the upload well under a millisecond.</summary>
        public const int MaxWidth = 320;

        /// <summary>Frame pixels per preview pixel along each axis.</summary>
        public int Step { get; private set; }

        private void Ensure(int frameWidth, int frameHeight)
        {
            Step = Math.Max(1, (frameWidth + MaxWidth - 1) / MaxWidth);
            int w = frameWidth / Step, h = frameHeight / Step;
            if (Pixels == null || Width != w || Height != h)
            {
                Width = w;
                Height = h;
                Pixels = new byte[w * h * 4];
            }
        }

        /// <summary>Samples a top-down grey, RGB or RGBA image (a recorded frame) into the canvas.</summary>
        public unsafe void CopyTopDown(byte[] src, int frameWidth, int frameHeight, int channels)
        {
            Ensure(frameWidth, frameHeight);
            int step = Step * channels;
            fixed (byte* from = src)
            fixed (byte* to = Pixels)
            {
                for (int y = 0; y < Height; y++)
                {
                    byte* s = from + (long)y * Step * frameWidth * channels;
                    byte* d = to + (long)(Height - 1 - y) * Width * 4;
                    for (int x = 0; x < Width; x++, s += step, d += 4)
                    {
                        d[0] = s[0];
                        d[1] = channels == 1 ? s[0] : s[1];
                        d[2] = channels == 1 ? s[0] : s[2];
                        d[3] = 255;
                    }
                }
            }
        }

        /// <summary>Samples RGBA32 rows that are already bottom-up (WebCamTexture.GetPixels32, as bytes).</summary>
        public unsafe void CopyBottomUpRgba(IntPtr src, int frameWidth, int frameHeight)
        {
            Ensure(frameWidth, frameHeight);
            uint* from = (uint*)src;
            fixed (byte* to = Pixels)
            {
                uint* dst = (uint*)to;
                for (int y = 0; y < Height; y++)
                {
                    uint* row = from + (long)y * Step * frameWidth;
                    for (int x = 0; x < Width; x++)
                    {
                        *dst++ = row[x * Step];
                    }
                }
            }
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
                    // Detections are in top-down frame pixels; the canvas is bottom-up and sampled.
                    var line = new LinePixels((int)Math.Round(p.x / Step), Height - 1 - (int)Math.Round(p.y / Step), (int)Math.Round(q.x / Step), Height - 1 - (int)Math.Round(q.y / Step));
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
