using System;
using System.Collections.Generic;
using System.Globalization;
using System.IO;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>A recorded session folder (DESIGN §7): session.json, frames.csv with PNG frames, vr_poses.csv.</summary>
    public sealed class RecordedSession
    {
        public struct Frame
        {
            public long timestamp_us;
            public string file;
        }

        public struct VrSample
        {
            public long timestamp_us;
            public VrpPose world_from_rig;
            public VrpPose rig_from_center_eye;
        }

        public string Folder { get; private set; }
        public CameraModel Camera { get; private set; }
        public int TableMarkerId { get; private set; }
        public float TableMarkerSizeM { get; private set; }
        public int HeadMarkerId { get; private set; }
        public float HeadMarkerSizeM { get; private set; }
        public VrpPose WorldFromTableMarker { get; private set; }
        public VrpPose CenterEyeFromHeadMarker { get; private set; }
        public List<Frame> Frames { get; private set; }
        public List<VrSample> VrPoses { get; private set; }

        /// <summary>Reads the folder; errors name the file and line.</summary>
        public static RecordedSession Load(string folder)
        {
            var s = new RecordedSession { Folder = folder };
            string infoPath = Path.Combine(folder, "session.json");
            try
            {
                var root = Json.Object(Json.Parse(File.ReadAllText(infoPath)), "session.json");
                if (Json.GetString(root, "format", "session.json") != "vrparity-session")
                {
                    throw new FormatException("\"format\" is not \"vrparity-session\"");
                }
                var cam = Json.Object(Json.Get(root, "camera", "session.json"), "camera");
                s.Camera = new CameraModel
                {
                    width = (int)Json.GetNumber(cam, "width", "camera"),
                    height = (int)Json.GetNumber(cam, "height", "camera"),
                    fx = Json.GetNumber(cam, "fx", "camera"),
                    fy = Json.GetNumber(cam, "fy", "camera"),
                    cx = Json.GetNumber(cam, "cx", "camera"),
                    cy = Json.GetNumber(cam, "cy", "camera"),
                    distortion = Json.GetNumbers(cam, "distortion", 5, "camera"),
                    dictionary = Json.GetString(root, "dictionary", "session.json"),
                };
                var table = Json.Object(Json.Get(root, "table_marker", "session.json"), "table_marker");
                var head = Json.Object(Json.Get(root, "head_marker", "session.json"), "head_marker");
                s.TableMarkerId = (int)Json.GetNumber(table, "id", "table_marker");
                s.TableMarkerSizeM = (float)Json.GetNumber(table, "size_m", "table_marker");
                s.HeadMarkerId = (int)Json.GetNumber(head, "id", "head_marker");
                s.HeadMarkerSizeM = (float)Json.GetNumber(head, "size_m", "head_marker");
                s.WorldFromTableMarker = PoseFromJson(Json.Get(root, "world_from_table_marker", "session.json"), "world_from_table_marker");
                s.CenterEyeFromHeadMarker = PoseFromJson(Json.Get(root, "center_eye_from_head_marker", "session.json"), "center_eye_from_head_marker");
            }
            catch (FormatException e)
            {
                throw new FormatException(infoPath + ": " + e.Message);
            }

            s.Frames = new List<Frame>();
            foreach (var row in Csv(Path.Combine(folder, "frames.csv"), "timestamp_us,file", 2))
            {
                s.Frames.Add(new Frame { timestamp_us = Int(row, 0), file = row.Fields[1] });
            }
            s.VrPoses = new List<VrSample>();
            foreach (var row in Csv(Path.Combine(folder, "vr_poses.csv"),
                "timestamp_us,rig_px,rig_py,rig_pz,rig_qx,rig_qy,rig_qz,rig_qw,eye_px,eye_py,eye_pz,eye_qx,eye_qy,eye_qz,eye_qw", 15))
            {
                s.VrPoses.Add(new VrSample
                {
                    timestamp_us = Int(row, 0),
                    world_from_rig = PoseFromRow(row, 1),
                    rig_from_center_eye = PoseFromRow(row, 8),
                });
            }
            return s;
        }

        /// <summary><paramref name="config"/> with the session's markers and poses.</summary>
        public VrpConfig ApplyTo(VrpConfig config)
        {
            config.table_marker_id = TableMarkerId;
            config.table_marker_size_m = TableMarkerSizeM;
            config.head_marker_id = HeadMarkerId;
            config.head_marker_size_m = HeadMarkerSizeM;
            config.world_from_table_marker = WorldFromTableMarker;
            config.center_eye_from_head_marker = CenterEyeFromHeadMarker;
            return config;
        }

        public PngImage LoadFrame(int index)
        {
            return Png.Read(Path.Combine(Folder, Frames[index].file));
        }

        private static VrpPose PoseFromJson(object v, string what)
        {
            var o = Json.Object(v, what);
            var p = Json.GetNumbers(o, "position", 3, what);
            var q = Json.GetNumbers(o, "rotation", 4, what);
            return new VrpPose(new VrpVec3((float)p[0], (float)p[1], (float)p[2]),
                new VrpQuat((float)q[0], (float)q[1], (float)q[2], (float)q[3]));
        }

        internal sealed class Row
        {
            public string Path;
            public int Line;
            public string[] Fields;
        }

        private static IEnumerable<Row> Csv(string path, string header, int columns)
        {
            string[] lines = File.ReadAllLines(path);
            if (lines.Length == 0 || lines[0].Trim() != header)
            {
                throw new FormatException(path + " line 1: the header must be " + header);
            }
            for (int i = 1; i < lines.Length; i++)
            {
                if (lines[i].Trim().Length == 0)
                {
                    continue;
                }
                var fields = lines[i].Split(',');
                if (fields.Length != columns)
                {
                    throw new FormatException(string.Format("{0} line {1}: {2} columns, expected {3}", path, i + 1, fields.Length, columns));
                }
                yield return new Row { Path = path, Line = i + 1, Fields = fields };
            }
        }

        private static long Int(Row row, int column)
        {
            long v;
            if (!long.TryParse(row.Fields[column], NumberStyles.Integer, CultureInfo.InvariantCulture, out v))
            {
                throw new FormatException(string.Format("{0} line {1}: column {2} is not an integer: '{3}'", row.Path, row.Line, column + 1, row.Fields[column]));
            }
            return v;
        }

        private static float Float(Row row, int column)
        {
            double v;
            if (!double.TryParse(row.Fields[column], NumberStyles.Float, CultureInfo.InvariantCulture, out v) || double.IsNaN(v) || double.IsInfinity(v))
            {
                throw new FormatException(string.Format("{0} line {1}: column {2} is not a finite number: '{3}'", row.Path, row.Line, column + 1, row.Fields[column]));
            }
            return (float)v;
        }

        private static VrpPose PoseFromRow(Row row, int c)
        {
            return new VrpPose(new VrpVec3(Float(row, c), Float(row, c + 1), Float(row, c + 2)),
                new VrpQuat(Float(row, c + 3), Float(row, c + 4), Float(row, c + 5), Float(row, c + 6)));
        }
    }
}
