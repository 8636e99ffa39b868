//! The `#[repr(C)]` types of the ABI and their conversion to and from the core.
//!
//! Poses are f32 and layout-identical to Unity's `Vector3` and `Quaternion`, so
//! C# can pass `ref Vector3`/`ref Quaternion`-shaped blittable structs directly.

use super::status::{FfiError, VrpStatus};
use crate::calibration::{
    CalibrationConfig, CalibrationResult, Convergence, FailureReason, FinishReason, Gates, Hint,
    MarkerSpec, Method, QualityWarnings, RejectionCounts, SessionState, SessionStatus,
};
use crate::camera::PixelFormat;
use crate::geometry::{opencv_to_unity, CameraIntrinsics, Pose};
use crate::vision::{Dictionary, SeenMarker};
use nalgebra::{Rotation3, Vector3};
use std::mem::{align_of, offset_of, size_of};

/// A position in metres, Unity convention (left-handed, +X right, +Y up,
/// +Z forward). Same layout as `UnityEngine.Vector3`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VrpVec3 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// A rotation quaternion in Unity's (x, y, z, w) order. Same layout as
/// `UnityEngine.Quaternion`. Inputs must be unit within 1e-3 (they are
/// renormalised); outputs are unit.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpQuat {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub w: f32,
}

/// A rigid transform `a_from_b` in Unity convention: maps points given in
/// frame b into frame a (`p_a = rotation * p_b + position`), like a Unity
/// Transform's `position`/`rotation` relative to its parent.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpPose {
    pub position: VrpVec3,
    pub rotation: VrpQuat,
}

/// A marker pose exactly as OpenCV gives it (`solvePnP`,
/// `aruco::estimatePoseSingleMarkers`): camera +X right, +Y down, +Z forward;
/// marker +Z out of the printed face. `rvec` is a Rodrigues rotation vector
/// (axis times angle in radians), `tvec` the marker centre in metres.
/// Converted to Unity convention at the boundary.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpCvPose {
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
}

/// Which correction the calibration computes; one of the `VRP_METHOD_*` values.
pub type VrpMethod = u32;
/// Yaw about world +Y plus a translation: the floor never tilts (default).
pub const VRP_METHOD_WORLD_YAW: VrpMethod = 0;
/// The seed paper's formula (restricts about the head marker's Y; tilts the
/// floor if the head was pitched). For comparison.
pub const VRP_METHOD_PAPER: VrpMethod = 1;
/// No restriction (full rotation). Diagnostics only.
pub const VRP_METHOD_FULL: VrpMethod = 2;

/// State of the calibration session.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpSessionState {
    /// No calibration started.
    Idle = 0,
    /// `vrp_calibration_begin` was called; samples are being collected.
    Collecting = 1,
    /// The last calibration converged; its result is published.
    Converged = 2,
    /// The last calibration failed; see `vrp_calibration_failure`.
    Failed = 3,
    /// The last calibration was cancelled.
    Cancelled = 4,
    /// The last calibration ended with a result whose standard errors did not
    /// reach the targets (or that had too few samples for any): it is
    /// published, `VRP_WARNING_PRECISION_NOT_REACHED` is set, and
    /// `VrpStatusDetails.finish_reason` says why it ended. Not converged.
    Finished = 5,
}

/// Why a calibration ended `VRP_SESSION_STATE_FINISHED`, in `VrpStatusDetails.finish_reason`.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpFinishReason {
    /// The state is not `VRP_SESSION_STATE_FINISHED`.
    None = 0,
    /// `sample_count` samples were collected before the precision was reached.
    SampleLimit = 1,
    /// The recording ended (or `vrp_calibration_finish` was called) before the
    /// precision was reached.
    EndedWithRecording = 2,
}

/// The calibration configuration. Get a valid starting point from
/// `vrp_config_default`, change fields, apply with `vrp_set_config`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpConfig {
    /// Dictionary id of the marker on the table.
    pub table_marker_id: i32,
    /// Edge length of the table marker's outer black square, metres.
    pub table_marker_size_m: f32,
    /// Dictionary id of the marker on the headset.
    pub head_marker_id: i32,
    /// Edge length of the head marker's outer black square, metres.
    pub head_marker_size_m: f32,
    /// Pose of the table marker's virtual twin in the Unity scene.
    pub world_from_table_marker: VrpPose,
    /// Pose of the head marker relative to the VR camera (centre eye).
    pub center_eye_from_head_marker: VrpPose,
    /// One of `VRP_METHOD_*`.
    pub method: VrpMethod,
    /// Number of samples (observations paired with a VR pose) to collect, 1 to 1000.
    pub sample_count: u32,
}

/// Progress of the calibration session, from `vrp_calibration_status`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpStatusInfo {
    /// Observations fed since the context was created.
    pub observations_received: u64,
    /// Observations of the current calibration that could not be paired with
    /// a VR pose: outside the fed VR poses' time span, or in a gap of more than
    /// 0.1 s between them. Reset by `vrp_calibration_begin`.
    pub samples_without_vr_pose: u64,
    /// Samples collected by the current (or last) calibration.
    pub samples_collected: u32,
    /// `sample_count` of the configuration.
    pub samples_required: u32,
    pub state: VrpSessionState,
    /// 0 to 1.
    pub progress: f32,
}

/// A converged calibration, from `vrp_calibration_result`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpResult {
    /// The same generation `vrp_get_transform` reports for this result (at least 1).
    pub generation: u64,
    /// The new pose of the VR rig (XR origin) in the world: assign it to the
    /// rig's Transform.
    pub world_from_rig: VrpPose,
    /// The `VRP_METHOD_*` that produced it.
    pub method: VrpMethod,
    pub samples_used: u32,
    pub samples_rejected: u32,
    /// RMS of the head-marker position residuals after the correction, mm.
    pub position_residual_rms_mm: f32,
    /// Standard error of the translation, mm.
    pub position_std_error_mm: f32,
    /// Spread of the per-sample yaw corrections, degrees.
    pub yaw_spread_deg: f32,
    /// Standard error of the yaw, degrees.
    pub yaw_std_error_deg: f32,
    /// Tilt the restriction to a yaw threw away, degrees.
    pub discarded_tilt_deg: f32,
    /// Tilt of the new rig's floor relative to the old one, degrees (0 for world-yaw).
    pub floor_tilt_deg: f32,
    /// Yaw of the correction from the correction rotations alone, degrees.
    pub yaw_from_rotation_deg: f32,
    /// Yaw of the correction from the head-marker trajectory, degrees; valid
    /// only if `has_yaw_from_positions` is 1 (the head moved enough).
    pub yaw_from_positions_deg: f32,
    /// 1 if `yaw_from_positions_deg` is valid, else 0.
    pub has_yaw_from_positions: u32,
    /// RMS horizontal spread of the head-marker positions, metres.
    pub head_motion_m: f32,
    /// `VRP_WARNING_*` flags (0: no warning). Unknown bits may be added later: ignore them.
    pub warnings: VrpWarnings,
    /// Accelerometer level check: the angle between gravity and the virtual
    /// world's up seen through the table marker, degrees — how far the
    /// physical table marker is mounted tilted relative to its virtual twin
    /// (before any levelling). Valid only if `has_level_check` is 1.
    pub level_angle_deg: f32,
    /// 1 if the level was checked (accelerometer readings were fed while the
    /// samples were taken), else 0: then `level_angle_deg` is 0 and means nothing.
    pub has_level_check: u32,
    /// Accelerometer readings the level check averaged.
    pub level_readings: u32,
    /// 1 if the real branch was levelled with gravity before calibrating
    /// (`VrpSessionSettings.level_with_gravity` and readings available).
    pub levelled_with_gravity: u32,
    /// Always 0 (padding made explicit, so C# and C agree on the size).
    pub reserved: u32,
    /// 1 if `position_std_error_mm`, `yaw_std_error_deg` and the fields below
    /// are valid; 0 when the samples were too few for a standard error: then
    /// they are NaN (ABI 4).
    pub has_std_errors: u32,
    /// Half-widths of the 95 % intervals (Student-t), degrees and mm: "±x (95 %)".
    pub yaw_ci95_deg: f32,
    pub position_ci95_mm: f32,
    /// Effective degrees of freedom of the standard errors.
    pub yaw_dof: f32,
    pub position_dof: f32,
    /// Always 0.
    pub reserved2: u32,
}

/// Bit flags of `VrpResult.warnings`.
pub type VrpWarnings = u32;
/// The restriction to a yaw threw away more than 1 degree of pitch/roll: the
/// physical table marker is not level, or the head-marker offset is wrong.
pub const VRP_WARNING_LARGE_TILT_DISCARDED: VrpWarnings = 1;
/// The calibration stopped at `sample_count` before the standard errors
/// reached the targets of `VrpSessionSettings` (within 4 times them).
pub const VRP_WARNING_PRECISION_NOT_REACHED: VrpWarnings = 2;
/// More than a quarter of the samples were rejected as outliers.
pub const VRP_WARNING_MANY_OUTLIERS: VrpWarnings = 4;
/// The accelerometer level check found the physical table marker mounted more
/// than 0.5 degrees off its virtual twin relative to gravity (every degree is
/// about 17 mm at 1 m from the marker): level it, move its twin, or set
/// `VrpSessionSettings.level_with_gravity`.
pub const VRP_WARNING_TABLE_MARKER_TILTED: VrpWarnings = 8;
/// `level_with_gravity` was set but no accelerometer readings were fed while
/// the samples were taken: the result is not levelled.
pub const VRP_WARNING_LEVELLING_NOT_APPLIED: VrpWarnings = 16;
/// The yaw from the head marker's rotation disagreed with the yaw from its
/// trajectory beyond both standard errors (a planar flip of the small marker,
/// or its out-of-plane error): the trajectory's yaw alone was kept.
pub const VRP_WARNING_ROTATION_YAW_DISCARDED: VrpWarnings = 32;

/// One accelerometer reading for `vrp_feed_accel`: the specific force in
/// m/s² ("up" at rest: gravity's reaction) in the colour camera's frame,
/// **OpenCV convention** (+X right, +Y down, +Z forward), as librealsense
/// reports a D435i's accelerometer once rotated by its accel→colour
/// extrinsics: a level camera at rest reads about (0, -9.81, 0).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpAccelSample {
    /// On the clock of the frames (`vrp_clock_us`, or the file's timeline).
    pub timestamp_us: i64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Sample gating, convergence and camera latency of the calibration (the parts
/// of the configuration that are not in `VrpConfig`). Get a valid starting
/// point from `vrp_session_settings_default`, change fields, apply with
/// `vrp_set_session_settings`. f64 so that values round-trip exactly.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpSessionSettings {
    /// Largest RMS reprojection error of a marker pose, px (default 1).
    pub max_reprojection_error_px: f64,
    /// Smallest marker side in the image, px (default 16): below it the pose is too noisy.
    pub min_marker_width_px: f64,
    /// Fastest head motion at which a sample is used, m/s (default 0.6).
    pub max_head_speed_m_s: f64,
    /// Fastest head rotation at which a sample is used, deg/s (default 45).
    pub max_head_angular_speed_deg_s: f64,
    /// Converged once the position standard error is at most this, mm (default 0.5) ...
    pub target_position_std_error_mm: f64,
    /// ... and the yaw standard error at most this, degrees (default 0.05).
    pub target_yaw_std_error_deg: f64,
    /// A calibration fails if it has not converged this long after its first
    /// frame or VR pose, µs on the feeding clock (default 10 s).
    pub timeout_us: i64,
    /// Camera latency, µs (0 to 2 s, default 0): a frame stamped `t` was
    /// captured at `t - camera_latency_us` and is paired with the VR pose of
    /// that moment. 0 when frames are stamped with their capture time.
    pub camera_latency_us: i64,
    /// Fewest samples before convergence is checked (at least 1, default 10;
    /// capped at `VrpConfig.sample_count`, where the calibration always stops).
    pub min_samples: u32,
    /// 1: reject marker poses whose two planar solutions are about equally
    /// good; 0 (default): keep them and resolve them against the other samples.
    pub reject_ambiguous: u32,
    /// 1: level the real branch with gravity (the accelerometer readings of
    /// `vrp_feed_accel` or of the context's own RealSense camera) before
    /// calibrating, for a table marker mounted tilted relative to its twin;
    /// 0 (default): only report the tilt. Limited by the IMU's own bias
    /// (0.1-0.3 degrees on a D435i).
    pub level_with_gravity: u32,
    /// Must be 0 (padding made explicit): anything else is INVALID_ARGUMENT.
    pub reserved: u32,
}

/// Why the last calibration failed, in `VrpStatusDetails.failure_reason`.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpFailureReason {
    /// The last calibration did not fail (or none ran).
    None = 0,
    /// Most frames did not show both markers.
    MarkersNotSeen = 1,
    /// Most frames with both markers were taken while the head moved too fast.
    HeadMoving = 2,
    /// The samples disagree too much for the targets (wrong marker size or
    /// offset, a moving table).
    SpreadTooLarge = 3,
    /// Not enough samples before the timeout, for no single dominant reason.
    Timeout = 4,
    /// The samples do not determine a correction (degenerate geometry).
    Degenerate = 5,
}

/// Frames of the current (or last) calibration that gave no sample, by
/// reason. Reset by `vrp_calibration_begin`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VrpRejectionCounts {
    /// The table marker was not detected (frames through `vrp_feed_frame` only).
    pub table_marker_not_seen: u64,
    /// The head marker was not detected (frames through `vrp_feed_frame` only).
    pub head_marker_not_seen: u64,
    /// A marker id was decoded twice (frames through `vrp_feed_frame` only).
    pub duplicate_id: u64,
    /// No VR pose at the frame's capture time (the same as
    /// `VrpStatusInfo.samples_without_vr_pose`).
    pub no_vr_pose: u64,
    /// A marker pose reprojected worse than `max_reprojection_error_px`.
    pub reprojection_error: u64,
    /// A marker was smaller than `min_marker_width_px`.
    pub marker_too_small: u64,
    /// An ambiguous pose while `reject_ambiguous` is 1.
    pub ambiguous: u64,
    /// The head moved or turned faster than the settings allow.
    pub head_moving: u64,
    /// A marker was detected but its sides could not be measured, so it has
    /// no corners to pose from (ABI 5; frames through `vrp_feed_frame` only).
    pub marker_not_refined: u64,
}

/// What `VrpStatusInfo` does not say, from `vrp_calibration_status_details`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpStatusDetails {
    pub rejected: VrpRejectionCounts,
    /// Latest standard errors of the calibration (collecting: the estimate so
    /// far; afterwards: the last estimate), mm and degrees. NaN while
    /// `has_std_errors` is 0 (fewer than `min_samples` samples yet).
    pub position_std_error_mm: f32,
    pub yaw_std_error_deg: f32,
    /// 1 if the standard errors are valid, else 0.
    pub has_std_errors: u32,
    /// Why the last calibration failed (`VRP_FAILURE_REASON_NONE` unless the
    /// state is `VRP_SESSION_STATE_FAILED`); the sentence is in `vrp_calibration_failure`.
    pub failure_reason: VrpFailureReason,
    /// While collecting: the most useful thing the user could do now.
    pub hint: VrpHint,
    /// Always 0 (padding made explicit, so C# and C agree on the size).
    pub reserved: u32,
    /// Why the last calibration ended `VRP_SESSION_STATE_FINISHED` (ABI 4).
    pub finish_reason: VrpFinishReason,
    /// Half-widths of the 95 % intervals of the latest standard errors,
    /// degrees and mm; NaN while `has_std_errors` is 0.
    pub yaw_ci95_deg: f32,
    pub position_ci95_mm: f32,
    /// Always 0.
    pub reserved2: u32,
}

/// What the user could do to help a collecting calibration along, in
/// `VrpStatusDetails.hint`, for the host to show.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpHint {
    /// Nothing to suggest (or not collecting).
    None = 0,
    /// Most recent frames miss a marker: face the camera, clear the line of sight.
    ShowMarkers = 1,
    /// The head moves too fast to be used: hold still for a moment.
    HoldStill = 2,
    /// The yaw is still imprecise and the head has hardly moved: a slow step
    /// towards (or away from) the camera makes it observable.
    StepTowardsCamera = 3,
}

/// Layout of the pixels given to `vrp_feed_frame`; one of the
/// `VRP_PIXEL_FORMAT_*` values (8 bits per channel; 0 is deliberately invalid,
/// so a zero-initialised value is caught).
pub type VrpPixelFormat = u32;
/// One byte per pixel, grey.
pub const VRP_PIXEL_FORMAT_GRAY8: VrpPixelFormat = 1;
/// Bytes R, G, B.
pub const VRP_PIXEL_FORMAT_RGB24: VrpPixelFormat = 2;
/// Bytes R, G, B, A: Unity's `Color32` / `TextureFormat.RGBA32`.
pub const VRP_PIXEL_FORMAT_RGBA32: VrpPixelFormat = 3;
/// Bytes B, G, R, A: `TextureFormat.BGRA32`, most Windows capture APIs.
pub const VRP_PIXEL_FORMAT_BGRA32: VrpPixelFormat = 4;

/// A marker dictionary: one of the `VRP_DICTIONARY_*` values, which are the
/// values of OpenCV's `cv::aruco::PREDEFINED_DICTIONARY_NAME` (`DICT_4X4_50`
/// = 0 ... `DICT_APRILTAG_36h11` = 20), so an OpenCV id can be passed as is.
pub type VrpDictionary = u32;

impl VrpCameraConfig {
    /// The ABI form of a camera model with a `VRP_DICTIONARY_*`.
    pub fn from_intrinsics(k: &CameraIntrinsics, dictionary: VrpDictionary) -> VrpCameraConfig {
        VrpCameraConfig {
            width: k.width,
            height: k.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            distortion: k.distortion,
            dictionary,
        }
    }
}
pub const VRP_DICTIONARY_4X4_50: VrpDictionary = 0;
pub const VRP_DICTIONARY_4X4_100: VrpDictionary = 1;
pub const VRP_DICTIONARY_4X4_250: VrpDictionary = 2;
pub const VRP_DICTIONARY_4X4_1000: VrpDictionary = 3;
pub const VRP_DICTIONARY_5X5_50: VrpDictionary = 4;
pub const VRP_DICTIONARY_5X5_100: VrpDictionary = 5;
pub const VRP_DICTIONARY_5X5_250: VrpDictionary = 6;
pub const VRP_DICTIONARY_5X5_1000: VrpDictionary = 7;
pub const VRP_DICTIONARY_6X6_50: VrpDictionary = 8;
pub const VRP_DICTIONARY_6X6_100: VrpDictionary = 9;
pub const VRP_DICTIONARY_6X6_250: VrpDictionary = 10;
pub const VRP_DICTIONARY_6X6_1000: VrpDictionary = 11;
pub const VRP_DICTIONARY_7X7_50: VrpDictionary = 12;
pub const VRP_DICTIONARY_7X7_100: VrpDictionary = 13;
pub const VRP_DICTIONARY_7X7_250: VrpDictionary = 14;
pub const VRP_DICTIONARY_7X7_1000: VrpDictionary = 15;
pub const VRP_DICTIONARY_ARUCO_ORIGINAL: VrpDictionary = 16;
pub const VRP_DICTIONARY_APRILTAG_16H5: VrpDictionary = 17;
pub const VRP_DICTIONARY_APRILTAG_25H9: VrpDictionary = 18;
pub const VRP_DICTIONARY_APRILTAG_36H10: VrpDictionary = 19;
/// The default of the project's tools and simulations.
pub const VRP_DICTIONARY_APRILTAG_36H11: VrpDictionary = 20;

/// The largest accepted camera width and height, pixels.
pub const VRP_MAX_FRAME_SIDE: u32 = 16384;

/// The camera that produces the frames given to `vrp_feed_frame`, set with
/// `vrp_set_camera`. Intrinsics and distortion are OpenCV's
/// (`calibrateCamera`): pixel (0, 0) is the centre of the top-left pixel of
/// the image as the camera delivers it, top row first — whatever row order
/// the frames are later passed in.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpCameraConfig {
    /// Frame size in pixels, 1 to `VRP_MAX_FRAME_SIDE`; every frame must have it.
    pub width: u32,
    pub height: u32,
    /// Focal lengths, pixels (positive).
    pub fx: f64,
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    pub cy: f64,
    /// OpenCV distortion k1, k2, p1, p2, k3 (all 0 for none).
    pub distortion: [f64; 5],
    /// One of `VRP_DICTIONARY_*`.
    pub dictionary: VrpDictionary,
}

/// A point in pixels, OpenCV pixel convention: origin at the centre of the
/// top-left pixel of the (top-down) image, +x right, +y down.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VrpPoint2 {
    pub x: f64,
    pub y: f64,
}

/// One marker found in a frame, from `vrp_get_detections`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpDetection {
    /// Id in the camera's dictionary.
    pub id: i32,
    /// 1 if the pose fields are valid: the marker is the table or head marker
    /// of the configuration (whose sizes are known) and its pose was solved.
    pub has_pose: u32,
    /// Corners of the outer black square in OpenCV order: top-left, top-right,
    /// bottom-right, bottom-left as printed. For an overlay on a bottom-up
    /// texture use `height - 1 - y`.
    pub corners_px: [VrpPoint2; 4],
    /// The marker's pose in the camera, Unity convention (camera: +X right,
    /// +Y up, +Z forward; marker: +Y to its top edge, +Z into the printed face).
    pub camera_from_marker: VrpPose,
    /// RMS distance between the corners and the pose's reprojected corners, px.
    pub reprojection_error_px: f32,
    /// The same for the other planar solution (the "flipped" pose), px.
    pub alternative_reprojection_error_px: f32,
    /// 1 if the two planar solutions explain the corners about equally well
    /// (the pose may flip; the calibration then considers both).
    pub ambiguous: u32,
}

/// Counters of the frame pipeline, from `vrp_frame_stats`. At any moment
/// `frames_received == frames_processed + frames_dropped + frames_pending`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpFrameStats {
    /// Frames accepted by `vrp_feed_frame` (rejected calls are not counted).
    pub frames_received: u64,
    /// Frames the worker finished, successfully or not.
    pub frames_processed: u64,
    /// Frames dropped unprocessed because the queue was full (oldest first).
    pub frames_dropped: u64,
    /// Processed frames whose detection failed or panicked (see `last_worker_status`).
    pub detection_errors: u64,
    /// Processed frames that gave a calibration observation (both markers seen
    /// once each), fed to the session; an ambiguous pose is passed on with both
    /// planar solutions, which the calibration resolves.
    pub frames_usable: u64,
    /// Frames queued or being processed right now.
    pub frames_pending: u32,
    /// Outcome of the last processed frame: OK; INVALID_CONFIG, INVALID_ARGUMENT
    /// or INTERNAL if detection failed; CALIBRATION_FAILED if its observation
    /// completed a calibration that failed; PANIC if the worker panicked (it
    /// keeps running). The message is in `vrp_last_error`.
    pub last_worker_status: super::VrpStatus,
}

/// Counters of the recording, from `vrp_record_stats` (the running one, or
/// the last one after `vrp_record_stop`; reset by `vrp_record_start`). At any
/// moment `frames_received == frames_recorded + frames_dropped +
/// frames_out_of_order + frames_failed + frames_pending`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpRecordStats {
    /// Frames accepted by `vrp_feed_frame` while recording.
    pub frames_received: u64,
    /// Frames written to the session folder.
    pub frames_recorded: u64,
    /// Frames not recorded because the writer's queue was full (the disk was
    /// too slow); the caller was never blocked.
    pub frames_dropped: u64,
    /// Frames not recorded because their timestamp was older than the
    /// previous recorded frame's (a replay needs them in time order).
    pub frames_out_of_order: u64,
    /// Frames whose file could not be written (`vrp_record_stop` then reports IO_ERROR).
    pub frames_failed: u64,
    /// VR poses (accepted by `vrp_feed_vr_pose`) written.
    pub vr_poses_recorded: u64,
    /// VR poses not recorded because the writer's queue was full.
    pub vr_poses_dropped: u64,
    /// Frames queued for, or being written by, the writer.
    pub frames_pending: u32,
    /// 1 while recording, else 0.
    pub recording: u32,
}

// The layout is the ABI: C and C# rely on these exact sizes and offsets.
const _: () = {
    assert!(size_of::<VrpVec3>() == 12 && align_of::<VrpVec3>() == 4);
    assert!(size_of::<VrpQuat>() == 16 && align_of::<VrpQuat>() == 4);
    assert!(offset_of!(VrpQuat, w) == 12);
    assert!(size_of::<VrpPose>() == 28 && align_of::<VrpPose>() == 4);
    assert!(offset_of!(VrpPose, rotation) == 12);
    assert!(size_of::<VrpCvPose>() == 48 && offset_of!(VrpCvPose, tvec) == 24);
    assert!(size_of::<VrpConfig>() == 80);
    assert!(offset_of!(VrpConfig, world_from_table_marker) == 16);
    assert!(offset_of!(VrpConfig, center_eye_from_head_marker) == 44);
    assert!(offset_of!(VrpConfig, method) == 72);
    assert!(offset_of!(VrpConfig, sample_count) == 76);
    assert!(size_of::<VrpSessionState>() == 4);
    assert!(size_of::<VrpStatusInfo>() == 32);
    assert!(offset_of!(VrpStatusInfo, state) == 24);
    assert!(offset_of!(VrpStatusInfo, progress) == 28);
    assert!(size_of::<VrpResult>() == 136);
    assert!(offset_of!(VrpResult, has_std_errors) == 112);
    assert!(offset_of!(VrpResult, position_dof) == 128);
    assert!(offset_of!(VrpResult, warnings) == 88);
    assert!(offset_of!(VrpResult, level_angle_deg) == 92);
    assert!(offset_of!(VrpResult, has_level_check) == 96);
    assert!(offset_of!(VrpResult, level_readings) == 100);
    assert!(offset_of!(VrpResult, levelled_with_gravity) == 104);
    assert!(size_of::<VrpAccelSample>() == 32 && offset_of!(VrpAccelSample, z) == 24);
    assert!(offset_of!(VrpResult, world_from_rig) == 8);
    assert!(offset_of!(VrpResult, method) == 36);
    assert!(offset_of!(VrpResult, floor_tilt_deg) == 68);
    assert!(offset_of!(VrpResult, head_motion_m) == 84);
    assert!(size_of::<super::VrpStatus>() == 4);
    assert!(size_of::<VrpCameraConfig>() == 88);
    assert!(offset_of!(VrpCameraConfig, fx) == 8);
    assert!(offset_of!(VrpCameraConfig, distortion) == 40);
    assert!(offset_of!(VrpCameraConfig, dictionary) == 80);
    assert!(size_of::<VrpPoint2>() == 16);
    assert!(size_of::<VrpDetection>() == 112 && align_of::<VrpDetection>() == 8);
    assert!(offset_of!(VrpDetection, corners_px) == 8);
    assert!(offset_of!(VrpDetection, camera_from_marker) == 72);
    assert!(offset_of!(VrpDetection, reprojection_error_px) == 100);
    assert!(offset_of!(VrpDetection, ambiguous) == 108);
    assert!(size_of::<VrpFrameStats>() == 48);
    assert!(offset_of!(VrpFrameStats, frames_pending) == 40);
    assert!(offset_of!(VrpFrameStats, last_worker_status) == 44);
    assert!(size_of::<VrpSessionSettings>() == 80 && align_of::<VrpSessionSettings>() == 8);
    assert!(offset_of!(VrpSessionSettings, level_with_gravity) == 72);
    assert!(offset_of!(VrpSessionSettings, timeout_us) == 48);
    assert!(offset_of!(VrpSessionSettings, min_samples) == 64);
    assert!(size_of::<VrpFailureReason>() == 4);
    assert!(size_of::<VrpRecordStats>() == 64);
    assert!(offset_of!(VrpRecordStats, frames_pending) == 56);
    assert!(size_of::<VrpRejectionCounts>() == 72);
    assert!(size_of::<VrpStatusDetails>() == 112);
    assert!(offset_of!(VrpStatusDetails, finish_reason) == 96);
    assert!(offset_of!(VrpStatusDetails, position_ci95_mm) == 104);
    assert!(size_of::<VrpFinishReason>() == 4);
    assert!(offset_of!(VrpStatusDetails, hint) == 88);
    assert!(offset_of!(VrpStatusDetails, position_std_error_mm) == 72);
    assert!(offset_of!(VrpStatusDetails, failure_reason) == 84);
    assert!(size_of::<super::VrpWatchState>() == 4 && size_of::<super::VrpDriftKind>() == 4);
    assert!(size_of::<super::VrpWatchStatus>() == 120 && align_of::<super::VrpWatchStatus>() == 8);
    assert!(offset_of!(super::VrpWatchStatus, detected_at_us) == 24);
    assert!(offset_of!(super::VrpWatchStatus, state) == 40);
    assert!(offset_of!(super::VrpWatchStatus, kind) == 48);
    assert!(offset_of!(super::VrpWatchStatus, residual_mm) == 60);
    assert!(offset_of!(super::VrpWatchStatus, offset_mm) == 76);
    assert!(offset_of!(super::VrpWatchStatus, recalibrate) == 104);
    assert!(offset_of!(super::VrpWatchStatus, learn_frames_needed) == 116);
};

/// Largest accepted `| |q| - 1 |`; the same tolerance as `Pose::from_unity`.
const UNIT_TOLERANCE: f64 = 1e-3;

fn check_finite(what: &str, values: &[f64]) -> Result<(), FfiError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(FfiError::new(
            VrpStatus::NotFinite,
            format!("{what} contains NaN or infinity"),
        ))
    }
}

/// Every position at the ABI is within a room: beyond ±1 km the f32/f64
/// math is meaningless (and near f32::MAX it overflows while solving).
fn check_position(what: &str, position: &[f64; 3]) -> Result<(), FfiError> {
    let max = crate::calibration::MAX_POSITION_M;
    match position.iter().find(|v| v.abs() > max) {
        None => Ok(()),
        Some(v) => Err(FfiError::new(
            VrpStatus::InvalidArgument,
            format!("{what}.position has {v:?}, beyond ±{max} m"),
        )),
    }
}

impl VrpPose {
    pub(crate) fn to_core(self, what: &str) -> Result<Pose, FfiError> {
        let p = self.position;
        let q = self.rotation;
        let position = [p.x as f64, p.y as f64, p.z as f64];
        let rotation = [q.x as f64, q.y as f64, q.z as f64, q.w as f64];
        check_finite(what, &position)?;
        check_finite(what, &rotation)?;
        check_position(what, &position)?;
        let norm = rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(FfiError::new(
                VrpStatus::NotUnitQuaternion,
                format!("{what}.rotation has norm {norm:.6}, expected 1 (within 1e-3)"),
            ));
        }
        Pose::from_unity(position, rotation)
            .map_err(|m| FfiError::new(VrpStatus::InvalidArgument, format!("{what}: {m}")))
    }

    /// A core pose at the ABI (f32, Unity convention); also for hosts written in Rust.
    pub fn from_core(pose: &Pose) -> VrpPose {
        let [px, py, pz] = pose.position_array();
        let [qx, qy, qz, qw] = pose.rotation_xyzw();
        VrpPose {
            position: VrpVec3 {
                x: px as f32,
                y: py as f32,
                z: pz as f32,
            },
            rotation: VrpQuat {
                x: qx as f32,
                y: qy as f32,
                z: qz as f32,
                w: qw as f32,
            },
        }
    }
}

impl VrpCvPose {
    /// The Unity-convention `camera_from_marker` of this OpenCV pose.
    pub(crate) fn to_core(self, what: &str) -> Result<Pose, FfiError> {
        check_finite(what, &self.rvec)?;
        check_finite(what, &self.tvec)?;
        check_position(what, &self.tvec)?;
        let rotation_cv = Rotation3::from_scaled_axis(Vector3::from(self.rvec));
        Ok(opencv_to_unity(
            rotation_cv.matrix(),
            &Vector3::from(self.tvec),
        ))
    }
}

pub(crate) fn method_from_raw(raw: VrpMethod) -> Result<Method, FfiError> {
    match raw {
        VRP_METHOD_WORLD_YAW => Ok(Method::WorldYaw),
        VRP_METHOD_PAPER => Ok(Method::Paper),
        VRP_METHOD_FULL => Ok(Method::Full),
        other => Err(FfiError::new(
            VrpStatus::InvalidArgument,
            format!("method {other} is not one of VRP_METHOD_WORLD_YAW (0), VRP_METHOD_PAPER (1), VRP_METHOD_FULL (2)"),
        )),
    }
}

pub(crate) fn method_to_raw(method: Method) -> VrpMethod {
    match method {
        Method::WorldYaw => VRP_METHOD_WORLD_YAW,
        Method::Paper => VRP_METHOD_PAPER,
        Method::Full => VRP_METHOD_FULL,
    }
}

fn marker_size(what: &str, size_m: f32) -> Result<f64, FfiError> {
    check_finite(what, &[size_m as f64])?;
    Ok(size_m as f64)
}

impl VrpConfig {
    /// The ABI's view of a calibration configuration (for Rust callers and
    /// tests that configure a context from a core `CalibrationConfig`).
    pub fn from_core(c: &CalibrationConfig) -> VrpConfig {
        VrpConfig {
            table_marker_id: c.table_marker.id,
            table_marker_size_m: c.table_marker.size_m as f32,
            head_marker_id: c.head_marker.id,
            head_marker_size_m: c.head_marker.size_m as f32,
            world_from_table_marker: VrpPose::from_core(&c.world_from_table_marker),
            center_eye_from_head_marker: VrpPose::from_core(&c.center_eye_from_head_marker),
            method: method_to_raw(c.method),
            sample_count: u32::try_from(c.sample_count).unwrap_or(u32::MAX),
        }
    }

    /// Checks and converts onto `base`, whose fields that are not in
    /// `VrpConfig` (gates, convergence, latency) are kept; the core's
    /// `validate` runs afterwards on the result.
    pub(crate) fn to_core(self, base: &CalibrationConfig) -> Result<CalibrationConfig, FfiError> {
        Ok(CalibrationConfig {
            table_marker: MarkerSpec {
                id: self.table_marker_id,
                size_m: marker_size("config.table_marker_size_m", self.table_marker_size_m)?,
            },
            head_marker: MarkerSpec {
                id: self.head_marker_id,
                size_m: marker_size("config.head_marker_size_m", self.head_marker_size_m)?,
            },
            world_from_table_marker: self
                .world_from_table_marker
                .to_core("config.world_from_table_marker")?,
            center_eye_from_head_marker: self
                .center_eye_from_head_marker
                .to_core("config.center_eye_from_head_marker")?,
            method: method_from_raw(self.method)?,
            sample_count: self.sample_count as usize,
            // Gating, convergence and latency are VrpSessionSettings.
            ..base.clone()
        })
    }
}

impl VrpSessionState {
    pub(crate) fn from_core(s: SessionState) -> VrpSessionState {
        match s {
            SessionState::Idle => VrpSessionState::Idle,
            SessionState::Collecting => VrpSessionState::Collecting,
            SessionState::Converged => VrpSessionState::Converged,
            SessionState::Failed => VrpSessionState::Failed,
            SessionState::Cancelled => VrpSessionState::Cancelled,
            SessionState::Finished => VrpSessionState::Finished,
        }
    }
}

fn saturate_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

impl VrpStatusInfo {
    pub(crate) fn from_core(s: &SessionStatus, samples_required: usize) -> VrpStatusInfo {
        VrpStatusInfo {
            observations_received: s.observations_received,
            samples_without_vr_pose: s.samples_without_vr_pose,
            samples_collected: saturate_u32(s.samples_collected),
            samples_required: saturate_u32(samples_required),
            state: VrpSessionState::from_core(s.state),
            progress: s.progress.clamp(0.0, 1.0) as f32,
        }
    }
}

impl VrpResult {
    pub(crate) fn from_core(r: &CalibrationResult, generation: u64) -> VrpResult {
        let q = &r.quality;
        VrpResult {
            generation,
            world_from_rig: VrpPose::from_core(&r.world_from_rig),
            method: method_to_raw(r.method),
            samples_used: saturate_u32(q.samples_used),
            samples_rejected: saturate_u32(q.samples_rejected),
            position_residual_rms_mm: q.position_residual_rms_mm as f32,
            position_std_error_mm: nan_if_none(q.position_std_error_mm),
            yaw_spread_deg: q.yaw_spread_deg as f32,
            yaw_std_error_deg: nan_if_none(q.yaw_std_error_deg),
            discarded_tilt_deg: q.discarded_tilt_deg as f32,
            floor_tilt_deg: q.floor_tilt_deg as f32,
            yaw_from_rotation_deg: q.yaw_from_rotation_deg as f32,
            yaw_from_positions_deg: q.yaw_from_positions_deg.unwrap_or(0.0) as f32,
            has_yaw_from_positions: u32::from(q.yaw_from_positions_deg.is_some()),
            head_motion_m: q.head_motion_m as f32,
            warnings: warnings_to_raw(&q.warnings),
            level_angle_deg: q.level_angle_deg.unwrap_or(0.0) as f32,
            has_level_check: u32::from(q.level_angle_deg.is_some()),
            level_readings: saturate_u32(q.level_readings),
            levelled_with_gravity: u32::from(q.levelled_with_gravity),
            reserved: 0,
            has_std_errors: u32::from(
                q.position_std_error_mm.is_some() && q.yaw_std_error_deg.is_some(),
            ),
            yaw_ci95_deg: nan_if_none(q.yaw_ci95_deg),
            position_ci95_mm: nan_if_none(q.position_ci95_mm),
            yaw_dof: nan_if_none(q.yaw_dof),
            position_dof: nan_if_none(q.position_dof),
            reserved2: 0,
        }
    }
}

/// A number that may not exist, as the ABI carries it: NaN for none.
fn nan_if_none(v: Option<f64>) -> f32 {
    v.map_or(f32::NAN, |v| v as f32)
}

pub(crate) fn warnings_to_raw(w: &QualityWarnings) -> VrpWarnings {
    let mut flags = 0;
    if w.large_tilt_discarded {
        flags |= VRP_WARNING_LARGE_TILT_DISCARDED;
    }
    if w.precision_not_reached {
        flags |= VRP_WARNING_PRECISION_NOT_REACHED;
    }
    if w.many_outliers {
        flags |= VRP_WARNING_MANY_OUTLIERS;
    }
    if w.table_marker_tilted {
        flags |= VRP_WARNING_TABLE_MARKER_TILTED;
    }
    if w.levelling_not_applied {
        flags |= VRP_WARNING_LEVELLING_NOT_APPLIED;
    }
    if w.rotation_yaw_discarded {
        flags |= VRP_WARNING_ROTATION_YAW_DISCARDED;
    }
    flags
}

impl VrpSessionSettings {
    pub(crate) fn from_core(c: &CalibrationConfig) -> VrpSessionSettings {
        let (g, v) = (&c.gates, &c.convergence);
        VrpSessionSettings {
            max_reprojection_error_px: g.max_reprojection_error_px,
            min_marker_width_px: g.min_marker_width_px,
            max_head_speed_m_s: g.max_head_speed_m_s,
            max_head_angular_speed_deg_s: g.max_head_angular_speed_deg_s,
            target_position_std_error_mm: v.target_position_std_error_mm,
            target_yaw_std_error_deg: v.target_yaw_std_error_deg,
            timeout_us: v.timeout_us,
            camera_latency_us: c.camera_latency_us,
            min_samples: saturate_u32(v.min_samples),
            reject_ambiguous: u32::from(g.reject_ambiguous),
            level_with_gravity: u32::from(c.level_with_gravity),
            reserved: 0,
        }
    }

    /// Checks and converts onto `base` (whose markers, poses, method and
    /// sample count are kept); the core's `validate` runs afterwards.
    pub(crate) fn to_core(self, base: &CalibrationConfig) -> Result<CalibrationConfig, FfiError> {
        for (name, v) in [
            ("max_reprojection_error_px", self.max_reprojection_error_px),
            ("min_marker_width_px", self.min_marker_width_px),
            ("max_head_speed_m_s", self.max_head_speed_m_s),
            (
                "max_head_angular_speed_deg_s",
                self.max_head_angular_speed_deg_s,
            ),
            (
                "target_position_std_error_mm",
                self.target_position_std_error_mm,
            ),
            ("target_yaw_std_error_deg", self.target_yaw_std_error_deg),
        ] {
            check_finite(&format!("settings.{name}"), &[v])?;
        }
        let flag = |name: &str, v: u32| match v {
            0 => Ok(false),
            1 => Ok(true),
            other => Err(FfiError::new(
                VrpStatus::InvalidArgument,
                format!("settings.{name} {other} is not 0 or 1"),
            )),
        };
        if self.reserved != 0 {
            return Err(FfiError::new(
                VrpStatus::InvalidArgument,
                format!("settings.reserved is {}, must be 0", self.reserved),
            ));
        }
        let reject_ambiguous = flag("reject_ambiguous", self.reject_ambiguous)?;
        let level_with_gravity = flag("level_with_gravity", self.level_with_gravity)?;
        Ok(CalibrationConfig {
            gates: Gates {
                max_reprojection_error_px: self.max_reprojection_error_px,
                min_marker_width_px: self.min_marker_width_px,
                reject_ambiguous,
                max_head_speed_m_s: self.max_head_speed_m_s,
                max_head_angular_speed_deg_s: self.max_head_angular_speed_deg_s,
            },
            convergence: Convergence {
                target_position_std_error_mm: self.target_position_std_error_mm,
                target_yaw_std_error_deg: self.target_yaw_std_error_deg,
                min_samples: self.min_samples as usize,
                timeout_us: self.timeout_us,
            },
            camera_latency_us: self.camera_latency_us,
            level_with_gravity,
            ..base.clone()
        })
    }
}

impl VrpAccelSample {
    /// Checks and converts; the message names the reading.
    pub(crate) fn to_core(self, index: usize) -> Result<crate::calibration::AccelSample, FfiError> {
        check_finite(&format!("readings[{index}]"), &[self.x, self.y, self.z])?;
        Ok(crate::calibration::AccelSample {
            timestamp_us: self.timestamp_us,
            camera_cv: Vector3::new(self.x, self.y, self.z),
        })
    }
}

impl VrpFailureReason {
    pub(crate) fn from_core(r: Option<FailureReason>) -> VrpFailureReason {
        match r {
            None => VrpFailureReason::None,
            Some(FailureReason::MarkersNotSeen) => VrpFailureReason::MarkersNotSeen,
            Some(FailureReason::HeadMoving) => VrpFailureReason::HeadMoving,
            Some(FailureReason::SpreadTooLarge) => VrpFailureReason::SpreadTooLarge,
            Some(FailureReason::Timeout) => VrpFailureReason::Timeout,
            Some(FailureReason::Degenerate) => VrpFailureReason::Degenerate,
        }
    }
}

impl VrpStatusDetails {
    pub(crate) fn from_core(s: &SessionStatus) -> VrpStatusDetails {
        let r: &RejectionCounts = &s.rejected;
        let (has, position, yaw) = match (s.position_std_error_mm, s.yaw_std_error_deg) {
            (Some(p), Some(y)) => (1, p as f32, y as f32),
            _ => (0, f32::NAN, f32::NAN),
        };
        VrpStatusDetails {
            rejected: VrpRejectionCounts {
                table_marker_not_seen: r.table_marker_not_seen,
                head_marker_not_seen: r.head_marker_not_seen,
                duplicate_id: r.duplicate_id,
                // The core counts this case apart from the gates.
                no_vr_pose: s.samples_without_vr_pose,
                reprojection_error: r.reprojection_error,
                marker_too_small: r.marker_too_small,
                ambiguous: r.ambiguous,
                head_moving: r.head_moving,
                marker_not_refined: r.marker_not_refined,
            },
            position_std_error_mm: position,
            yaw_std_error_deg: yaw,
            has_std_errors: has,
            failure_reason: VrpFailureReason::from_core(s.failure_reason),
            hint: match s.hint {
                None => VrpHint::None,
                Some(Hint::ShowMarkers) => VrpHint::ShowMarkers,
                Some(Hint::HoldStill) => VrpHint::HoldStill,
                Some(Hint::StepTowardsCamera) => VrpHint::StepTowardsCamera,
            },
            reserved: 0,
            finish_reason: match s.finish_reason {
                None => VrpFinishReason::None,
                Some(FinishReason::SampleLimit) => VrpFinishReason::SampleLimit,
                Some(FinishReason::EndedWithRecording) => VrpFinishReason::EndedWithRecording,
            },
            yaw_ci95_deg: if has == 1 {
                nan_if_none(s.yaw_ci95_deg)
            } else {
                f32::NAN
            },
            position_ci95_mm: if has == 1 {
                nan_if_none(s.position_ci95_mm)
            } else {
                f32::NAN
            },
            reserved2: 0,
        }
    }
}

pub(crate) fn pixel_format_from_raw(raw: VrpPixelFormat) -> Result<PixelFormat, FfiError> {
    match raw {
        VRP_PIXEL_FORMAT_GRAY8 => Ok(PixelFormat::Gray8),
        VRP_PIXEL_FORMAT_RGB24 => Ok(PixelFormat::Rgb24),
        VRP_PIXEL_FORMAT_RGBA32 => Ok(PixelFormat::Rgba32),
        VRP_PIXEL_FORMAT_BGRA32 => Ok(PixelFormat::Bgra32),
        other => Err(FfiError::new(
            VrpStatus::InvalidArgument,
            format!(
                "format {other} is not one of VRP_PIXEL_FORMAT_GRAY8 (1), RGB24 (2), RGBA32 (3), BGRA32 (4)"
            ),
        )),
    }
}

pub(crate) fn dictionary_from_raw(raw: VrpDictionary) -> Result<Dictionary, FfiError> {
    // Dictionary::ALL is in OpenCV's enum order, which is the VRP_DICTIONARY_* order.
    usize::try_from(raw)
        .ok()
        .and_then(|i| Dictionary::ALL.get(i).copied())
        .ok_or_else(|| {
            FfiError::new(
                VrpStatus::InvalidArgument,
                format!(
                    "camera.dictionary {raw} is not a VRP_DICTIONARY_* value (0 to {})",
                    Dictionary::ALL.len() - 1
                ),
            )
        })
}

impl VrpCameraConfig {
    /// Checks and converts; the message names the field (`camera.fx`, ...).
    pub(crate) fn to_core(self) -> Result<(Dictionary, CameraIntrinsics), FfiError> {
        let dictionary = dictionary_from_raw(self.dictionary)?;
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > VRP_MAX_FRAME_SIDE {
                return Err(FfiError::new(
                    VrpStatus::InvalidArgument,
                    format!("camera.{name} {v} is not between 1 and {VRP_MAX_FRAME_SIDE}"),
                ));
            }
        }
        let numbers = [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
        ];
        for (name, v) in numbers {
            check_finite(&format!("camera.{name}"), &[v])?;
        }
        check_finite("camera.distortion", &self.distortion)?;
        let intrinsics = CameraIntrinsics {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            distortion: self.distortion,
        };
        intrinsics.validate().map_err(|m| {
            FfiError::new(VrpStatus::InvalidArgument, format!("{m} (camera config)"))
        })?;
        Ok((dictionary, intrinsics))
    }
}

impl VrpDetection {
    pub(crate) fn from_core(m: &SeenMarker) -> VrpDetection {
        let corners_px = m.detection.corners_px.map(|c| VrpPoint2 { x: c.x, y: c.y });
        let identity = VrpPose {
            position: VrpVec3::default(),
            rotation: VrpQuat {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        };
        let (pose, error, alternative, ambiguous) = match &m.pose {
            Some(p) => (
                VrpPose::from_core(&p.camera_from_marker),
                p.reprojection_error_px as f32,
                p.alternative_reprojection_error_px as f32,
                u32::from(p.ambiguous),
            ),
            None => (identity, 0.0, 0.0, 0),
        };
        VrpDetection {
            id: m.detection.id,
            has_pose: u32::from(m.pose.is_some()),
            corners_px,
            camera_from_marker: pose,
            reprojection_error_px: error,
            alternative_reprojection_error_px: alternative,
            ambiguous,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::unity_to_opencv;
    use nalgebra::UnitQuaternion;

    fn pose(p: [f32; 3], q: [f32; 4]) -> VrpPose {
        VrpPose {
            position: VrpVec3 {
                x: p[0],
                y: p[1],
                z: p[2],
            },
            rotation: VrpQuat {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        }
    }

    #[test]
    fn every_rejection_reason_reaches_the_abi_counts() {
        use crate::calibration::{CalibrationConfig, CalibrationSession, Rejection};
        let mut session = CalibrationSession::new(CalibrationConfig::default());
        session.begin().unwrap();
        for (i, reason) in [
            Rejection::MarkerNotRefined,
            Rejection::MarkerNotRefined,
            Rejection::DuplicateId,
            Rejection::HeadMarkerNotSeen,
        ]
        .into_iter()
        .enumerate()
        {
            session.reject_frame(i as i64 * 33_000, reason);
        }
        let d = VrpStatusDetails::from_core(&session.status());
        assert_eq!(d.rejected.marker_not_refined, 2);
        assert_eq!(d.rejected.duplicate_id, 1);
        assert_eq!(d.rejected.head_marker_not_seen, 1);
    }

    #[test]
    fn pose_checks_classify_bad_input() {
        let e = pose([f32::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
            .to_core("p")
            .unwrap_err();
        assert_eq!(e.status, VrpStatus::NotFinite);
        let e = pose([0.0; 3], [0.0, 0.0, 0.0, f32::INFINITY])
            .to_core("p")
            .unwrap_err();
        assert_eq!(e.status, VrpStatus::NotFinite);
        let e = pose([0.0; 3], [0.0, 0.0, 0.0, 1.01])
            .to_core("p")
            .unwrap_err();
        assert_eq!(e.status, VrpStatus::NotUnitQuaternion);
        assert!(e.message.contains("p.rotation"), "{}", e.message);
        // Within tolerance: accepted and renormalised.
        let p = pose([1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0005])
            .to_core("p")
            .unwrap();
        assert!((p.rotation.quaternion().norm() - 1.0).abs() < 1e-12);
        assert_eq!(p.position_array(), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn opencv_pose_matches_the_core_conversion() {
        let truth = Pose::new(
            UnitQuaternion::from_euler_angles(0.3, -0.8, 0.2),
            Vector3::new(0.2, -0.1, 1.9),
        );
        let (r_cv, t_cv) = unity_to_opencv(&truth);
        let rvec = Rotation3::from_matrix(&r_cv).scaled_axis();
        let cv = VrpCvPose {
            rvec: [rvec.x, rvec.y, rvec.z],
            tvec: [t_cv.x, t_cv.y, t_cv.z],
        };
        let back = cv.to_core("cv").unwrap();
        assert!(back.angle_to(&truth) < 1e-12);
        assert!((back.translation - truth.translation).norm() < 1e-12);
        let bad = VrpCvPose {
            rvec: [0.0, f64::NAN, 0.0],
            ..cv
        };
        assert_eq!(bad.to_core("cv").unwrap_err().status, VrpStatus::NotFinite);
    }

    #[test]
    fn config_roundtrips_and_rejects_unknown_method() {
        let core = CalibrationConfig::default();
        let c = VrpConfig::from_core(&core);
        let back = c.to_core(&core).unwrap();
        assert_eq!(back.table_marker.id, core.table_marker.id);
        assert!((back.head_marker.size_m - core.head_marker.size_m).abs() < 1e-7);
        assert_eq!(back.sample_count, core.sample_count);
        assert_eq!(back.method, core.method);
        assert!(
            back.center_eye_from_head_marker
                .angle_to(&core.center_eye_from_head_marker)
                < 1e-6
        );
        let e = VrpConfig { method: 7, ..c }.to_core(&core).unwrap_err();
        assert_eq!(e.status, VrpStatus::InvalidArgument);
    }
}
