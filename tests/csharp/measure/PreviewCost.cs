// A measurement, not a test: the camera preview's cost per Update, under mono.
//   scripts/measure-preview.sh
// Prints the mean time of PreviewCanvas.NeedsRedraw on an unchanged frame (what
// most Updates cost), and of a redraw (copy + detection outlines) for a 1280x720
// grey recorded frame and an RGBA WebCamTexture frame. The texture upload
// (SetPixelData + Apply) happens in Unity only and is not measured here.
using System;
using System.Diagnostics;
using System.Runtime.InteropServices;
using VrParity;
using VrParity.Interop;

public static class PreviewCost
{
    private static double MeanMs(int runs, Action a)
    {
        a();
        var sw = Stopwatch.StartNew();
        for (int i = 0; i < runs; i++) a();
        return sw.Elapsed.TotalMilliseconds / runs;
    }

    public static void Main()
    {
        const int w = 1280, h = 720;
        var canvas = new PreviewCanvas();
        var grey = new byte[w * h];
        var rgba = new byte[w * h * 4];
        var dets = new VrpDetection[2];
        for (int i = 0; i < 2; i++)
        {
            dets[i].id = i;
            dets[i].corners_px_0 = new VrpPoint2 { x = 100 + 400 * i, y = 100 };
            dets[i].corners_px_1 = new VrpPoint2 { x = 300 + 400 * i, y = 100 };
            dets[i].corners_px_2 = new VrpPoint2 { x = 300 + 400 * i, y = 300 };
            dets[i].corners_px_3 = new VrpPoint2 { x = 100 + 400 * i, y = 300 };
        }
        canvas.NeedsRedraw(1, 1);
        double idle = MeanMs(100000, () => canvas.NeedsRedraw(1, 1));
        double greyRedraw = MeanMs(200, () => { canvas.CopyTopDown(grey, w, h, 1); canvas.DrawDetections(dets, 2, 0, 1); });
        var handle = GCHandle.Alloc(rgba, GCHandleType.Pinned);
        double rgbaRedraw = MeanMs(200, () => { canvas.CopyBottomUpRgba(handle.AddrOfPinnedObject(), w, h); canvas.DrawDetections(dets, 2, 0, 1); });
        handle.Free();
        Console.WriteLine("preview, {0}x{1}, mono {2}:", w, h, Type.GetType("Mono.Runtime") != null ? "yes" : "no");
        Console.WriteLine("  unchanged frame (most Updates): {0:F5} ms", idle);
        Console.WriteLine("  new grey recorded frame: copy + outlines {0:F2} ms", greyRedraw);
        Console.WriteLine("  new RGBA WebCamTexture frame: copy + outlines {0:F2} ms", rgbaRedraw);
    }
}
