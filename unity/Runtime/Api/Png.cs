using System;
using System.IO;
using System.IO.Compression;

namespace VrParity
{
    /// <summary>An 8-bit image, rows top-down, 1 (grey), 3 (RGB) or 4 (RGBA) channels.</summary>
    public sealed class PngImage
    {
        public int Width;
        public int Height;
        public int Channels;
        public byte[] Pixels;
    }

    /// <summary>
    /// The PNG subset of recorded sessions (DESIGN §7): 8-bit grey, grey+alpha,
    /// RGB or RGBA, not interlaced. Decoding (replaying a session) and encoding
    /// (recording one) with System.IO.Compression only.
    /// </summary>
    public static class Png
    {
        private static readonly byte[] Signature = { 137, 80, 78, 71, 13, 10, 26, 10 };

        public static PngImage Read(string path)
        {
            try
            {
                return Decode(File.ReadAllBytes(path));
            }
            catch (FormatException e)
            {
                throw new FormatException(path + ": " + e.Message);
            }
        }

        private static int BigEndian(byte[] b, int o)
        {
            return (b[o] << 24) | (b[o + 1] << 16) | (b[o + 2] << 8) | b[o + 3];
        }

        public static PngImage Decode(byte[] data)
        {
            for (int k = 0; k < 8; k++)
            {
                if (data.Length < 8 || data[k] != Signature[k])
                {
                    throw new FormatException("not a PNG file");
                }
            }
            int width = 0, height = 0, colorType = -1;
            var idat = new MemoryStream();
            int pos = 8;
            while (pos + 8 <= data.Length)
            {
                int length = BigEndian(data, pos);
                string type = System.Text.Encoding.ASCII.GetString(data, pos + 4, 4);
                int body = pos + 8;
                if (length < 0 || body + length + 4 > data.Length)
                {
                    throw new FormatException("truncated " + type + " chunk");
                }
                if (type == "IHDR")
                {
                    width = BigEndian(data, body);
                    height = BigEndian(data, body + 4);
                    int depth = data[body + 8];
                    colorType = data[body + 9];
                    if (depth != 8 || data[body + 12] != 0 || (colorType != 0 && colorType != 2 && colorType != 4 && colorType != 6))
                    {
                        throw new FormatException(string.Format(
                            "only 8-bit grey, grey+alpha, RGB or RGBA non-interlaced PNGs are supported (bit depth {0}, colour type {1})",
                            depth, colorType));
                    }
                }
                else if (type == "IDAT")
                {
                    idat.Write(data, body, length);
                }
                else if (type == "IEND")
                {
                    break;
                }
                pos = body + length + 4;
            }
            if (colorType < 0 || width <= 0 || height <= 0)
            {
                throw new FormatException("no IHDR chunk");
            }
            int channelsIn = colorType == 0 ? 1 : colorType == 4 ? 2 : colorType == 2 ? 3 : 4;
            int rowBytes = width * channelsIn;
            var raw = new byte[(rowBytes + 1) * height];
            idat.Position = 2; // zlib header; the Adler-32 trailer is not checked
            using (var z = new DeflateStream(idat, CompressionMode.Decompress))
            {
                int read = 0;
                while (read < raw.Length)
                {
                    int n = z.Read(raw, read, raw.Length - read);
                    if (n <= 0)
                    {
                        throw new FormatException("image data ends early");
                    }
                    read += n;
                }
            }
            var pixels = new byte[rowBytes * height];
            for (int y = 0; y < height; y++)
            {
                int filter = raw[y * (rowBytes + 1)];
                int src = y * (rowBytes + 1) + 1;
                int dst = y * rowBytes;
                for (int x = 0; x < rowBytes; x++)
                {
                    int a = x >= channelsIn ? pixels[dst + x - channelsIn] : 0;
                    int b = y > 0 ? pixels[dst - rowBytes + x] : 0;
                    int c = x >= channelsIn && y > 0 ? pixels[dst - rowBytes + x - channelsIn] : 0;
                    int v = raw[src + x];
                    switch (filter)
                    {
                        case 0: break;
                        case 1: v += a; break;
                        case 2: v += b; break;
                        case 3: v += (a + b) >> 1; break;
                        case 4: v += Paeth(a, b, c); break;
                        default: throw new FormatException("bad filter type " + filter + " in row " + y);
                    }
                    pixels[dst + x] = (byte)v;
                }
            }
            if (channelsIn == 2)
            {
                // Grey+alpha: keep the grey, the only channel detection uses.
                var grey = new byte[width * height];
                for (int k = 0; k < grey.Length; k++)
                {
                    grey[k] = pixels[2 * k];
                }
                pixels = grey;
                channelsIn = 1;
            }
            return new PngImage { Width = width, Height = height, Channels = channelsIn, Pixels = pixels };
        }

        private static int Paeth(int a, int b, int c)
        {
            int p = a + b - c;
            int pa = Math.Abs(p - a), pb = Math.Abs(p - b), pc = Math.Abs(p - c);
            if (pa <= pb && pa <= pc) return a;
            return pb <= pc ? b : c;
        }

        /// <summary>Encodes top-down 8-bit pixels of 1, 3 or 4 channels (filter: up).</summary>
        public static byte[] Encode(byte[] pixels, int width, int height, int channels)
        {
            if (channels != 1 && channels != 3 && channels != 4)
            {
                throw new ArgumentException("channels must be 1, 3 or 4", "channels");
            }
            int rowBytes = width * channels;
            if (width <= 0 || height <= 0 || pixels.Length < rowBytes * height)
            {
                throw new ArgumentException("pixels is smaller than width * height * channels", "pixels");
            }
            var raw = new byte[(rowBytes + 1) * height];
            for (int y = 0; y < height; y++)
            {
                int o = y * (rowBytes + 1);
                raw[o] = (byte)(y == 0 ? 0 : 2);
                for (int x = 0; x < rowBytes; x++)
                {
                    int v = pixels[y * rowBytes + x];
                    raw[o + 1 + x] = (byte)(y == 0 ? v : v - pixels[(y - 1) * rowBytes + x]);
                }
            }
            var zlib = new MemoryStream();
            zlib.WriteByte(0x78);
            zlib.WriteByte(0x01);
            using (var z = new DeflateStream(zlib, CompressionMode.Compress, true))
            {
                z.Write(raw, 0, raw.Length);
            }
            WriteBigEndian(zlib, Adler32(raw));

            var png = new MemoryStream();
            png.Write(Signature, 0, 8);
            var ihdr = new byte[13];
            PutBigEndian(ihdr, 0, width);
            PutBigEndian(ihdr, 4, height);
            ihdr[8] = 8;
            ihdr[9] = (byte)(channels == 1 ? 0 : channels == 3 ? 2 : 6);
            Chunk(png, "IHDR", ihdr);
            Chunk(png, "IDAT", zlib.ToArray());
            Chunk(png, "IEND", new byte[0]);
            return png.ToArray();
        }

        private static void PutBigEndian(byte[] b, int o, int v)
        {
            b[o] = (byte)(v >> 24);
            b[o + 1] = (byte)(v >> 16);
            b[o + 2] = (byte)(v >> 8);
            b[o + 3] = (byte)v;
        }

        private static void WriteBigEndian(Stream s, uint v)
        {
            s.WriteByte((byte)(v >> 24));
            s.WriteByte((byte)(v >> 16));
            s.WriteByte((byte)(v >> 8));
            s.WriteByte((byte)v);
        }

        private static void Chunk(Stream s, string type, byte[] body)
        {
            WriteBigEndian(s, (uint)body.Length);
            var typeBytes = System.Text.Encoding.ASCII.GetBytes(type);
            s.Write(typeBytes, 0, 4);
            s.Write(body, 0, body.Length);
            uint crc = Crc32(typeBytes, 0xFFFFFFFFu);
            crc = Crc32(body, crc) ^ 0xFFFFFFFFu;
            WriteBigEndian(s, crc);
        }

        private static uint[] crcTable;

        private static uint Crc32(byte[] data, uint crc)
        {
            if (crcTable == null)
            {
                var t = new uint[256];
                for (uint n = 0; n < 256; n++)
                {
                    uint c = n;
                    for (int k = 0; k < 8; k++)
                    {
                        c = (c & 1) != 0 ? 0xEDB88320u ^ (c >> 1) : c >> 1;
                    }
                    t[n] = c;
                }
                crcTable = t;
            }
            foreach (byte b in data)
            {
                crc = crcTable[(crc ^ b) & 0xFF] ^ (crc >> 8);
            }
            return crc;
        }

        private static uint Adler32(byte[] data)
        {
            uint a = 1, b = 0;
            foreach (byte v in data)
            {
                a = (a + v) % 65521;
                b = (b + a) % 65521;
            }
            return (b << 16) | a;
        }
    }
}
