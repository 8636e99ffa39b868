using System;
using System.Collections.Generic;
using System.Globalization;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// Readable text for a calibration result. The warnings are the plugin's own
    /// (<c>VrpResult.warnings</c>, thresholds in the plugin's session settings): this
    /// class only words them, it decides nothing.
    /// </summary>
    public static class Quality
    {
        /// <summary>True if the plugin set <paramref name="flag"/> (a <c>VRP_WARNING_*</c>) on <paramref name="r"/>.</summary>
        public static bool Has(VrpResult r, uint flag)
        {
            return (r.warnings & flag) != 0;
        }

        /// <summary>One sentence per warning flag the plugin set; unknown flags are ignored.</summary>
        public static List<string> Warnings(VrpResult r)
        {
            var w = new List<string>();
            if (Has(r, VrpConstants.VRP_WARNING_LARGE_TILT_DISCARDED))
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "{0:F1}° of tilt was discarded: is the table marker level with its virtual twin, and the head-marker offset right?", r.discarded_tilt_deg));
            }
            if (Has(r, VrpConstants.VRP_WARNING_PRECISION_NOT_REACHED))
            {
                w.Add(r.has_std_errors != 0
                    ? string.Format(CultureInfo.InvariantCulture,
                        "precision target not reached ({0}, yaw {1}): collect more samples or hold the head still", PositionInterval(r), YawInterval(r))
                    : "too few samples for a standard error: the precision is unknown; calibrate again");
            }
            if (Has(r, VrpConstants.VRP_WARNING_TABLE_MARKER_TILTED))
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "the table marker is mounted {0:F2}° off its virtual twin relative to gravity (about {1:F0} mm at 1 m): level it, move its twin, or level with gravity",
                    r.level_angle_deg, Math.Tan(r.level_angle_deg * Math.PI / 180.0) * 1000.0));
            }
            if (Has(r, VrpConstants.VRP_WARNING_LEVELLING_NOT_APPLIED))
            {
                w.Add("levelling with gravity was asked for, but no accelerometer readings came: the result is not levelled");
            }
            if (Has(r, VrpConstants.VRP_WARNING_ROTATION_YAW_DISCARDED))
            {
                w.Add("the head marker's rotation disagreed with its path: its yaw was left out and the path's kept (move the head a step sideways for a better one)");
            }
            if (Has(r, VrpConstants.VRP_WARNING_MANY_OUTLIERS))
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "{0} of {1} samples were rejected as outliers: check the lighting and the marker mounts", r.samples_rejected, r.samples_used + r.samples_rejected));
            }
            return w;
        }

        /// <summary>One line for a log or an inspector: residual, 95 % intervals, samples.</summary>
        public static string Summary(VrpResult r)
        {
            return string.Format(CultureInfo.InvariantCulture,
                "residual {0:F2} mm RMS, {1}, yaw {2} (spread {3:F3}°), {4} samples ({5} rejected)",
                r.position_residual_rms_mm, PositionInterval(r), YawInterval(r), r.yaw_spread_deg, r.samples_used, r.samples_rejected);
        }

        /// <summary>"±x° (95 %)" of the yaw from the plugin's own interval, or that there is none.</summary>
        public static string YawInterval(VrpResult r)
        {
            return r.has_std_errors != 0 && !float.IsNaN(r.yaw_ci95_deg)
                ? string.Format(CultureInfo.InvariantCulture, "±{0:F3}° (95 %)", r.yaw_ci95_deg)
                : "no standard error (too few samples)";
        }

        /// <summary>"±x mm (95 %)" of the head position, or that there is none.</summary>
        public static string PositionInterval(VrpResult r)
        {
            return r.has_std_errors != 0 && !float.IsNaN(r.position_ci95_mm)
                ? string.Format(CultureInfo.InvariantCulture, "±{0:F2} mm (95 %)", r.position_ci95_mm)
                : "no standard error (too few samples)";
        }

        /// <summary>The accelerometer level check in one line ("not checked" without readings).</summary>
        public static string Level(VrpResult r)
        {
            if (r.has_level_check == 0)
            {
                return "level not checked (no accelerometer readings)";
            }
            return string.Format(CultureInfo.InvariantCulture,
                "table marker {0:F2}° off gravity ({1} readings){2}",
                r.level_angle_deg, r.level_readings, r.levelled_with_gravity != 0 ? ", levelled with gravity" : "");
        }

        /// <summary>What to tell the user while collecting, for a <c>VrpHint</c>; empty for none.</summary>
        public static string HintText(VrpHint hint)
        {
            switch (hint)
            {
                case VrpHint.ShowMarkers: return "Face the camera: a marker is not seen (clear the line of sight).";
                case VrpHint.HoldStill: return "Hold still for a moment: the head moves too fast.";
                case VrpHint.StepTowardsCamera: return "Take a slow step towards (or away from) the camera: the yaw is still imprecise.";
                default: return "";
            }
        }
    }

    /// <summary>
    /// Pixels of a line segment (Bresenham), as a struct iterator: drawing the
    /// detection overlay allocates nothing.
    /// </summary>
    public struct LinePixels
    {
        private int x, y, x1, y1, dx, dy, sx, sy, err;
        private bool started, done;

        public LinePixels(int x0, int y0, int x1, int y1)
        {
            x = x0;
            y = y0;
            this.x1 = x1;
            this.y1 = y1;
            dx = Math.Abs(x1 - x0);
            dy = -Math.Abs(y1 - y0);
            sx = x0 < x1 ? 1 : -1;
            sy = y0 < y1 ? 1 : -1;
            err = dx + dy;
            started = false;
            done = false;
        }

        public int X { get { return x; } }
        public int Y { get { return y; } }

        public bool MoveNext()
        {
            if (done)
            {
                return false;
            }
            if (!started)
            {
                started = true;
                return true;
            }
            if (x == x1 && y == y1)
            {
                done = true;
                return false;
            }
            int e2 = 2 * err;
            if (e2 >= dy)
            {
                err += dy;
                x += sx;
            }
            if (e2 <= dx)
            {
                err += dx;
                y += sy;
            }
            return true;
        }
    }
}
