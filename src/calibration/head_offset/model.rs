//! What the head-offset procedure takes and gives: the head marker's views
//! (corners and planar poses), the VR head track, the options, the result and
//! its errors.

use crate::geometry::{CameraIntrinsics, Pose};
use nalgebra::Vector2;
use serde::Serialize;
use std::fmt;

/// One camera frame in which the head marker was seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadMarkerView {
    /// The frame's timestamp as stamped (capture time + the unknown latency).
    pub timestamp_us: i64,
    /// The marker's corners, OpenCV order (top-left, top-right, bottom-right,
    /// bottom-left) and pixel convention: the data the refinement fits.
    pub corners_px: [Vector2<f64>; 4],
    /// The planar pose (Unity convention) and, when the detector found one,
    /// the other planar solution; they only seed the closed-form start.
    pub camera_from_head_marker: Pose,
    pub alternative: Option<Pose>,
}

/// `rig_from_center_eye` at one instant of the VR clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    pub timestamp_us: i64,
    pub rig_from_center_eye: Pose,
}

/// Tuning of the estimator; the defaults suit a head turning and nodding for a few seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadOffsetOptions {
    pub intrinsics: CameraIntrinsics,
    /// Edge of the head marker's black square, metres.
    pub marker_size_m: f64,
    /// Range of camera latencies searched (µs): a frame stamped `t` was captured at `t − latency`.
    pub latency_min_us: i64,
    pub latency_max_us: i64,
    /// Fewest usable views.
    pub min_views: usize,
    /// Least RMS rotation about the head's second principal axis (deg): below
    /// it the motion is about one axis only and the offset along it is unobservable.
    pub min_second_axis_rms_deg: f64,
    /// Least RMS rotation about the first principal axis (deg).
    pub min_first_axis_rms_deg: f64,
    /// A view whose RMS corner residual exceeds this many times the median is an outlier.
    pub outlier_factor: f64,
    /// ... and never below this (px): exact synthetic corners have a tiny median.
    pub outlier_floor_px: f64,
}

impl HeadOffsetOptions {
    pub fn new(intrinsics: CameraIntrinsics, marker_size_m: f64) -> Self {
        HeadOffsetOptions {
            intrinsics,
            marker_size_m,
            latency_min_us: 0,
            latency_max_us: 300_000,
            min_views: 30,
            min_second_axis_rms_deg: 3.0,
            min_first_axis_rms_deg: 3.0,
            outlier_factor: 4.0,
            outlier_floor_px: 0.3,
        }
    }
}

/// How much the head rotated, about its own principal axes (centre-eye frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionCoverage {
    /// Peak-to-peak rotation about the head's +Y (turning) and +X (nodding), degrees.
    pub turn_range_deg: f64,
    pub nod_range_deg: f64,
    /// RMS rotation about the first and the second principal axis, degrees:
    /// the second is what makes the offset observable.
    pub first_axis_rms_deg: f64,
    pub second_axis_rms_deg: f64,
    /// 0–1: how far the motion is towards what the options need (both axes).
    pub fraction: f64,
}

/// Frames not used, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct HeadOffsetRejections {
    /// The frame's capture time is outside the VR poses' span (or in a gap).
    pub no_vr_pose: usize,
    /// Corner residual far beyond the others' (a wrong corner, a fast blur).
    pub outlier: usize,
    /// Corners that do not project (marker behind the camera under the model).
    pub degenerate: usize,
}

impl HeadOffsetRejections {
    pub fn total(&self) -> usize {
        self.no_vr_pose + self.outlier + self.degenerate
    }
}

/// The measured mounting and latency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HeadOffsetResult {
    /// The head marker's pose under the centre eye (Unity convention, metres):
    /// the config's `center_eye_from_head_marker`.
    pub center_eye_from_head_marker: Pose,
    /// The camera's pose in the tracking space (a by-product).
    pub camera_from_rig: Pose,
    /// The camera's latency against the VR clock (µs): the config's `camera_latency_us`.
    pub camera_latency_us: i64,
    /// Standard errors: position per centre-eye axis (mm), rotation about each
    /// centre-eye axis (deg), latency (µs); from `σ² (JᵀJ)⁻¹` with σ from the residuals.
    pub position_std_error_mm: [f64; 3],
    pub rotation_std_error_deg: [f64; 3],
    pub latency_std_error_us: f64,
    pub samples_used: usize,
    pub samples_rejected: usize,
    pub rejected: HeadOffsetRejections,
    /// Views whose start used the other planar (IPPE) solution, consistent with the motion.
    pub alternatives_chosen: usize,
    /// RMS corner residual, px, and the same on the marker's plane, mm.
    pub residual_rms_px: f64,
    pub residual_rms_mm: f64,
    /// Corner noise estimated from the residuals (px per coordinate).
    pub corner_sigma_px: f64,
    /// Condition number of the column-scaled normal matrix: large when a
    /// direction of the unknowns is barely observed.
    pub condition_number: f64,
    pub motion: MotionCoverage,
}

/// Why no result.
#[derive(Debug, Clone, PartialEq)]
pub enum HeadOffsetError {
    InvalidInput(String),
    NotEnoughViews {
        needed: usize,
        got: usize,
    },
    /// The head did not rotate about two axes; the text names the motion to add.
    MissingMotion(String),
    Degenerate(String),
}

impl fmt::Display for HeadOffsetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeadOffsetError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            HeadOffsetError::NotEnoughViews { needed, got } => write!(
                f,
                "not enough frames with the head marker and a VR pose: {got} of at least {needed} \
                 (was the head marker in view while the VR poses were fed?)"
            ),
            HeadOffsetError::MissingMotion(m) => f.write_str(m),
            HeadOffsetError::Degenerate(m) => write!(f, "the head offset is not determined: {m}"),
        }
    }
}

impl std::error::Error for HeadOffsetError {}
