using System;
using System.Globalization;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// The head-offset procedure (measuring the head marker's mounting and the camera
    /// latency) as the calibrator component runs it, in plain C# so that it is tested
    /// without Unity: begin, poll once per frame, one outcome.
    /// </summary>
    public sealed class HeadOffsetMeasurement
    {
        /// <summary>What to tell the user before and during the procedure.</summary>
        public const string Guidance =
            "Run once per headset and marker mounting. Stand about 1 m in front of the camera, face it, "
            + "and for about 4 seconds slowly turn your head left and right (about 30° each way) "
            + "and nod it up and down (about 20° each way). Keep the head marker in view; do not walk.";

        private bool running;
        private float progress;
        private string text = "";

        public bool IsRunning { get { return running; } }

        /// <summary>0 to 1: the smaller of the time collected and the motion covered.</summary>
        public float Progress { get { return progress; } }

        /// <summary>The plugin's guidance ("nod as well as turn", …) or the outcome.</summary>
        public string Text { get { return text; } }

        public void Begin(VrParityContext context, uint durationMs)
        {
            context.BeginHeadOffset(durationMs);
            running = true;
            progress = 0f;
            text = Guidance;
        }

        public void Cancel(VrParityContext context)
        {
            if (running)
            {
                context.CancelHeadOffset();
            }
            running = false;
        }

        /// <summary>
        /// Reads the procedure's state. True once, when it ended: then either
        /// <paramref name="succeeded"/> and <paramref name="result"/> is the measurement,
        /// or <see cref="Text"/> says why it failed.
        /// </summary>
        public bool Poll(VrParityContext context, out bool succeeded, out VrpHeadOffsetResult result)
        {
            succeeded = false;
            result = default(VrpHeadOffsetResult);
            if (!running)
            {
                return false;
            }
            var s = context.HeadOffsetStatus;
            progress = s.progress;
            switch (s.state)
            {
                case VrpHeadOffsetState.Collecting:
                case VrpHeadOffsetState.Solving:
                    text = context.HeadOffsetGuidance;
                    return false;
                case VrpHeadOffsetState.Done:
                    running = false;
                    succeeded = context.TryGetHeadOffsetResult(out result);
                    text = succeeded ? Describe(result) : "no result";
                    return true;
                default:
                    running = false;
                    text = context.HeadOffsetGuidance;
                    return true;
            }
        }

        /// <summary>One line for people: where the marker is and the latency, with their standard errors.</summary>
        public static unsafe string Describe(VrpHeadOffsetResult r)
        {
            var p = r.center_eye_from_head_marker.position;
            float* se = r.position_std_error_mm;
            return string.Format(CultureInfo.InvariantCulture,
                "Head marker at ({0:F4}, {1:F4}, {2:F4}) m ± ({3:F2}, {4:F2}, {5:F2}) mm; camera latency {6:F1} ± {7:F2} ms; "
                + "{8} frames used, {9} rejected, residual {10:F2} px",
                p.x, p.y, p.z, se[0], se[1], se[2], r.camera_latency_us / 1000.0, r.latency_std_error_us / 1000.0,
                r.samples_used, r.samples_rejected, r.residual_rms_px);
        }

        /// <summary>
        /// The calibrator's latency setting after a measurement. Webcam frames were fed
        /// stamped "arrival − current setting", so the measured latency is what remains
        /// and adds to it; the plugin's own camera stamps on arrival, so the measurement
        /// is the whole latency; recorded and manual frames carry their own stamps (kept).
        /// </summary>
        public static float LatencySettingMs(FrameSource source, float currentMs, long measuredUs)
        {
            double measuredMs = measuredUs / 1000.0;
            switch (source)
            {
                case FrameSource.WebCamTexture: return (float)Math.Max(0.0, currentMs + measuredMs);
                case FrameSource.PluginCamera: return (float)Math.Max(0.0, measuredMs);
                default: return currentMs;
            }
        }
    }
}
