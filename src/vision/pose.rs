//! Marker pose from its 4 corners: IPPE square (both planar solutions,
//! [`ippe_square`]), each refined by Levenberg–Marquardt
//! ([`refine_pose_reprojection`]), and an ambiguity flag. All on the stack:
//! no OpenCV call, no heap allocation.

use super::VisionError;
use crate::calibration::MarkerPoseNoise;
use crate::geometry::{
    ippe_square, opencv_to_unity, opencv_to_unity_pose_covariance, refine_pose_reprojection,
    reprojection_cost, reprojection_information, square_corners, CameraIntrinsics, Pose,
};
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Two-solution ambiguity test: the pose is flagged ambiguous when
/// `(best + floor) / (alternative + floor) > AMBIGUITY_RATIO`, i.e. when the
/// alternative solution does not reproject at least twice as badly as the
/// best one plus the floor. The floor is the corner noise of our refinement,
/// below which two errors cannot be told apart.
pub const AMBIGUITY_RATIO: f64 = 0.5;
/// See [`AMBIGUITY_RATIO`]; pixels.
pub const AMBIGUITY_NOISE_FLOOR_PX: f64 = 0.1;

/// The pose of one marker seen by the camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerPose {
    /// Unity convention (DESIGN §1): marker +Y to its top edge, +Z into the face.
    pub camera_from_marker: Pose,
    /// RMS distance between the given corners and the reprojected ones, px.
    pub reprojection_error_px: f64,
    /// The same for the other planar solution (the "flipped" pose), px.
    pub alternative_reprojection_error_px: f64,
    /// The other planar solution, when IPPE found a distinct one (Unity convention).
    pub alternative_camera_from_marker: Option<Pose>,
    /// The two solutions explain the corners about equally well: the pose may flip.
    pub ambiguous: bool,
    /// Edge length of the black square used, metres.
    pub size_m: f64,
    /// The noise of `camera_from_marker` and of the alternative (Unity
    /// convention): `(JᵀJ)⁻¹` of the refinement and its residuals.
    #[serde(skip)]
    pub noise: Option<MarkerPoseNoise>,
    #[serde(skip)]
    pub alternative_noise: Option<MarkerPoseNoise>,
}

impl MarkerPose {
    /// The pose with the corner error its view repeats in every frame
    /// ([`crate::calibration::uncertainty::repeated_corner_sigma_px`]) set in
    /// its noise models, for a marker whose cells are `cell_px` wide in the
    /// image with edges of that sharpness (`MarkerDetection::edge_sharpness`);
    /// corners of the model fit (`MarkerDetection::model_refined`) repeat
    /// [`crate::calibration::uncertainty::MODEL_REPEATED_CORNER_SIGMA_PX`].
    pub fn with_repeated_error(
        mut self,
        cell_px: f64,
        edge_sharpness: f64,
        model_refined: bool,
    ) -> Self {
        use crate::calibration::uncertainty::{
            repeated_corner_sigma_px, MODEL_REPEATED_CORNER_SIGMA_PX,
        };
        let sigma = if model_refined {
            MODEL_REPEATED_CORNER_SIGMA_PX
        } else {
            repeated_corner_sigma_px(cell_px, edge_sharpness)
        };
        for n in [&mut self.noise, &mut self.alternative_noise]
            .into_iter()
            .flatten()
        {
            n.repeated_sigma_px = sigma;
        }
        self
    }
}

/// The noise of a refined pose `(r, t)` (OpenCV) as the calibration's error
/// model wants it: covariance per px² in the Unity convention, converted at
/// the one conversion point (`geometry::convention`).
fn pose_noise(
    object: &[Vector3<f64>; 4],
    corners_px: &[Vector2<f64>; 4],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    intrinsics: &CameraIntrinsics,
) -> Option<MarkerPoseNoise> {
    let covariance_cv = reprojection_information(object, r, t, intrinsics)?.try_inverse()?;
    let covariance = opencv_to_unity_pose_covariance(&covariance_cv);
    let mut residuals_px = [0.0; 8];
    for k in 0..4 {
        let d = corners_px[k] - intrinsics.project_cv(&(r * object[k] + t))?;
        residuals_px[2 * k] = d.x;
        residuals_px[2 * k + 1] = d.y;
    }
    covariance
        .iter()
        .chain(&residuals_px)
        .all(|v| v.is_finite())
        .then_some(MarkerPoseNoise {
            covariance_per_px2: covariance,
            residual_sum_sq_px2: residuals_px.iter().map(|r| r * r).sum(),
            residual_dof: 2.0,
            residuals_px,
            // The caller knows the marker's cells (MarkerPose::with_cells).
            repeated_sigma_px: 0.0,
        })
}

/// Estimates `camera_from_marker` from corners in OpenCV order and pixel
/// convention (as [`super::MarkerDetection::corners_px`]) and the edge length
/// of the black square.
pub fn estimate_pose(
    corners_px: &[Vector2<f64>; 4],
    size_m: f64,
    intrinsics: &CameraIntrinsics,
) -> Result<MarkerPose, VisionError> {
    if !(size_m.is_finite() && size_m > 0.0) {
        return Err(VisionError::InvalidInput(format!(
            "marker size {size_m} m must be a positive number"
        )));
    }
    intrinsics
        .validate()
        .map_err(|e| VisionError::InvalidInput(format!("camera intrinsics: {e}")))?;
    if corners_px
        .iter()
        .any(|c| !(c.x.is_finite() && c.y.is_finite()))
    {
        return Err(VisionError::InvalidInput(
            "marker corner is NaN or infinite".into(),
        ));
    }
    // A square seen from the front is a convex quad; twice its signed area
    // also tells that the corners are not collinear.
    let area2: f64 = (0..4)
        .map(|k| {
            let (a, b) = (corners_px[k], corners_px[(k + 1) % 4]);
            a.x * b.y - a.y * b.x
        })
        .sum();
    if area2.abs() < 1.0 {
        return Err(VisionError::Degenerate(format!(
            "marker corners enclose {:.2} px²: collinear or coincident",
            area2.abs() / 2.0
        )));
    }

    let object = square_corners(size_m);
    // IPPE works on undistorted normalised coordinates; the refinement
    // below on the pixels, through the full camera model.
    let normalized = corners_px.map(|c| intrinsics.unproject_cv(&c).xy());
    let planar = ippe_square(&normalized, size_m)
        .ok_or_else(|| VisionError::Degenerate("IPPE found no pose for these corners".into()))?;

    let mut solutions = [(Matrix3::zeros(), Vector3::zeros(), f64::INFINITY); 2];
    let mut found = 0;
    for p in &planar {
        let (r, t) =
            refine_pose_reprojection(&object, corners_px, p.rotation, p.translation, intrinsics);
        // RMS over the 4 corners; ∞ when a corner falls behind the camera.
        let err = reprojection_cost(&object, corners_px, &r, &t, intrinsics)
            .map_or(f64::INFINITY, |sum| (sum / 4.0).sqrt());
        if err.is_finite() && r.iter().all(|v| v.is_finite()) {
            solutions[found] = (r, t, err);
            found += 1;
        }
    }
    // Best first; equal errors keep IPPE's order.
    if found == 2 && solutions[1].2.total_cmp(&solutions[0].2).is_lt() {
        solutions.swap(0, 1);
    }
    let solutions = &solutions[..found];
    let (r, t, best) = *solutions.first().ok_or_else(|| {
        VisionError::Degenerate("no pose solution puts the marker in front of the camera".into())
    })?;
    if t.z.is_nan() || t.z <= 0.0 {
        return Err(VisionError::Degenerate(
            "pose puts the marker behind the camera".into(),
        ));
    }
    // A second solution that collapsed onto the first is no alternative; then
    // IPPE's own second solution error is not available either, so report ∞.
    let second = solutions
        .get(1)
        .filter(|s| (s.1 - t).norm() > 1e-9 || (s.0 - r).norm() > 1e-9);
    let alternative = second.map(|s| s.2).unwrap_or(f64::INFINITY);
    let ambiguous = (best + AMBIGUITY_NOISE_FLOOR_PX) / (alternative + AMBIGUITY_NOISE_FLOOR_PX)
        > AMBIGUITY_RATIO;
    Ok(MarkerPose {
        camera_from_marker: opencv_to_unity(&r, &t),
        reprojection_error_px: best,
        alternative_reprojection_error_px: alternative,
        alternative_camera_from_marker: second.map(|s| opencv_to_unity(&s.0, &s.1)),
        ambiguous,
        size_m,
        noise: pose_noise(&object, corners_px, &r, &t, intrinsics),
        alternative_noise: second
            .and_then(|s| pose_noise(&object, corners_px, &s.0, &s.1, intrinsics)),
    })
}
