//! Geometry core: poses with `a_from_b` naming, the OpenCV↔Unity boundary,
//! the yaw restriction, rotation averaging and yaw-only point alignment.
//!
//! Everything here is f64, Unity convention (left-handed, +Y up), and free of
//! raw pointers and OpenCV. Quaternion algebra is handedness-agnostic: Unity's
//! `Quaternion` uses the same Hamilton product and matrix formula as nalgebra,
//! so a Unity (x, y, z, w) maps one-to-one onto a nalgebra `UnitQuaternion`.

mod align;
mod average;
mod camera_model;
mod convention;
mod ippe;
pub mod level;
mod pnp;
mod pose;
mod restrict;

pub use align::{align_yaw, YawAlignment};
pub(crate) use average::reserve_total;
pub use average::{
    angle_between, mean_markley, mean_position, mean_robust, mean_robust_in, mean_sign_aligned,
    median_in, median_of, AverageScratch, RobustCentre, RobustMean,
};
pub use camera_model::CameraIntrinsics;
pub use convention::{
    cv_to_unity_vector, opencv_to_unity, opencv_to_unity_pose_covariance, unity_to_cv_vector,
    unity_to_opencv,
};
pub use ippe::{homography_of_square, ippe_square, square_corners, PlanarPose};
pub use pnp::{refine_pose_reprojection, reprojection_cost, reprojection_information};
pub use pose::Pose;
pub use restrict::{restrict_y, tilt_of, up_axis_tilt_deg, yaw_of, yaw_rotation};

use std::fmt;

/// Errors of the geometry core: degenerate input is reported, never a NaN.
#[derive(Debug, Clone, PartialEq)]
pub enum GeometryError {
    /// The rotation is (close to) a half turn about a horizontal axis: its yaw is undefined.
    YawUndefined,
    /// An average or fit was asked of an empty set.
    Empty,
    /// A weight is negative, NaN or all weights are zero.
    BadWeights,
    /// The points do not constrain a yaw (all horizontally coincident).
    Degenerate(&'static str),
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GeometryError::YawUndefined => write!(
                f,
                "the rotation is a half turn about a horizontal axis: its yaw is undefined"
            ),
            GeometryError::Empty => write!(f, "no input to average"),
            GeometryError::BadWeights => {
                write!(f, "weights must be finite, non-negative and not all zero")
            }
            GeometryError::Degenerate(what) => write!(f, "degenerate input: {what}"),
        }
    }
}

impl std::error::Error for GeometryError {}
