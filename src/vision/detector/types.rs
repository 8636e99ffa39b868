//! What a detection is: the corner refinement chosen and one decoded marker.

use nalgebra::Vector2;
use opencv::objdetect::CornerRefineMethod;
use serde::{Deserialize, Serialize};

/// How the corners of a detected marker are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CornerRefinement {
    /// Ours: lines fitted to sub-pixel edge points of the outer black square,
    /// intersected (no measurable bias, see [`crate::vision::refine_corners_edge`]).
    #[default]
    Edge,
    /// OpenCV `CORNER_REFINE_NONE` (for comparison).
    OpenCvNone,
    /// OpenCV `CORNER_REFINE_SUBPIX` (for comparison).
    OpenCvSubpix,
    /// OpenCV `CORNER_REFINE_CONTOUR` (for comparison).
    OpenCvContour,
    /// OpenCV `CORNER_REFINE_APRILTAG` (for comparison).
    OpenCvAprilTag,
}

impl CornerRefinement {
    pub const ALL: [CornerRefinement; 5] = [
        CornerRefinement::Edge,
        CornerRefinement::OpenCvNone,
        CornerRefinement::OpenCvSubpix,
        CornerRefinement::OpenCvContour,
        CornerRefinement::OpenCvAprilTag,
    ];

    pub fn name(self) -> &'static str {
        match self {
            CornerRefinement::Edge => "edge",
            CornerRefinement::OpenCvNone => "opencv-none",
            CornerRefinement::OpenCvSubpix => "opencv-subpix",
            CornerRefinement::OpenCvContour => "opencv-contour",
            CornerRefinement::OpenCvAprilTag => "opencv-apriltag",
        }
    }

    pub(super) fn opencv_method(self) -> i32 {
        (match self {
            // Ours starts from OpenCV's unrefined corners.
            CornerRefinement::Edge | CornerRefinement::OpenCvNone => {
                CornerRefineMethod::CORNER_REFINE_NONE
            }
            CornerRefinement::OpenCvSubpix => CornerRefineMethod::CORNER_REFINE_SUBPIX,
            CornerRefinement::OpenCvContour => CornerRefineMethod::CORNER_REFINE_CONTOUR,
            CornerRefinement::OpenCvAprilTag => CornerRefineMethod::CORNER_REFINE_APRILTAG,
        }) as i32
    }
}

impl std::str::FromStr for CornerRefinement {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        CornerRefinement::ALL
            .iter()
            .copied()
            .find(|r| r.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| {
                let valid: Vec<&str> = CornerRefinement::ALL.iter().map(|r| r.name()).collect();
                format!(
                    "unknown corner refinement \"{s}\"; valid: {}",
                    valid.join(", ")
                )
            })
    }
}

/// One decoded marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDetection {
    pub id: i32,
    /// The outer black square's corners in OpenCV order — top-left, top-right,
    /// bottom-right, bottom-left *as printed* — and OpenCV pixel convention
    /// (pixel (0, 0) is the centre of the top-left pixel).
    pub corners_px: [Vector2<f64>; 4],
    /// Whether the corners are our edge refinement's. `false` with
    /// [`CornerRefinement::Edge`] means its sides could not be measured
    /// (a side partly hidden or cut by the image border): the corners are
    /// the decoder's, about a pixel off, and no pose should rest on them.
    pub edge_refined: bool,
    /// How sharp the refined edges are (see `refine::Refined::sharpness`);
    /// NaN when the corners are not the edge refinement's.
    pub edge_sharpness: f64,
    /// Whether the corners are the model fit's (small markers, after the
    /// edge refinement: [`super::Detector::set_model_refinement`]); they
    /// repeat far less error from view to view than the edge fit's.
    pub model_refined: bool,
}
