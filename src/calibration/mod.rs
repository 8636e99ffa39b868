//! Calibration from marker poses (DESIGN §2, §5): samples, the two methods
//! (`world-yaw`, the default, and the seed paper's literal `paper` formula),
//! `full` for diagnostics, and the session that collects samples.
//!
//! Pure Rust: no raw pointers, no OpenCV.

mod ambiguity;
pub mod change;
mod config;
mod gating;
pub mod head_offset;
pub mod level;
mod method;
pub mod persist;
pub mod robust;
mod sample;
mod session;
pub mod uncertainty;
pub mod watch;
mod watch_pairing;
mod watch_types;

pub use ambiguity::resolve_ambiguities;
pub use config::{
    CalibrationConfig, Convergence, Gates, MarkerSpec, Method, MAX_FRAME_SIDE_PX,
    MAX_HEAD_ANGULAR_SPEED_DEG_S, MAX_HEAD_SPEED_M_S, MAX_POSITION_M, MAX_REPROJECTION_ERROR_PX,
    MAX_SAMPLE_COUNT, MAX_TIMEOUT_US,
};
pub use gating::{Rejection, RejectionCounts};
pub use level::{
    AccelSample, GravityAccumulator, LevelFailure, LevelReport, LevelScratch, LevelSummary,
    LEVEL_WARNING_DEG,
};
pub use method::{
    calibrate, CalibrationResult, CalibrationScratch, Quality, QualityWarnings,
    MIN_SAMPLES_FOR_STD_ERROR, MIN_SAMPLES_FOR_STD_ERROR_WITHOUT_MODEL, MODEL_PRIOR_DOF,
    TILT_WARNING_DEG,
};
pub use persist::{
    check_regular_file, read_limited, read_text_limited, write_atomic, SavedCalibration,
    MAX_CALIBRATION_FILE_BYTES,
};
pub use sample::{ObservedPose, Sample, SampleDetection};
pub use session::{
    CalibrationSession, FailureReason, FinishReason, Hint, SessionState, SessionStatus, VrPose,
};
pub use uncertainty::{
    head_marker_residual, world_from_real_head_marker_covariance, CornerNoise, HeadMarkerResidual,
    MarkerPoseNoise, PoseCovariance,
};

pub use watch::{
    Detection, DriftKind, DriftWatch, WatchFrame, WatchInput, WatchSettings, WatchSkips,
    WatchState, WatchStatus,
};

use crate::geometry::GeometryError;
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationError {
    /// The configuration is unusable; the text names the field.
    InvalidConfig(String),
    /// A fed value is unusable; the text names it.
    InvalidInput(String),
    /// The operation needs the session not to be collecting.
    Busy,
    /// Fewer usable samples than the method needs.
    NotEnoughSamples { needed: usize, got: usize },
    /// A geometric degeneracy (for example an undefined yaw).
    Geometry(GeometryError),
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalibrationError::InvalidConfig(m) => write!(f, "invalid configuration: {m}"),
            CalibrationError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            CalibrationError::Busy => write!(f, "a calibration is running; cancel it first"),
            CalibrationError::NotEnoughSamples { needed, got } => write!(
                f,
                "not enough usable samples: {got} of at least {needed} (were both markers seen while the VR poses were fed?)"
            ),
            CalibrationError::Geometry(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CalibrationError {}

impl From<GeometryError> for CalibrationError {
    fn from(e: GeometryError) -> Self {
        CalibrationError::Geometry(e)
    }
}
