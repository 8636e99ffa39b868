using System;
using System.Globalization;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>One detection of the drift watch, as <c>VrParityCalibrator.onDrift</c> reports it.</summary>
    [Serializable]
    public struct DriftReport
    {
        public VrpDriftKind kind;
        /// <summary>
        /// The estimated offset, mm: the real head marker minus the virtual one in the
        /// world (Unity axes) for a tracking jump, a moved table or an unknown change;
        /// the table marker's shift in the camera frame for a moved camera.
        /// </summary>
        public float offsetXMm, offsetYMm, offsetZMm;
        /// <summary>Its length, mm, and the rotation, degrees.</summary>
        public float offsetMm;
        public float rotationDeg;
        /// <summary>The alignment is off (every kind but <see cref="VrpDriftKind.CameraMoved"/>).</summary>
        public bool recalibrate;
        /// <summary>Frame timestamps (plugin clock, µs): flagged at, and the estimated start of the change.</summary>
        public long detectedAtUs;
        public long changeStartUs;

        public static unsafe DriftReport From(VrpWatchStatus s)
        {
            float* o = s.offset_mm;
            return new DriftReport
            {
                kind = s.kind,
                offsetXMm = o[0],
                offsetYMm = o[1],
                offsetZMm = o[2],
                offsetMm = s.offset_norm_mm,
                rotationDeg = s.rotation_offset_deg,
                recalibrate = s.recalibrate != 0,
                detectedAtUs = s.detected_at_us,
                changeStartUs = s.change_start_us,
            };
        }

        /// <summary>One line for people, e.g. "VR tracking jumped (recenter): 36.2 mm, 2.05° — recalibrate".</summary>
        public string Describe()
        {
            return string.Format(CultureInfo.InvariantCulture, "{0}: {1:F1} mm, {2:F2}°{3}",
                DriftMonitor.KindText(kind), offsetMm, rotationDeg,
                recalibrate ? " — recalibrate" : " — the alignment still holds");
        }
    }

    /// <summary>
    /// Reads the plugin's drift watch once per frame (plain C#, tested without Unity):
    /// reports each new detection once, keeps the live residual for the Inspector, and
    /// decides whether to recalibrate by itself (only when asked to: a recalibration
    /// moves the world under the patient's feet, so by default the therapist decides).
    /// </summary>
    public sealed class DriftMonitor
    {
        private VrpWatchStatus status;
        private uint seenDetections;
        private long seenDetectedAtUs;

        /// <summary>The status read by the last <see cref="Poll(VrpWatchStatus, out DriftReport)"/>.</summary>
        public VrpWatchStatus Status { get { return status; } }

        /// <summary>True while the plugin says the alignment is off (until reset or recalibration).</summary>
        public bool IsDrifted { get { return status.drift != 0; } }

        /// <summary>Reads the context's watch; see <see cref="Poll(VrpWatchStatus, out DriftReport)"/>.</summary>
        public bool Poll(VrParityContext context, out DriftReport report)
        {
            return Poll(context.WatchStatus, out report);
        }

        /// <summary>
        /// Takes a status; true once for each new detection (then <paramref name="report"/>
        /// is it). Two detections between two polls report the latest one.
        /// </summary>
        public bool Poll(VrpWatchStatus s, out DriftReport report)
        {
            status = s;
            report = default(DriftReport);
            if (s.detections == 0)
            {
                // A new watch (recalibration, reset, re-enable): nothing seen yet.
                seenDetections = 0;
                seenDetectedAtUs = 0;
                return false;
            }
            if (s.detections == seenDetections && s.detected_at_us == seenDetectedAtUs)
            {
                return false;
            }
            seenDetections = s.detections;
            seenDetectedAtUs = s.detected_at_us;
            report = DriftReport.From(s);
            return true;
        }

        /// <summary>
        /// Whether a detection should start a calibration by itself: only with
        /// <paramref name="recalibrateOnDrift"/> (off by default), only when it breaks the
        /// alignment, and not while a calibration is already running.
        /// </summary>
        public static bool ShouldRecalibrate(DriftReport report, bool recalibrateOnDrift, bool isCalibrating)
        {
            return recalibrateOnDrift && report.recalibrate && !isCalibrating;
        }

        public static string KindText(VrpDriftKind kind)
        {
            switch (kind)
            {
                case VrpDriftKind.TrackingJump: return "VR tracking jumped (recenter or tracking loss)";
                case VrpDriftKind.CameraMoved: return "the camera moved";
                case VrpDriftKind.TableMoved: return "the table moved";
                case VrpDriftKind.Unknown: return "the alignment shifted (table marker not seen: tracking jump or camera move)";
                default: return "no drift";
            }
        }

        /// <summary>The watch's state for the Inspector, e.g. "Watching (1234 frames tested)".</summary>
        public static string StateText(VrpWatchStatus s)
        {
            switch (s.state)
            {
                case VrpWatchState.Off:
                    return s.enabled == 0 ? "Off (disabled)" : "Off (no calibration yet)";
                case VrpWatchState.Learning:
                    return string.Format(CultureInfo.InvariantCulture, "Learning ({0} frames with both markers to go)", s.learn_frames_needed);
                case VrpWatchState.Watching:
                    return string.Format(CultureInfo.InvariantCulture, "Watching ({0} frames tested, {1} skipped)", s.frames_tested, s.frames_skipped);
                case VrpWatchState.Drifted:
                    return "Drifted: " + DriftReport.From(s).Describe();
                default:
                    return s.state.ToString();
            }
        }

        /// <summary>The live residual for the Inspector: the last frame and the windowed estimate.</summary>
        public static string ResidualText(VrpWatchStatus s)
        {
            if (s.has_residual == 0)
            {
                return "no frame tested yet";
            }
            return string.Format(CultureInfo.InvariantCulture, "{0:F1} mm, {1:F2}° (last frame); {2:F1} mm, {3:F2}° (window){4}",
                s.residual_mm, s.residual_deg, s.current_offset_mm, s.current_offset_deg,
                s.table_seen != 0 ? "" : "; table marker not seen");
        }
    }
}
