//! The error model (issue 13): the covariance of each marker pose from its
//! corner noise, carried through the transform tree (DESIGN §2) to the
//! real head marker in the world, to the residual between the real and the
//! virtual head marker under a rig, and (in `method.rs`) to the yaw and the
//! translation of the correction.
//!
//! Pose covariances here are 6×6 over the perturbation `[ω; δt]` of a pose
//! `a_from_b`: `R ← exp([ω]×)·R`, `t ← t + δt`, both vectors in frame `a`
//! (radians, metres). The VR tracking is taken as exact: its jitter is far
//! below the camera's noise (and whatever it adds shows in the spread, which
//! the calibration combines with this model).

use super::{CalibrationConfig, Sample};
use crate::geometry::Pose;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Covariance of a pose `a_from_b`, see the module documentation.
pub type PoseCovariance = Matrix6<f64>;

/// What the detector knows of the noise of one marker pose (Unity convention,
/// camera frame): its covariance per px² of corner noise and the residuals
/// that estimate that noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerPoseNoise {
    /// `(JᵀJ)⁻¹` at the least-squares pose: the covariance of
    /// `camera_from_marker` for i.i.d. corner noise of 1 px per coordinate.
    pub covariance_per_px2: PoseCovariance,
    /// Sum of the squared reprojection residuals of the corners, px².
    pub residual_sum_sq_px2: f64,
    /// Degrees of freedom of that sum: 8 corner coordinates − 6 pose parameters.
    pub residual_dof: f64,
    /// The corners' reprojection residuals (observed − reprojected, px; x, y
    /// per corner, OpenCV order): over frames of an unchanged view, their mean
    /// is the part of the repeated error the pose does not absorb (see
    /// [`CornerNoise::pooled`]). All 0 when unknown.
    pub residuals_px: [f64; 8],
    /// The corner error (px per coordinate) that every frame of an unchanged
    /// view repeats and the residuals cannot show (see
    /// [`repeated_corner_sigma_px`]); 0 when unknown.
    pub repeated_sigma_px: f64,
}

/// The corner error that a view repeats in every frame, px per coordinate,
/// from the marker's cell size in the image `cell_px` (px per cell of the
/// printed grid) and the sharpness of its edges (`vision`'s
/// `MarkerDetection::edge_sharpness`: about 0.97 for a sharp edge, 0.7 for
/// one blurred over a third of a cell). The refinement's error for small cells
/// is not noise: it depends on how the tag's own bit pattern, the quiet zone
/// and its surround blur into the border's edge profiles. The residuals (which
/// the pose fits away) do not show it, and frames of one view do not average it.
///
/// `exp(−1.015 − 0.594·c + 3.823·(1 − s))`, fitted (least squares in the log)
/// to 18 cases of our renderer: still 8 cm head markers, 12 sessions of 5
/// frames each, 640×480 to 1920×1080 (cells of 2.3–5.6 px), blur σ 0.5, 0.9 and
/// 1.3 px, noise σ 2.5; the value is the RMS of each session's mean corner
/// error (`cargo run --release --example head_marker_bias`, docs/accuracy.md).
/// The cases scatter about it by a factor of 1.4 (RMS in the log): a model of
/// the typical repeated error, not a bound. Unknown sharpness counts as 0.75
/// (a blurred image).
pub fn repeated_corner_sigma_px(cell_px: f64, sharpness: f64) -> f64 {
    if !(cell_px.is_finite() && cell_px > 0.0) {
        return 0.0;
    }
    let s = if sharpness.is_finite() {
        sharpness.clamp(0.5, 1.0)
    } else {
        0.75
    };
    (REPEATED_CORNER_LOG_SCALE - REPEATED_CORNER_PER_CELL_PX * cell_px
        + REPEATED_CORNER_PER_BLUR * (1.0 - s))
        .exp()
        .clamp(REPEATED_CORNER_MIN_PX, REPEATED_CORNER_MAX_PX)
}

/// The corner error a view repeats when the corners are the model fit's
/// (`vision`'s `MarkerDetection::model_refined`: small markers, the whole
/// pattern fitted), px per coordinate: the prior that a calibration combines
/// with what it measures of each view ([`NoiseSplit`]). Measured
/// (`cargo run --release --example template_accuracy`): 0.0009–0.0014 px on
/// our renderer with the blur before the pixels' integration (15 cm markers
/// at 2 m, 720p, straight and rolled views, frames' noise floor about 0.001)
/// and with a point-spread function that is not Gaussian (`TA_PSF=mixed`:
/// 0.0013). The value is the one at which the coverage test's yaw and
/// position standard errors cover best (0: 64 / 70 % within 1 SE; 0.0005:
/// 65 / 72 %, 94 / 95 % within 2; 0.001: 71 / 78 %; docs/accuracy.md).
/// Until session 12 it was 0.0085: the renderer then blurred after
/// integrating, a staircase response whose sub-pixel phase a view square to
/// the pixel grid repeats (`synth::view`) — what the earlier measurements
/// (0.003–0.011 px) mostly were. A real camera's optics and demosaicing may
/// repeat more; the measured split then carries what of it the pose does
/// not absorb, and a real camera's sessions should set this value.
pub const MODEL_REPEATED_CORNER_SIGMA_PX: f64 = 0.0005;

/// See [`repeated_corner_sigma_px`].
const REPEATED_CORNER_LOG_SCALE: f64 = -1.015;
const REPEATED_CORNER_PER_CELL_PX: f64 = 0.594;
const REPEATED_CORNER_PER_BLUR: f64 = 3.823;
/// Below 2.3 px cells the detector rarely decodes a tag (none measured): the
/// model stops growing at about what was measured at the smallest cells.
const REPEATED_CORNER_MAX_PX: f64 = 0.3;
/// Large cells: the edge fit of a 15 cm marker at 2 m (blur σ 0.8 px, 9° off
/// its normal, `template_accuracy` with TA_SIZE_M=0.15) repeats about
/// 0.0056 px at 8.1 px cells (1280×720; the formula: 0.0038) and less than
/// the frames' own floor of 0.002 px at 12.9 px (1920×1080; the formula:
/// 0.0002): a floor of 0.001. It was 0.006 until session 12, measured when the
/// renderer blurred after integrating the pixels (`synth::view`).
const REPEATED_CORNER_MIN_PX: f64 = 0.001;

/// Below this the corner noise is not believed (px): exactly reprojecting
/// corners come from synthetic poses, not from a camera. The model fit's
/// corners scatter 0.002–0.007 px from frame to frame on our renderer.
pub const MIN_CORNER_SIGMA_PX: f64 = 0.002;

/// Corner noise of the two markers, pooled over samples (px, per coordinate).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerNoise {
    pub table_sigma_px: f64,
    pub head_sigma_px: f64,
    /// Degrees of freedom of the head marker's estimate (the smaller marker).
    pub dof: f64,
    /// The table marker's corner error split into the part that changes from
    /// frame to frame and the part its view repeats, estimated from its
    /// residuals (the camera and the table do not move during a calibration):
    /// see [`NoiseSplit`]; `None` below [`SPLIT_MIN_SAMPLES`] samples.
    pub table_split_px: Option<NoiseSplit>,
    /// The same for the head marker, over samples whose view changes as the
    /// head moves: its repeated part is the error of a still head's view.
    pub head_split_px: Option<NoiseSplit>,
}

/// A marker's corner error split (px per coordinate) into what changes from
/// frame to frame and what an unchanged view repeats.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSplit {
    pub independent_px: f64,
    pub repeated_px: f64,
}

/// Samples a split needs (the frame-to-frame part has 2 (n − 1) degrees of
/// freedom).
pub const SPLIT_MIN_SAMPLES: usize = 3;

/// Weight, in degrees of freedom, of the detector's prior repeated error
/// (`MarkerPoseNoise::repeated_sigma_px`) against the 2 that the mean
/// residual of one view gives.
const REPEATED_PRIOR_DOF: f64 = 2.0;

impl NoiseSplit {
    /// Of an unchanged view, the residual vectors' scatter about their mean
    /// is the frame-to-frame noise (2 of the 8 corner coordinates per frame
    /// are not absorbed by the pose), and their mean is the visible part of
    /// the error every frame repeats: `E|r̄|² = 2σ_rep² + 2σ²/n`. That
    /// estimate (2 degrees of freedom) is combined with the detector's prior.
    fn of<'a, I: Iterator<Item = &'a MarkerPoseNoise>>(
        noises: impl Fn() -> I,
    ) -> Option<NoiseSplit> {
        let (mut mean, mut prior2, mut n) = ([0.0; 8], 0.0, 0usize);
        for t in noises() {
            for (m, r) in mean.iter_mut().zip(&t.residuals_px) {
                *m += r;
            }
            prior2 += t.repeated_sigma_px.powi(2);
            n += 1;
        }
        if n < SPLIT_MIN_SAMPLES {
            return None;
        }
        let nf = n as f64;
        mean.iter_mut().for_each(|m| *m /= nf);
        let scatter: f64 = noises()
            .map(|t| {
                let d = t.residuals_px.iter().zip(&mean);
                d.map(|(r, m)| (r - m).powi(2)).sum::<f64>()
            })
            .sum();
        let independent2 = (scatter / (2.0 * (nf - 1.0))).max(MIN_CORNER_SIGMA_PX.powi(2));
        let mean2: f64 = mean.iter().map(|m| m * m).sum();
        let seen2 = ((mean2 - 2.0 * independent2 / nf) / 2.0).max(0.0);
        let repeated2 =
            (REPEATED_PRIOR_DOF * prior2 / nf + 2.0 * seen2) / (REPEATED_PRIOR_DOF + 2.0);
        Some(NoiseSplit {
            independent_px: independent2.sqrt(),
            repeated_px: repeated2.sqrt(),
        })
    }
}

impl CornerNoise {
    /// σ² = Σ residuals² / Σ dof per marker over the samples that carry a
    /// noise model; `None` when a sample lacks one (a pose fed from outside).
    /// Also each marker's [`NoiseSplit`].
    pub fn pooled<'a>(
        samples: impl IntoIterator<Item = &'a Sample> + Clone,
    ) -> Option<CornerNoise> {
        let (mut st, mut dt, mut sh, mut dh, mut n) = (0.0, 0.0, 0.0, 0.0, 0);
        for s in samples.clone() {
            let (t, h) = (s.table_noise?, s.head_noise?);
            st += t.residual_sum_sq_px2;
            dt += t.residual_dof;
            sh += h.residual_sum_sq_px2;
            dh += h.residual_dof;
            n += 1;
        }
        if n == 0 || !(dt > 0.0 && dh > 0.0) {
            return None;
        }
        // Iterated again, not collected: the convergence checks run on the
        // detection worker, where nothing may allocate.
        let table = || {
            samples
                .clone()
                .into_iter()
                .filter_map(|s| s.table_noise.as_ref())
        };
        let head = || {
            samples
                .clone()
                .into_iter()
                .filter_map(|s| s.head_noise.as_ref())
        };
        Some(CornerNoise {
            table_sigma_px: (st / dt).sqrt().max(MIN_CORNER_SIGMA_PX),
            head_sigma_px: (sh / dh).sqrt().max(MIN_CORNER_SIGMA_PX),
            dof: dh,
            table_split_px: NoiseSplit::of(table),
            head_split_px: NoiseSplit::of(head),
        })
    }
}

/// The marker poses of one sample with the covariances of their whole error
/// (camera frame) as a calibration sees it: the corner noise plus the error
/// the view repeats ([`MarkerPoseNoise::repeated_sigma_px`]), and the fraction
/// of each that the sample shares with others of the same view (see
/// [`SYSTEMATIC_VARIANCE_FRACTION`]): `(table, head)`.
fn calibration_pose_covariances(
    sample: &Sample,
    noise: &CornerNoise,
) -> Option<((PoseCovariance, f64), (PoseCovariance, f64))> {
    let part = |n: &MarkerPoseNoise, sigma: f64| {
        let (noise2, repeated2) = (sigma * sigma, n.repeated_sigma_px.powi(2));
        let total = noise2 + repeated2;
        let shared = (SYSTEMATIC_VARIANCE_FRACTION * noise2 + repeated2) / total;
        (n.covariance_per_px2 * total, shared)
    };
    // With a split from the marker's own residuals nothing is left to assume.
    let split = |n: &MarkerPoseNoise, split: Option<NoiseSplit>, sigma: f64| match split {
        Some(NoiseSplit {
            independent_px,
            repeated_px,
        }) => {
            let (noise2, repeated2) = (independent_px.powi(2), repeated_px.powi(2));
            let total = noise2 + repeated2;
            (n.covariance_per_px2 * total, repeated2 / total)
        }
        None => part(n, sigma),
    };
    let t = split(
        &sample.table_noise?,
        noise.table_split_px,
        noise.table_sigma_px,
    );
    let h = split(
        &sample.head_noise?,
        noise.head_split_px,
        noise.head_sigma_px,
    );
    Some((t, h))
}

/// The marker poses of one sample with their covariances from the corner
/// noise alone (camera frame): the frame-to-frame error, which a change
/// detector (the watch) compares against.
pub fn observed_pose_covariances(
    sample: &Sample,
    noise: &CornerNoise,
) -> Option<(PoseCovariance, PoseCovariance)> {
    let t = sample.table_noise?.covariance_per_px2 * noise.table_sigma_px.powi(2);
    let h = sample.head_noise?.covariance_per_px2 * noise.head_sigma_px.powi(2);
    Some((t, h))
}

/// Covariance of `world_from_real_head_marker` (world frame) of a sample:
/// `world_from_table_marker · camera_from_table_marker⁻¹ · camera_from_head_marker`,
/// first order in both marker poses' errors (independent: different corners).
pub fn world_from_real_head_marker_covariance(
    config: &CalibrationConfig,
    sample: &Sample,
    noise: &CornerNoise,
) -> Option<PoseCovariance> {
    let (cov_table, cov_head) = observed_pose_covariances(sample, noise)?;
    let (j_table, j_head) = real_branch_jacobians(config, sample);
    Some(j_table * cov_table * j_table.transpose() + j_head * cov_head * j_head.transpose())
}

/// The linear error model of a sample's real head marker: the Jacobians of
/// its world pose with respect to the two marker poses, and their
/// covariances (camera frame): `Σ = J_t·Σ_t·J_tᵀ + J_h·Σ_h·J_hᵀ`. Kept apart
/// because samples share errors through them (see [`cross_sample_covariance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealBranchTerms {
    pub table_jacobian: Matrix6<f64>,
    pub table_covariance: PoseCovariance,
    pub head_jacobian: Matrix6<f64>,
    pub head_covariance: PoseCovariance,
    /// Fractions of the two covariances that samples of one view share.
    pub table_shared: f64,
    pub head_shared: f64,
}

impl RealBranchTerms {
    /// The terms of a calibration sample: its covariances include the error
    /// its view repeats ([`repeated_corner_sigma_px`]).
    pub fn of(config: &CalibrationConfig, sample: &Sample, noise: &CornerNoise) -> Option<Self> {
        let ((table_covariance, table_shared), (head_covariance, head_shared)) =
            calibration_pose_covariances(sample, noise)?;
        let (table_jacobian, head_jacobian) = real_branch_jacobians(config, sample);
        Some(RealBranchTerms {
            table_jacobian,
            table_covariance,
            head_jacobian,
            head_covariance,
            table_shared,
            head_shared,
        })
    }

    /// The covariance of the sample's real head marker (world frame).
    pub fn covariance(&self) -> PoseCovariance {
        let (jt, jh) = (&self.table_jacobian, &self.head_jacobian);
        jt * self.table_covariance * jt.transpose() + jh * self.head_covariance * jh.transpose()
    }
}

/// The part of a marker pose's variance that does not average out over
/// frames of an unchanged view, where the calibration cannot split it from
/// the marker's own residuals (fewer than [`SPLIT_MIN_SAMPLES`] samples: see
/// [`NoiseSplit`]). The corner refinement's error depends on how the edges
/// fall on the pixel grid, on the blur and on the view, not only on the image
/// noise: while the marker does not move, every frame repeats it. Measured on
/// our renderer with `cargo run --example head_marker_bias` (docs/accuracy.md,
/// issue 13): of the per-frame variance of the 8 cm head marker's yaw, still
/// heads repeat 0.53 (pitched, 720p) to 0.86 (level, 1080p) in every frame of
/// a session. The value is the top of that range.
pub const SYSTEMATIC_VARIANCE_FRACTION: f64 = 0.9;
/// How far (px) the head marker must move in the image for that repeated
/// error to be a new one; the correlation between two samples is
/// `exp(−(d/ℓ)²)` of the corners' displacement d. Not half a pixel (the
/// sub-pixel phase alone): the coverage test shows the error persisting
/// over a swaying head's few pixels (with a fraction of 0.75, 0.5 px: 56 % of the sway sessions'
/// yaw within 2 SE; 3 px: 72 %; 10 px: 83 %), so it is a smooth function of
/// the view, and only larger motions (a step, a turn) renew it.
pub const SYSTEMATIC_CORRELATION_PX: f64 = 10.0;

/// Correlation of the head marker's repeated error between two samples,
/// from how far its corners moved in the image between them. The motion is
/// taken from the VR tracking (the virtual head marker in the rig), which is
/// far less noisy than the marker poses themselves: its translation plus its
/// rotation at the marker's half-size lever, scaled by the marker's width in
/// pixels. 1 when the width is not known.
pub fn head_systematic_correlation(config: &CalibrationConfig, a: &Sample, b: &Sample) -> f64 {
    let size = config.head_marker.size_m;
    let width_px = a.detection.head_width_px.max(b.detection.head_width_px);
    if !(width_px > 0.0 && width_px.is_finite() && size > 0.0) {
        return 1.0;
    }
    let marker = |s: &Sample| s.rig_from_center_eye * config.center_eye_from_head_marker;
    let (pa, pb) = (marker(a), marker(b));
    let moved_m =
        (pa.translation - pb.translation).norm() + 0.5 * size * pa.rotation.angle_to(&pb.rotation);
    let d = moved_m * width_px / size / SYSTEMATIC_CORRELATION_PX;
    (-d * d).exp()
}

/// Covariance between two different samples' real head marker errors
/// (world frame): the repeated part of the table marker's pose error (the
/// camera does not move: the same error in every sample, fully correlated)
/// and of the head marker's (correlated by `head_correlation`), each through
/// both samples' Jacobians: a shared table rotation moves the head markers
/// through their own lever arms, not by one common shift.
pub fn cross_sample_covariance(
    a: &RealBranchTerms,
    b: &RealBranchTerms,
    head_correlation: f64,
) -> PoseCovariance {
    let table = (a.table_covariance * a.table_shared + b.table_covariance * b.table_shared) * 0.5;
    let mut c = a.table_jacobian * table * b.table_jacobian.transpose();
    if head_correlation > 1e-6 {
        let head = (a.head_covariance * a.head_shared + b.head_covariance * b.head_shared)
            * (0.5 * head_correlation);
        c += a.head_jacobian * head * b.head_jacobian.transpose();
    }
    c
}

/// Jacobians of the real head marker's world pose perturbation with respect
/// to the perturbations of `camera_from_table_marker` and `camera_from_head_marker`.
fn real_branch_jacobians(config: &CalibrationConfig, s: &Sample) -> (Matrix6<f64>, Matrix6<f64>) {
    let world_from_camera_rotation = config.world_from_table_marker.rotation.to_rotation_matrix()
        * s.camera_from_table_marker
            .rotation
            .to_rotation_matrix()
            .inverse();
    let a: Matrix3<f64> = *world_from_camera_rotation.matrix();
    // Head marker relative to the table marker, in the camera frame: the lever
    // arm through which the table marker's rotation error moves the head.
    let d = s.camera_from_head_marker.translation - s.camera_from_table_marker.translation;
    let mut j_head = Matrix6::zeros();
    j_head.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
    j_head.fixed_view_mut::<3, 3>(3, 3).copy_from(&a);
    let mut j_table = Matrix6::zeros();
    j_table.fixed_view_mut::<3, 3>(0, 0).copy_from(&-a);
    j_table
        .fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(a * d.cross_matrix()));
    j_table.fixed_view_mut::<3, 3>(3, 3).copy_from(&-a);
    (j_table, j_head)
}

/// The real head marker against the virtual one under a rig, in the world
/// frame, with the covariance of that difference (the watch of issue 17
/// tests it; a calibration's residuals are these under its own rig).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadMarkerResidual {
    /// `p_real − p_virtual`, world frame, metres.
    pub position_m: Vector3<f64>,
    /// Rotation vector of `R_real · R_virtual⁻¹`, world frame, radians.
    pub rotation_rad: Vector3<f64>,
    /// Covariance of `[rotation_rad; position_m]` (the virtual branch is exact).
    pub covariance: PoseCovariance,
}

impl HeadMarkerResidual {
    /// `[rotation; position]ᵀ Σ⁻¹ [rotation; position]`: χ² with 6 degrees of
    /// freedom when the rig is right and the model holds.
    pub fn mahalanobis_sq(&self) -> Option<f64> {
        let v = Vector6::new(
            self.rotation_rad.x,
            self.rotation_rad.y,
            self.rotation_rad.z,
            self.position_m.x,
            self.position_m.y,
            self.position_m.z,
        );
        let inv = self.covariance.try_inverse()?;
        Some(v.dot(&(inv * v)))
    }

    /// The position part alone: χ² with 3 degrees of freedom.
    pub fn position_mahalanobis_sq(&self) -> Option<f64> {
        let c: Matrix3<f64> = self.covariance.fixed_view::<3, 3>(3, 3).into();
        let inv = c.try_inverse()?;
        Some(self.position_m.dot(&(inv * self.position_m)))
    }
}

/// The residual between the sample's real head marker and its virtual one
/// under `world_from_rig`, with its covariance; `None` without a noise model.
pub fn head_marker_residual(
    config: &CalibrationConfig,
    sample: &Sample,
    world_from_rig: &Pose,
    noise: &CornerNoise,
) -> Option<HeadMarkerResidual> {
    let covariance = world_from_real_head_marker_covariance(config, sample, noise)?;
    let real = sample.world_from_real_head_marker(config);
    let virt = sample.world_from_virtual_head_marker(config, world_from_rig);
    Some(HeadMarkerResidual {
        position_m: real.translation - virt.translation,
        rotation_rad: (real.rotation * virt.rotation.inverse()).scaled_axis(),
        covariance,
    })
}

/// `∂ψ/∂ω` of the yaw `ψ = atan2(R₀₂ − R₂₀, R₀₀ + R₂₂)` of `exp([ω]×)·R` at ω = 0.
pub fn yaw_gradient(rotation: &Matrix3<f64>) -> Vector3<f64> {
    let r = rotation;
    let a = r[(0, 2)] - r[(2, 0)];
    let b = r[(0, 0)] + r[(2, 2)];
    let den = a * a + b * b;
    let mut g = Vector3::zeros();
    if den <= 0.0 {
        return g;
    }
    for k in 0..3 {
        let dr = Vector3::ith(k, 1.0).cross_matrix() * r;
        let da = dr[(0, 2)] - dr[(2, 0)];
        let db = dr[(0, 0)] + dr[(2, 2)];
        g[k] = (b * da - a * db) / den;
    }
    g
}

/// Two-sided quantile `t` with `P(|T_ν| ≤ t) = level` of Student's t with ν
/// degrees of freedom (ν ≥ 1; ∞ gives the normal quantile).
pub fn student_t_quantile(level: f64, dof: f64) -> f64 {
    let p = 0.5 + level / 2.0;
    if dof.is_infinite() {
        return normal_quantile(p);
    }
    if dof < 1.5 {
        return (std::f64::consts::PI * (p - 0.5)).tan();
    }
    if dof < 2.5 {
        return (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt();
    }
    // Cornish–Fisher expansion (Abramowitz & Stegun 26.7.5): within 1e-3 from ν = 3.
    let z = normal_quantile(p);
    let (z3, z5, z7, z9) = (z.powi(3), z.powi(5), z.powi(7), z.powi(9));
    let n = dof;
    z + (z3 + z) / (4.0 * n)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * n * n)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * n.powi(3))
        + (79.0 * z9 + 776.0 * z7 + 1482.0 * z5 - 1920.0 * z3 - 945.0 * z) / (92160.0 * n.powi(4))
}

/// Quantile of the standard normal: Acklam's rational approximation (relative
/// error below 1.2e-9), plenty for an interval.
#[allow(clippy::excessive_precision)] // the published coefficients, digit for digit
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::yaw_of;
    use nalgebra::{Rotation3, UnitQuaternion};

    #[test]
    fn the_repeated_corner_error_falls_with_the_cell_size_and_rises_with_blur() {
        let sharp = 0.95;
        let blurred = 0.72;
        let mut last = f64::INFINITY;
        for cell in [2.0, 2.5, 3.0, 4.0, 6.0] {
            let s = repeated_corner_sigma_px(cell, sharp);
            assert!(s > 0.0 && s <= last, "cell {cell}: {s}");
            assert!(repeated_corner_sigma_px(cell, blurred) > s, "cell {cell}");
            last = s;
        }
        // Large cells keep a floor.
        for cell in [12.0, 30.0] {
            assert_eq!(
                repeated_corner_sigma_px(cell, sharp),
                REPEATED_CORNER_MIN_PX
            );
        }
        // The measured rows it was fitted to (docs/accuracy.md), within their
        // scatter about it: 1280×720 and 1920×1080 at blur 1.3.
        for (cell, sharpness, measured) in [(3.67, 0.729, 0.1197), (5.61, 0.803, 0.0443)] {
            let ratio = measured / repeated_corner_sigma_px(cell, sharpness);
            assert!((0.5..2.0).contains(&ratio), "{cell} px: ratio {ratio:.2}");
        }
        // Unknown sharpness counts as blurred; no cell size, no model.
        assert_eq!(
            repeated_corner_sigma_px(4.0, f64::NAN),
            repeated_corner_sigma_px(4.0, 0.75)
        );
        assert_eq!(repeated_corner_sigma_px(0.0, 0.9), 0.0);
        assert_eq!(repeated_corner_sigma_px(f64::NAN, 0.9), 0.0);
        assert!(repeated_corner_sigma_px(0.5, 0.5) <= 0.3);
    }

    #[test]
    fn quantiles_match_the_tables() {
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-5);
        assert!((normal_quantile(0.8413447) - 1.0).abs() < 1e-5);
        for (dof, t) in [
            (1.0, 12.706),
            (2.0, 4.303),
            (3.0, 3.182),
            (5.0, 2.571),
            (10.0, 2.228),
            (30.0, 2.042),
        ] {
            let q = student_t_quantile(0.95, dof);
            assert!((q - t).abs() < 2e-3 * t, "ν = {dof}: {q} vs {t}");
        }
    }

    #[test]
    fn yaw_gradient_matches_finite_differences() {
        let r = Rotation3::from_euler_angles(0.2, 0.7, -0.15);
        let g = yaw_gradient(r.matrix());
        let h = 1e-7;
        for k in 0..3 {
            let q = |s: f64| {
                let rk = Rotation3::new(Vector3::ith(k, s * h)) * r;
                yaw_of(&UnitQuaternion::from_rotation_matrix(&rk)).unwrap()
            };
            let fd = (q(1.0) - q(-1.0)) / (2.0 * h);
            assert!((fd - g[k]).abs() < 1e-6, "{k}: {fd} vs {}", g[k]);
        }
    }
}
