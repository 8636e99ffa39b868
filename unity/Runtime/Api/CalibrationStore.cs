using System;
using System.Collections.Generic;
using System.Globalization;
using System.IO;
using System.Text;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// Saves a calibration result as JSON and loads it back, so a game can put the
    /// rig where it was calibrated without calibrating again (the camera and markers
    /// can then be put away). The file holds <c>world_from_rig</c> and the quality figures.
    /// </summary>
    public static class CalibrationStore
    {
        public const string Format = "vrparity-calibration";

        public static void Save(string path, VrpResult r)
        {
            var inv = CultureInfo.InvariantCulture;
            var sb = new StringBuilder();
            sb.Append("{\n  \"format\": \"").Append(Format).Append("\", \"version\": 1,\n");
            sb.Append("  \"saved_utc\": \"").Append(DateTime.UtcNow.ToString("o", inv)).Append("\",\n");
            sb.Append("  \"world_from_rig\": {\"position\": [")
                .Append(Json.Number(r.world_from_rig.position.x)).Append(", ")
                .Append(Json.Number(r.world_from_rig.position.y)).Append(", ")
                .Append(Json.Number(r.world_from_rig.position.z)).Append("], \"rotation\": [")
                .Append(Json.Number(r.world_from_rig.rotation.x)).Append(", ")
                .Append(Json.Number(r.world_from_rig.rotation.y)).Append(", ")
                .Append(Json.Number(r.world_from_rig.rotation.z)).Append(", ")
                .Append(Json.Number(r.world_from_rig.rotation.w)).Append("]},\n");
            sb.Append("  \"generation\": ").Append(r.generation.ToString(inv)).Append(",\n");
            sb.Append("  \"method\": ").Append(r.method.ToString(inv)).Append(",\n");
            sb.Append("  \"samples_used\": ").Append(r.samples_used.ToString(inv)).Append(",\n");
            sb.Append("  \"samples_rejected\": ").Append(r.samples_rejected.ToString(inv)).Append(",\n");
            Field(sb, "position_residual_rms_mm", r.position_residual_rms_mm);
            Field(sb, "position_std_error_mm", r.position_std_error_mm);
            Field(sb, "yaw_spread_deg", r.yaw_spread_deg);
            Field(sb, "yaw_std_error_deg", r.yaw_std_error_deg);
            Field(sb, "discarded_tilt_deg", r.discarded_tilt_deg);
            Field(sb, "floor_tilt_deg", r.floor_tilt_deg);
            Field(sb, "yaw_from_rotation_deg", r.yaw_from_rotation_deg);
            Field(sb, "yaw_from_positions_deg", r.yaw_from_positions_deg);
            sb.Append("  \"has_yaw_from_positions\": ").Append(r.has_yaw_from_positions.ToString(inv)).Append(",\n");
            sb.Append("  \"head_motion_m\": ").Append(Json.Number(r.head_motion_m)).Append("\n}\n");
            string dir = Path.GetDirectoryName(Path.GetFullPath(path));
            Directory.CreateDirectory(dir);
            // Write then rename: a crash mid-write never leaves a half file behind.
            string tmp = path + ".tmp";
            File.WriteAllText(tmp, sb.ToString());
            if (File.Exists(path))
            {
                File.Delete(path);
            }
            File.Move(tmp, path);
        }

        private static void Field(StringBuilder sb, string name, float v)
        {
            sb.Append("  \"").Append(name).Append("\": ").Append(Json.Number(v)).Append(",\n");
        }

        /// <summary>Loads a saved calibration; errors name the file and the field.</summary>
        public static VrpResult Load(string path)
        {
            try
            {
                var o = Json.Object(Json.Parse(File.ReadAllText(path)), "the file");
                if (Json.GetString(o, "format", "the file") != Format)
                {
                    throw new FormatException("\"format\" is not \"" + Format + "\"");
                }
                var pose = Json.Object(Json.Get(o, "world_from_rig", "the file"), "world_from_rig");
                var p = Json.GetNumbers(pose, "position", 3, "world_from_rig");
                var q = Json.GetNumbers(pose, "rotation", 4, "world_from_rig");
                double norm = Math.Sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
                if (Math.Abs(norm - 1.0) > 1e-3)
                {
                    throw new FormatException("world_from_rig.rotation is not a unit quaternion (norm " + norm.ToString(CultureInfo.InvariantCulture) + ")");
                }
                var r = new VrpResult();
                r.world_from_rig = new VrpPose(new VrpVec3((float)p[0], (float)p[1], (float)p[2]),
                    new VrpQuat((float)(q[0] / norm), (float)(q[1] / norm), (float)(q[2] / norm), (float)(q[3] / norm)));
                r.generation = (ulong)Json.GetNumber(o, "generation", "the file");
                r.method = (uint)Json.GetNumber(o, "method", "the file");
                r.samples_used = (uint)Json.GetNumber(o, "samples_used", "the file");
                r.samples_rejected = (uint)Json.GetNumber(o, "samples_rejected", "the file");
                r.position_residual_rms_mm = (float)Json.GetNumber(o, "position_residual_rms_mm", "the file");
                r.position_std_error_mm = (float)Json.GetNumber(o, "position_std_error_mm", "the file");
                r.yaw_spread_deg = (float)Json.GetNumber(o, "yaw_spread_deg", "the file");
                r.yaw_std_error_deg = (float)Json.GetNumber(o, "yaw_std_error_deg", "the file");
                r.discarded_tilt_deg = (float)Json.GetNumber(o, "discarded_tilt_deg", "the file");
                r.floor_tilt_deg = (float)Json.GetNumber(o, "floor_tilt_deg", "the file");
                r.yaw_from_rotation_deg = (float)Json.GetNumber(o, "yaw_from_rotation_deg", "the file");
                r.yaw_from_positions_deg = (float)Json.GetNumber(o, "yaw_from_positions_deg", "the file");
                r.has_yaw_from_positions = (uint)Json.GetNumber(o, "has_yaw_from_positions", "the file");
                r.head_motion_m = (float)Json.GetNumber(o, "head_motion_m", "the file");
                return r;
            }
            catch (FormatException e)
            {
                throw new FormatException(path + ": " + e.Message);
            }
        }
    }

    /// <summary>Warnings a lab engineer should read before trusting a calibration.</summary>
    public static class Quality
    {
        /// <summary>Discarded pitch/roll above this suggests an unlevel table marker or a wrong head-marker offset.</summary>
        public const float TiltWarningDeg = 1.0f;
        /// <summary>The plugin's default precision targets (ABI v1 does not expose them).</summary>
        public const float TargetPositionStdErrorMm = 0.5f;
        public const float TargetYawStdErrorDeg = 0.05f;

        public static List<string> Warnings(VrpResult r)
        {
            var w = new List<string>();
            if (r.discarded_tilt_deg > TiltWarningDeg)
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "{0:F1}° of tilt was discarded: is the table marker level with its virtual twin, and the head-marker offset right?", r.discarded_tilt_deg));
            }
            if (r.position_std_error_mm > TargetPositionStdErrorMm || r.yaw_std_error_deg > TargetYawStdErrorDeg)
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "precision target not reached (±{0:F2} mm, ±{1:F3}°): collect more samples or hold the head still", r.position_std_error_mm, r.yaw_std_error_deg));
            }
            if (r.samples_rejected * 4 > r.samples_used + r.samples_rejected)
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "{0} of {1} samples were rejected as outliers: check the lighting and the marker mounts", r.samples_rejected, r.samples_used + r.samples_rejected));
            }
            if (r.floor_tilt_deg > 0.1f)
            {
                w.Add(string.Format(CultureInfo.InvariantCulture,
                    "the floor tilts by {0:F2}° (method {1}): use world-yaw", r.floor_tilt_deg, r.method));
            }
            return w;
        }

        /// <summary>One line for a log or an inspector: residual, standard errors, samples.</summary>
        public static string Summary(VrpResult r)
        {
            return string.Format(CultureInfo.InvariantCulture,
                "residual {0:F2} mm RMS, ±{1:F2} mm, yaw ±{2:F3}° (spread {3:F3}°), {4} samples ({5} rejected)",
                r.position_residual_rms_mm, r.position_std_error_mm, r.yaw_std_error_deg, r.yaw_spread_deg, r.samples_used, r.samples_rejected);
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
