//! Marker detection (OpenCV ArUco), our bias-free sub-pixel corner refinement,
//! and marker pose (IPPE square), DESIGN §1 and §6.
//!
//! Everything here speaks OpenCV's convention internally (pixel (0, 0) is the
//! centre of the top-left pixel, camera +Y down); poses leave this module in
//! Unity convention through [`crate::geometry::opencv_to_unity`] only.

mod apriltag;
mod decode;
mod detector;
mod dictionary;
mod draw;
mod pattern;
mod pose;
mod processor;
mod refine;
mod template;

pub use apriltag::{AprilTagSearch, Region as SearchRegion};
pub use detector::{
    CornerRefinement, Detector, MarkerDetection, SearchCounts, SmallMarkerPass,
    DEFAULT_FULL_SEARCH_INTERVAL, MIN_MARKER_DISTANCE_RATE, REGION_WINDOW_PER_CELL,
    SMALL_MARKER_MIN_PERIMETER_PX,
};
pub use dictionary::{marker_pattern, Dictionary};
pub use draw::{draw_overlay, marker_sheet_png, marker_sheet_svg, RgbImage};
pub use pose::{estimate_pose, MarkerPose, AMBIGUITY_NOISE_FLOOR_PX, AMBIGUITY_RATIO};
pub use processor::{
    shortest_side_px, FrameObservation, FrameProcessor, SeenMarker, TRACKING_MAX_GAP_US,
};
pub use refine::{refine_corners_edge, refine_corners_edge_with_pattern};
pub(crate) use template::phi_cdf_pdf_direct;
pub use template::refine_corners_model;

pub use pattern::MarkerPattern;

use std::fmt;

/// Errors of the vision code; each message names what was wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum VisionError {
    /// The caller's input is unusable (empty image, size 0, bad id, NaN corner, …).
    InvalidInput(String),
    /// The geometry does not determine an answer (collinear corners, marker behind the camera, …).
    Degenerate(String),
    /// An OpenCV call failed; the message names the call.
    OpenCv(String),
}

/// Sets how many threads OpenCV's parallel loops use, process-wide
/// (`cv::setNumThreads`; 1 = on the calling thread only). The plugin's
/// detection worker sets 1 so that detection stays on one core, off the
/// game's threads (issue 7); results do not depend on it.
pub fn set_opencv_threads(threads: i32) -> Result<(), VisionError> {
    opencv::core::set_num_threads(threads).map_err(|e| VisionError::opencv("cv::setNumThreads", e))
}

impl VisionError {
    pub(crate) fn opencv(call: &str, e: opencv::Error) -> Self {
        VisionError::OpenCv(format!("OpenCV {call} failed: {e}"))
    }
}

impl fmt::Display for VisionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VisionError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            VisionError::Degenerate(m) => write!(f, "degenerate geometry: {m}"),
            VisionError::OpenCv(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for VisionError {}

#[cfg(test)]
mod tests;
