// Blittable mirrors of the structs, enums and constants of include/vrparity.h.
// Field names and order are the header's: HeaderTests parses the header and
// compares every struct, enum and #define with these declarations.
using System;
using System.Runtime.InteropServices;

namespace VrParity.Interop
{
    /// <summary>The <c>#define</c>d constants of the C ABI, under their C names.</summary>
    public static class VrpConstants
    {
        public const uint VRP_ABI_VERSION = 6;
        public const uint VRP_MAX_FRAME_SIDE = 16384;

        public const uint VRP_METHOD_WORLD_YAW = 0;
        public const uint VRP_METHOD_PAPER = 1;
        public const uint VRP_METHOD_FULL = 2;

        // Bit flags of VrpResult.warnings.
        public const uint VRP_WARNING_LARGE_TILT_DISCARDED = 1;
        public const uint VRP_WARNING_PRECISION_NOT_REACHED = 2;
        public const uint VRP_WARNING_MANY_OUTLIERS = 4;
        public const uint VRP_WARNING_TABLE_MARKER_TILTED = 8;
        public const uint VRP_WARNING_LEVELLING_NOT_APPLIED = 16;
        public const uint VRP_WARNING_ROTATION_YAW_DISCARDED = 32;

        /// <summary>Most readings one <c>vrp_feed_accel</c> call takes.</summary>
        public const uint VRP_MAX_ACCEL_READINGS = 16384;

        // VrpSourceStatus.state: the plugin's own camera (vrp_open_source).
        public const uint VRP_SOURCE_STATE_NONE = 0;
        public const uint VRP_SOURCE_STATE_STREAMING = 1;
        public const uint VRP_SOURCE_STATE_RECONNECTING = 2;
        public const uint VRP_SOURCE_STATE_ENDED = 3;
        public const uint VRP_SOURCE_STATE_STOPPED = 4;
        public const uint VRP_SOURCE_STATE_FAILED = 5;

        public const uint VRP_PIXEL_FORMAT_GRAY8 = 1;
        public const uint VRP_PIXEL_FORMAT_RGB24 = 2;
        public const uint VRP_PIXEL_FORMAT_RGBA32 = 3;
        public const uint VRP_PIXEL_FORMAT_BGRA32 = 4;

        // OpenCV's cv::aruco::PREDEFINED_DICTIONARY_NAME values.
        public const uint VRP_DICTIONARY_4X4_50 = 0;
        public const uint VRP_DICTIONARY_4X4_100 = 1;
        public const uint VRP_DICTIONARY_4X4_250 = 2;
        public const uint VRP_DICTIONARY_4X4_1000 = 3;
        public const uint VRP_DICTIONARY_5X5_50 = 4;
        public const uint VRP_DICTIONARY_5X5_100 = 5;
        public const uint VRP_DICTIONARY_5X5_250 = 6;
        public const uint VRP_DICTIONARY_5X5_1000 = 7;
        public const uint VRP_DICTIONARY_6X6_50 = 8;
        public const uint VRP_DICTIONARY_6X6_100 = 9;
        public const uint VRP_DICTIONARY_6X6_250 = 10;
        public const uint VRP_DICTIONARY_6X6_1000 = 11;
        public const uint VRP_DICTIONARY_7X7_50 = 12;
        public const uint VRP_DICTIONARY_7X7_100 = 13;
        public const uint VRP_DICTIONARY_7X7_250 = 14;
        public const uint VRP_DICTIONARY_7X7_1000 = 15;
        public const uint VRP_DICTIONARY_ARUCO_ORIGINAL = 16;
        public const uint VRP_DICTIONARY_APRILTAG_16H5 = 17;
        public const uint VRP_DICTIONARY_APRILTAG_25H9 = 18;
        public const uint VRP_DICTIONARY_APRILTAG_36H10 = 19;
        public const uint VRP_DICTIONARY_APRILTAG_36H11 = 20;
    }

    /// <summary>Result code of every fallible native call (<c>VrpStatus</c>).</summary>
    public enum VrpStatus : uint
    {
        Ok = 0,
        NullPointer = 1,
        InvalidArgument = 2,
        NotFinite = 3,
        NotUnitQuaternion = 4,
        Busy = 5,
        NoResult = 6,
        NotEnoughSamples = 7,
        CalibrationFailed = 8,
        BufferTooSmall = 9,
        InvalidConfig = 10,
        CameraNotSet = 11,
        Timeout = 12,
        IoError = 13,
        BadFile = 14,
        NotSupported = 15,
        Panic = 100,
        Internal = 101,
    }

    /// <summary>State of the calibration session (<c>VrpSessionState</c>).</summary>
    public enum VrpSessionState : uint
    {
        Idle = 0,
        Collecting = 1,
        Converged = 2,
        Failed = 3,
        Cancelled = 4,
        /// <summary>A result without the precision asked for (see <c>VrpFinishReason</c>): not converged.</summary>
        Finished = 5,
    }

    /// <summary>Why a calibration ended <c>Finished</c> (<c>VrpFinishReason</c>).</summary>
    public enum VrpFinishReason : uint
    {
        None = 0,
        SampleLimit = 1,
        EndedWithRecording = 2,
    }

    /// <summary>Why the last calibration failed (<c>VrpFailureReason</c>).</summary>
    public enum VrpFailureReason : uint
    {
        None = 0,
        MarkersNotSeen = 1,
        HeadMoving = 2,
        SpreadTooLarge = 3,
        Timeout = 4,
        Degenerate = 5,
    }

    /// <summary>What the user could do to help a collecting calibration along (<c>VrpHint</c>).</summary>
    public enum VrpHint : uint
    {
        None = 0,
        ShowMarkers = 1,
        HoldStill = 2,
        StepTowardsCamera = 3,
    }

    /// <summary>A position in metres, Unity convention; the layout of <c>UnityEngine.Vector3</c>.</summary>
    [Serializable]
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpVec3
    {
        public float x;
        public float y;
        public float z;

        public VrpVec3(float x, float y, float z)
        {
            this.x = x;
            this.y = y;
            this.z = z;
        }

        public override string ToString()
        {
            return string.Format(System.Globalization.CultureInfo.InvariantCulture, "({0:F4}, {1:F4}, {2:F4})", x, y, z);
        }
    }

    /// <summary>A rotation (x, y, z, w); the layout of <c>UnityEngine.Quaternion</c>.</summary>
    [Serializable]
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpQuat
    {
        public float x;
        public float y;
        public float z;
        public float w;

        public VrpQuat(float x, float y, float z, float w)
        {
            this.x = x;
            this.y = y;
            this.z = z;
            this.w = w;
        }

        public static VrpQuat Identity
        {
            get { return new VrpQuat(0f, 0f, 0f, 1f); }
        }

        public override string ToString()
        {
            return string.Format(System.Globalization.CultureInfo.InvariantCulture, "({0:F5}, {1:F5}, {2:F5}, {3:F5})", x, y, z, w);
        }
    }

    /// <summary>A rigid transform <c>a_from_b</c> in Unity convention.</summary>
    [Serializable]
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpPose
    {
        public VrpVec3 position;
        public VrpQuat rotation;

        public VrpPose(VrpVec3 position, VrpQuat rotation)
        {
            this.position = position;
            this.rotation = rotation;
        }

        public static VrpPose Identity
        {
            get { return new VrpPose(new VrpVec3(0f, 0f, 0f), VrpQuat.Identity); }
        }

        public override string ToString()
        {
            return "position " + position + ", rotation " + rotation;
        }
    }

    /// <summary>The calibration configuration (<c>VrpConfig</c>).</summary>
    [Serializable]
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpConfig
    {
        public int table_marker_id;
        public float table_marker_size_m;
        public int head_marker_id;
        public float head_marker_size_m;
        public VrpPose world_from_table_marker;
        public VrpPose center_eye_from_head_marker;
        /// <summary>One of <c>VrpConstants.VRP_METHOD_*</c>.</summary>
        public uint method;
        public uint sample_count;
    }

    /// <summary>
    /// Sample gating, convergence and camera latency (<c>VrpSessionSettings</c>); start
    /// from <c>vrp_session_settings_default</c>.
    /// </summary>
    [Serializable]
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpSessionSettings
    {
        public double max_reprojection_error_px;
        public double min_marker_width_px;
        public double max_head_speed_m_s;
        public double max_head_angular_speed_deg_s;
        public double target_position_std_error_mm;
        public double target_yaw_std_error_deg;
        public long timeout_us;
        public long camera_latency_us;
        public uint min_samples;
        /// <summary>1: reject ambiguous marker poses; 0: resolve them against the other samples.</summary>
        public uint reject_ambiguous;
        /// <summary>1: level the real branch with gravity (accelerometer readings); 0 (default): only report the tilt.</summary>
        public uint level_with_gravity;
        public uint reserved;
    }

    /// <summary>
    /// One accelerometer reading (<c>VrpAccelSample</c>): specific force in m/s² in the
    /// colour camera's frame, OpenCV convention (+X right, +Y down, +Z forward); a
    /// level camera at rest reads about (0, -9.81, 0).
    /// </summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpAccelSample
    {
        /// <summary>On the clock of the frames (<c>vrp_clock_us</c>).</summary>
        public long timestamp_us;
        public double x;
        public double y;
        public double z;
    }

    /// <summary>A marker pose as OpenCV gives it: Rodrigues <c>rvec</c>, <c>tvec</c> in metres.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct VrpCvPose
    {
        public fixed double rvec[3];
        public fixed double tvec[3];

        public static VrpCvPose Create(double rx, double ry, double rz, double tx, double ty, double tz)
        {
            var p = new VrpCvPose();
            p.rvec[0] = rx;
            p.rvec[1] = ry;
            p.rvec[2] = rz;
            p.tvec[0] = tx;
            p.tvec[1] = ty;
            p.tvec[2] = tz;
            return p;
        }
    }

    /// <summary>Progress of the calibration session (<c>VrpStatusInfo</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpStatusInfo
    {
        public ulong observations_received;
        public ulong samples_without_vr_pose;
        public uint samples_collected;
        public uint samples_required;
        public VrpSessionState state;
        public float progress;
    }

    /// <summary>Frames of the current (or last) calibration that gave no sample, by reason (<c>VrpRejectionCounts</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpRejectionCounts
    {
        public ulong table_marker_not_seen;
        public ulong head_marker_not_seen;
        public ulong duplicate_id;
        public ulong no_vr_pose;
        public ulong reprojection_error;
        public ulong marker_too_small;
        public ulong ambiguous;
        public ulong head_moving;
        /// <summary>Detected, but its sides could not be measured: no corners to pose from (ABI 5).</summary>
        public ulong marker_not_refined;
    }

    /// <summary>Rejections, standard errors, failure reason and hint (<c>VrpStatusDetails</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpStatusDetails
    {
        public VrpRejectionCounts rejected;
        /// <summary>NaN while <c>has_std_errors</c> is 0.</summary>
        public float position_std_error_mm;
        public float yaw_std_error_deg;
        public uint has_std_errors;
        public VrpFailureReason failure_reason;
        public VrpHint hint;
        public uint reserved;
        public VrpFinishReason finish_reason;
        /// <summary>95 % half-widths of the standard errors; NaN while <c>has_std_errors</c> is 0.</summary>
        public float yaw_ci95_deg;
        public float position_ci95_mm;
        public uint reserved2;
    }

    /// <summary>A converged calibration and its quality figures (<c>VrpResult</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpResult
    {
        public ulong generation;
        public VrpPose world_from_rig;
        public uint method;
        public uint samples_used;
        public uint samples_rejected;
        public float position_residual_rms_mm;
        public float position_std_error_mm;
        public float yaw_spread_deg;
        public float yaw_std_error_deg;
        public float discarded_tilt_deg;
        public float floor_tilt_deg;
        public float yaw_from_rotation_deg;
        public float yaw_from_positions_deg;
        public uint has_yaw_from_positions;
        public float head_motion_m;
        /// <summary><c>VRP_WARNING_*</c> flags; unknown bits may be added later.</summary>
        public uint warnings;
        /// <summary>Accelerometer level check: table marker tilt relative to gravity, degrees; valid if <c>has_level_check</c> is 1.</summary>
        public float level_angle_deg;
        public uint has_level_check;
        public uint level_readings;
        /// <summary>1 if the real branch was levelled with gravity.</summary>
        public uint levelled_with_gravity;
        public uint reserved;
        /// <summary>1 if the standard errors below and above are valid; 0: too few samples, they are NaN.</summary>
        public uint has_std_errors;
        /// <summary>95 % half-widths (Student-t), degrees and mm: what "±x (95 %)" shows.</summary>
        public float yaw_ci95_deg;
        public float position_ci95_mm;
        public float yaw_dof;
        public float position_dof;
        public uint reserved2;
    }

    /// <summary>The camera behind <c>vrp_feed_frame</c> (<c>VrpCameraConfig</c>): OpenCV intrinsics, top-down pixel convention.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct VrpCameraConfig
    {
        public uint width;
        public uint height;
        public double fx;
        public double fy;
        public double cx;
        public double cy;
        /// <summary>k1, k2, p1, p2, k3.</summary>
        public fixed double distortion[5];
        /// <summary>One of <c>VrpConstants.VRP_DICTIONARY_*</c>.</summary>
        public uint dictionary;
    }

    /// <summary>A point in pixels, OpenCV convention (top-down, centre of the top-left pixel at 0, 0).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpPoint2
    {
        public double x;
        public double y;
    }

    /// <summary>
    /// One marker found in a frame (<c>VrpDetection</c>). The C array
    /// <c>corners_px[4]</c> is spelt as four fields (a fixed buffer cannot hold structs):
    /// top-left, top-right, bottom-right, bottom-left as printed.
    /// </summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpDetection
    {
        public int id;
        public uint has_pose;
        public VrpPoint2 corners_px_0;
        public VrpPoint2 corners_px_1;
        public VrpPoint2 corners_px_2;
        public VrpPoint2 corners_px_3;
        public VrpPose camera_from_marker;
        public float reprojection_error_px;
        public float alternative_reprojection_error_px;
        public uint ambiguous;

        /// <summary>Corner 0 to 3.</summary>
        public VrpPoint2 Corner(int i)
        {
            switch (i)
            {
                case 0: return corners_px_0;
                case 1: return corners_px_1;
                case 2: return corners_px_2;
                case 3: return corners_px_3;
            }
            throw new ArgumentOutOfRangeException("i", "a marker has corners 0 to 3");
        }
    }

    /// <summary>Counters of the frame pipeline (<c>VrpFrameStats</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpFrameStats
    {
        public ulong frames_received;
        public ulong frames_processed;
        public ulong frames_dropped;
        public ulong detection_errors;
        public ulong frames_usable;
        public uint frames_pending;
        public VrpStatus last_worker_status;
    }

    /// <summary>State of the plugin's own camera (<c>VrpSourceStatus</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpSourceStatus
    {
        public uint state;
        public ulong frames;
        public ulong disconnects;
        public ulong frames_rejected;
    }

    /// <summary>Counters of the recording (<c>VrpRecordStats</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpRecordStats
    {
        public ulong frames_received;
        public ulong frames_recorded;
        public ulong frames_dropped;
        public ulong frames_out_of_order;
        public ulong frames_failed;
        public ulong vr_poses_recorded;
        public ulong vr_poses_dropped;
        public uint frames_pending;
        public uint recording;
    }

    /// <summary>State of the head-offset procedure (<c>VrpHeadOffsetState</c>).</summary>
    public enum VrpHeadOffsetState : uint
    {
        Idle = 0,
        Collecting = 1,
        Solving = 2,
        Done = 3,
        Failed = 4,
    }

    /// <summary>Progress and motion coverage of the head-offset procedure (<c>VrpHeadOffsetStatus</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct VrpHeadOffsetStatus
    {
        public VrpHeadOffsetState state;
        public float progress;
        public float coverage;
        public float turn_range_deg;
        public float nod_range_deg;
        public uint views;
    }

    /// <summary>A measured head-marker mounting and camera latency (<c>VrpHeadOffsetResult</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct VrpHeadOffsetResult
    {
        public VrpPose center_eye_from_head_marker;
        public long camera_latency_us;
        public fixed float position_std_error_mm[3];
        public fixed float rotation_std_error_deg[3];
        public float latency_std_error_us;
        public float residual_rms_px;
        public float residual_rms_mm;
        public uint samples_used;
        public uint samples_rejected;
    }

    /// <summary>State of the drift watch (<c>VrpWatchState</c>).</summary>
    public enum VrpWatchState : uint
    {
        Off = 0,
        Learning = 1,
        Watching = 2,
        Drifted = 3,
    }

    /// <summary>What the drift watch's latest detection was (<c>VrpDriftKind</c>).</summary>
    public enum VrpDriftKind : uint
    {
        None = 0,
        TrackingJump = 1,
        CameraMoved = 2,
        TableMoved = 3,
        Unknown = 4,
    }

    /// <summary>The drift watch's status (<c>VrpWatchStatus</c>).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct VrpWatchStatus
    {
        public ulong frames_tested;
        public ulong frames_skipped;
        public long last_frame_us;
        public long detected_at_us;
        public long change_start_us;
        public VrpWatchState state;
        public uint drift;
        public VrpDriftKind kind;
        public uint detections;
        public uint has_residual;
        public float residual_mm;
        public float residual_deg;
        public float current_offset_mm;
        public float current_offset_deg;
        public fixed float offset_mm[3];
        public float offset_norm_mm;
        public float rotation_offset_deg;
        public float statistic;
        public float threshold;
        public uint recalibrate;
        public uint table_seen;
        public uint enabled;
        public uint learn_frames_needed;
    }
}
