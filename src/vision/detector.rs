//! Marker detection: OpenCV ArUco finds and decodes the markers, then the
//! chosen corner refinement places the corners.

use super::refine::{check_image, refine_corners_edge};
use super::{Dictionary, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::Vector2;
use opencv::aruco;
use opencv::core::{Mat, Point2f, Ptr, Vector};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// How the corners of a detected marker are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CornerRefinement {
    /// Ours: lines fitted to sub-pixel edge points of the outer black square,
    /// intersected (no measurable bias, see [`super::refine_corners_edge`]).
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

    fn opencv_method(self) -> i32 {
        match self {
            // Ours starts from OpenCV's unrefined corners.
            CornerRefinement::Edge | CornerRefinement::OpenCvNone => aruco::CORNER_REFINE_NONE,
            CornerRefinement::OpenCvSubpix => aruco::CORNER_REFINE_SUBPIX,
            CornerRefinement::OpenCvContour => aruco::CORNER_REFINE_CONTOUR,
            CornerRefinement::OpenCvAprilTag => aruco::CORNER_REFINE_APRILTAG,
        }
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
}

/// A reusable detector: owns the OpenCV dictionary, parameters and output
/// buffers, so detecting a frame allocates little.
pub struct Detector {
    dictionary: Dictionary,
    refinement: CornerRefinement,
    intrinsics: Option<CameraIntrinsics>,
    cv_dictionary: Ptr<aruco::Dictionary>,
    cv_params: Ptr<aruco::DetectorParameters>,
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    rejected: Vector<Vector<Point2f>>,
}

// Compile-time check: a detector may move to a worker thread.
const _: fn() = || {
    fn is_send<T: Send>() {}
    is_send::<Detector>();
};

impl Detector {
    /// A detector for `dictionary` with our edge refinement.
    pub fn new(dictionary: Dictionary) -> Result<Self, VisionError> {
        Self::with_refinement(dictionary, CornerRefinement::default())
    }

    pub fn with_refinement(
        dictionary: Dictionary,
        refinement: CornerRefinement,
    ) -> Result<Self, VisionError> {
        let cv_dictionary = dictionary.opencv()?;
        let cv_params = aruco::DetectorParameters::create()
            .map_err(|e| VisionError::opencv("DetectorParameters::create", e))?;
        let mut detector = Detector {
            dictionary,
            refinement,
            intrinsics: None,
            cv_dictionary,
            cv_params,
            corners: Vector::new(),
            ids: Vector::new(),
            rejected: Vector::new(),
        };
        detector.set_refinement(refinement);
        Ok(detector)
    }

    pub fn dictionary(&self) -> Dictionary {
        self.dictionary
    }

    pub fn refinement(&self) -> CornerRefinement {
        self.refinement
    }

    pub fn set_refinement(&mut self, refinement: CornerRefinement) {
        self.refinement = refinement;
        self.cv_params
            .set_corner_refinement_method(refinement.opencv_method());
    }

    /// The camera model; with distortion, the edge refinement fits the sides
    /// in undistorted coordinates (they are straight only there).
    pub fn set_intrinsics(&mut self, intrinsics: Option<CameraIntrinsics>) {
        self.intrinsics = intrinsics;
    }

    /// OpenCV's detector parameters, for tuning (thresholds, minimum size, …).
    /// The corner refinement method is managed by [`Self::set_refinement`].
    pub fn opencv_parameters_mut(&mut self) -> &mut Ptr<aruco::DetectorParameters> {
        &mut self.cv_params
    }

    /// Finds and decodes the markers of the dictionary in `image`.
    ///
    /// With [`CornerRefinement::Edge`], a marker whose sides cannot be measured
    /// (mostly occluded, cut by the image border) is left out rather than
    /// returned with biased corners.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<MarkerDetection>, VisionError> {
        check_image(image)?;
        let (w, h) = (image.width, image.height);
        if w > i32::MAX as u32 || h > i32::MAX as u32 {
            return Err(VisionError::InvalidInput(format!(
                "image {w}x{h} is too large"
            )));
        }
        // Borrows the pixels: no copy.
        let mat = Mat::new_rows_cols_with_data::<u8>(h as i32, w as i32, &image.pixels)
            .map_err(|e| VisionError::opencv("Mat::new_rows_cols_with_data", e))?;
        aruco::detect_markers(
            &mat,
            &self.cv_dictionary,
            &mut self.corners,
            &mut self.ids,
            &self.cv_params,
            &mut self.rejected,
        )
        .map_err(|e| VisionError::opencv("aruco::detect_markers", e))?;

        let mut out = Vec::with_capacity(self.ids.len());
        for (id, quad) in self.ids.iter().zip(self.corners.iter()) {
            if quad.len() != 4 {
                continue;
            }
            let mut corners_px = [Vector2::zeros(); 4];
            for (c, p) in corners_px.iter_mut().zip(quad.iter()) {
                *c = Vector2::new(p.x as f64, p.y as f64);
            }
            if self.refinement == CornerRefinement::Edge {
                match refine_corners_edge(
                    image,
                    &corners_px,
                    self.dictionary.cells(),
                    self.intrinsics.as_ref(),
                ) {
                    Ok(refined) => corners_px = refined,
                    Err(_) => continue,
                }
            }
            out.push(MarkerDetection { id, corners_px });
        }
        Ok(out)
    }
}
