//! The rig correction from a set of samples (DESIGN §5).

use super::ambiguity::{resolve_in_place, AmbiguityScratch};
use super::level::level_in_place;
use super::uncertainty::{
    cross_sample_covariance, head_systematic_correlation, student_t_quantile, yaw_gradient,
    CornerNoise, RealBranchTerms,
};
use super::{CalibrationConfig, CalibrationError, Method, Sample};
use crate::geometry::{
    align_yaw, mean_markley, mean_position, mean_robust_in, mean_sign_aligned, median_in,
    reserve_total, restrict_y, tilt_of, up_axis_tilt_deg, yaw_of, yaw_rotation, AverageScratch,
    Pose,
};
use nalgebra::{Matrix2, Matrix3, Matrix6, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Rotation outliers are inputs further than `K_MAD · 1.4826 · MAD` from the robust centre.
const K_MAD: f64 = 3.0;
/// Rejection floors, so exact or nearly exact data never rejects anything.
const ROTATION_FLOOR_RAD: f64 = 1e-6;
const POSITION_FLOOR_M: f64 = 1e-6;
/// The head trajectory informs the yaw only once it spreads this far horizontally (RMS, m).
const MIN_HEAD_SPREAD_M: f64 = 0.02;

/// Discarded pitch/roll above this (deg) is a warning: the physical table marker
/// is probably not level with its virtual twin, or the head-marker offset is wrong.
pub const TILT_WARNING_DEG: f64 = 1.0;

/// Things a lab engineer should look at before trusting the result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct QualityWarnings {
    /// The restriction discarded more than [`TILT_WARNING_DEG`] of pitch/roll.
    pub large_tilt_discarded: bool,
    /// Stopped at the sample limit before the standard errors reached the targets.
    pub precision_not_reached: bool,
    /// More than a quarter of the samples were rejected as outliers.
    pub many_outliers: bool,
    /// The accelerometer level check found the physical table marker mounted
    /// more than [`super::LEVEL_WARNING_DEG`] off its virtual twin.
    #[serde(default)]
    pub table_marker_tilted: bool,
    /// Levelling with gravity was asked for, but there were no usable
    /// accelerometer readings: the result is not levelled.
    #[serde(default)]
    pub levelling_not_applied: bool,
    /// The yaw from the head marker's rotation and the yaw from its
    /// trajectory disagreed beyond their standard errors (a planar flip or the
    /// small marker's out-of-plane error): the trajectory's yaw alone was kept.
    #[serde(default)]
    pub rotation_yaw_discarded: bool,
}

impl QualityWarnings {
    pub fn any(&self) -> bool {
        self.large_tilt_discarded
            || self.precision_not_reached
            || self.many_outliers
            || self.table_marker_tilted
            || self.levelling_not_applied
            || self.rotation_yaw_discarded
    }
}

/// How good a calibration is, in units a lab engineer reads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Quality {
    pub samples_used: usize,
    pub samples_rejected: usize,
    /// RMS distance between the real head marker and the corrected virtual one (mm).
    pub position_residual_rms_mm: f64,
    /// Standard deviation of the per-sample yaw corrections (deg).
    pub yaw_spread_deg: f64,
    /// Standard error of the final yaw (deg); `None` when the samples do not
    /// support one (see [`MIN_SAMPLES_FOR_STD_ERROR`]).
    pub yaw_std_error_deg: Option<f64>,
    /// Standard error of the head-marker position the correction puts the
    /// virtual head at (mm): along the worst direction (the largest
    /// eigenvalue of its covariance). `None` as for the yaw.
    pub position_std_error_mm: Option<f64>,
    /// Pitch/roll of the mean correction that the restriction threw away (deg).
    /// Large values mean the physical table marker is not level, or the head-marker offset is wrong.
    pub discarded_tilt_deg: f64,
    /// Angle between the old and the new rig's up axes (deg): 0 for `world-yaw`.
    pub floor_tilt_deg: f64,
    /// Yaw from the correction rotations alone (deg).
    pub yaw_from_rotation_deg: f64,
    /// Yaw from the head-marker trajectory (deg), when the head moved enough.
    pub yaw_from_positions_deg: Option<f64>,
    /// RMS horizontal spread of the head-marker positions (m).
    pub head_motion_m: f64,
    /// Accelerometer level check: the angle (deg) between gravity and the
    /// virtual world's up seen through the table marker, i.e. how far the
    /// physical table marker is mounted tilted relative to its twin (measured
    /// before any levelling). `None`: not checked (no accelerometer readings
    /// while the samples were taken, or the camera moved).
    #[serde(default)]
    pub level_angle_deg: Option<f64>,
    /// Accelerometer readings the level check averaged (0 when not checked).
    #[serde(default)]
    pub level_readings: usize,
    /// The real branch was levelled with gravity before calibrating
    /// (`CalibrationConfig::level_with_gravity` and readings available).
    #[serde(default)]
    pub levelled_with_gravity: bool,
    pub warnings: QualityWarnings,
    /// Effective degrees of freedom of the yaw's and the position's standard
    /// errors (Student-t): small means the standard error is itself uncertain.
    #[serde(default)]
    pub yaw_dof: Option<f64>,
    #[serde(default)]
    pub position_dof: Option<f64>,
    /// Half-widths of the 95 % intervals (Student-t with those degrees of
    /// freedom): what "±x° (95 %)" shows.
    #[serde(default)]
    pub yaw_ci95_deg: Option<f64>,
    #[serde(default)]
    pub position_ci95_mm: Option<f64>,
    /// Standard errors of the head-marker position along the world axes (mm).
    #[serde(default)]
    pub position_std_error_world_mm: Option<[f64; 3]>,
    /// Pooled corner noise of the table and the head marker (px), when the
    /// poses came with a noise model; `None`: standard errors from the spread alone.
    #[serde(default)]
    pub corner_noise_px: Option<[f64; 2]>,
}

/// Fewest samples with a standard error: with the corner-noise model 2 (one
/// degree of freedom of spread to check the model against), from the spread
/// alone 3 (a Student-t with fewer than 2 degrees of freedom has no variance).
pub const MIN_SAMPLES_FOR_STD_ERROR: usize = 2;
pub const MIN_SAMPLES_FOR_STD_ERROR_WITHOUT_MODEL: usize = 3;
/// Weight of the corner-noise model against the samples' spread, in degrees
/// of freedom: the model scale is `(ν₀ + χ²) / (ν₀ + dof)`, so with few
/// samples the model speaks, with many the spread.
pub const MODEL_PRIOR_DOF: f64 = 4.0;
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// Where to put the rig so the virtual world sits on the real one.
    pub world_from_rig: Pose,
    pub quality: Quality,
    pub method: Method,
}

/// Wraps an angle to (-π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w == -std::f64::consts::PI {
        std::f64::consts::PI
    } else {
        w
    }
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v * v;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}

/// Computes the new `world_from_rig` from the samples with the configured method.
/// The reference rig is the last sample's `world_from_rig`.
///
/// One-shot: to calibrate again and again (after every sample), keep a
/// [`CalibrationScratch`] and call [`CalibrationScratch::calibrate`], which
/// gives the same result, bit for bit, without allocating once warm.
pub fn calibrate(
    config: &CalibrationConfig,
    samples: &[Sample],
) -> Result<CalibrationResult, CalibrationError> {
    CalibrationScratch::default().calibrate(config, samples)
}

/// Buffers of a calibration, for a caller that calibrates again and again (a
/// session's convergence check after every sample): once they have grown to
/// the largest sample set ([`Self::reserve`] with the sample limit), a
/// calibration allocates nothing. Results are those of [`calibrate`], bit for bit.
#[derive(Debug, Clone, Default)]
pub struct CalibrationScratch {
    /// The samples as calibrated: copied, levelled, ambiguities resolved.
    samples: Vec<Sample>,
    work: Work,
}

/// The per-sample vectors of the methods.
#[derive(Debug, Clone, Default)]
struct Work {
    /// Real and virtual head-marker poses (`world-yaw`: virtual with the reference rig).
    real: Vec<Pose>,
    virt: Vec<Pose>,
    /// Correction rotations: `C_i` (`world-yaw`), `D_i` (`paper`); table rotations
    /// while resolving ambiguities.
    rotations: Vec<UnitQuaternion<f64>>,
    kept_rotations: Vec<UnitQuaternion<f64>>,
    /// Head-marker positions, real and virtual (`paper`: the `D_i` translations).
    p_real: Vec<Vector3<f64>>,
    p_virt: Vec<Vector3<f64>>,
    kept_real: Vec<Vector3<f64>>,
    kept_virt: Vec<Vector3<f64>>,
    inliers: Vec<bool>,
    weights: Vec<f64>,
    residuals: Vec<f64>,
    kept_residuals: Vec<f64>,
    /// Per sample: the position gate's information matrix and residual
    /// (see [`position_inliers`]).
    gate_information: Vec<Matrix3<f64>>,
    residual_vectors: Vec<Vector3<f64>>,
    sorted: Vec<f64>,
    per_sample_yaw: Vec<f64>,
    /// Per kept sample: covariance of the real head marker (world), the
    /// gradient of its correction's yaw, and that yaw's variance.
    covariances: Vec<Matrix6<f64>>,
    /// The linear error model of each kept sample (`None` without a
    /// model): the error model's correlations across samples.
    terms: Vec<Option<RealBranchTerms>>,
    yaw_gradients: Vec<Vector3<f64>>,
    yaw_variances: Vec<f64>,
    kept_samples: Vec<Sample>,
    average: AverageScratch,
    ambiguity: AmbiguityScratch,
}

impl CalibrationScratch {
    /// Room for `samples` samples.
    pub fn with_capacity(samples: usize) -> Self {
        let mut s = Self::default();
        s.reserve(samples);
        s
    }

    /// Grows the buffers to hold `samples` samples (never shrinks them).
    pub fn reserve(&mut self, samples: usize) {
        let n = samples;
        reserve_total(&mut self.samples, n);
        let w = &mut self.work;
        reserve_total(&mut w.real, n);
        reserve_total(&mut w.virt, n);
        reserve_total(&mut w.rotations, n);
        reserve_total(&mut w.kept_rotations, n);
        reserve_total(&mut w.p_real, n);
        reserve_total(&mut w.p_virt, n);
        reserve_total(&mut w.kept_real, n);
        reserve_total(&mut w.kept_virt, n);
        reserve_total(&mut w.inliers, n);
        reserve_total(&mut w.weights, n);
        reserve_total(&mut w.residuals, n);
        reserve_total(&mut w.kept_residuals, n);
        reserve_total(&mut w.gate_information, n);
        reserve_total(&mut w.residual_vectors, n);
        reserve_total(&mut w.sorted, n);
        reserve_total(&mut w.per_sample_yaw, n);
        reserve_total(&mut w.covariances, n);
        reserve_total(&mut w.terms, n);
        reserve_total(&mut w.yaw_gradients, n);
        reserve_total(&mut w.yaw_variances, n);
        reserve_total(&mut w.kept_samples, n);
        w.average.reserve(n);
        w.ambiguity.reserve(n);
    }

    /// The samples of the last calibration as it used them: levelled, the
    /// ambiguities resolved (see [`super::resolve_ambiguities`]).
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// [`calibrate`] in these buffers.
    pub fn calibrate(
        &mut self,
        config: &CalibrationConfig,
        samples: &[Sample],
    ) -> Result<CalibrationResult, CalibrationError> {
        self.run(config, samples, None)
    }

    /// [`calibrate`] of the samples with the real branch levelled by
    /// `levelling` (as [`super::level::level_samples`] does), without the copy.
    pub fn calibrate_levelled(
        &mut self,
        config: &CalibrationConfig,
        samples: &[Sample],
        levelling: &UnitQuaternion<f64>,
    ) -> Result<CalibrationResult, CalibrationError> {
        self.run(config, samples, Some(levelling))
    }

    fn run(
        &mut self,
        config: &CalibrationConfig,
        samples: &[Sample],
        levelling: Option<&UnitQuaternion<f64>>,
    ) -> Result<CalibrationResult, CalibrationError> {
        config.validate()?;
        let needed = 1;
        if samples.len() < needed {
            return Err(CalibrationError::NotEnoughSamples {
                needed,
                got: samples.len(),
            });
        }
        fill(&mut self.samples, samples.iter().copied());
        if let Some(levelling) = levelling {
            level_in_place(&mut self.samples, levelling);
        }
        for (i, s) in self.samples.iter().enumerate() {
            for (name, p) in [
                ("camera_from_table_marker", &s.camera_from_table_marker),
                ("camera_from_head_marker", &s.camera_from_head_marker),
                ("world_from_rig", &s.world_from_rig),
                ("rig_from_center_eye", &s.rig_from_center_eye),
            ] {
                if !p.is_finite() {
                    return Err(CalibrationError::InvalidInput(format!(
                        "sample {i}: {name} contains NaN or infinity"
                    )));
                }
            }
        }
        let w = &mut self.work;
        resolve_in_place(config, &mut self.samples, &mut w.ambiguity)?;
        let samples = &self.samples[..];
        match config.method {
            Method::WorldYaw => world_yaw(config, samples, true, w),
            Method::Full => world_yaw(config, samples, false, w),
            Method::Paper => paper(config, samples, w),
        }
    }
}

/// `v` := `items`, in its own buffer.
fn fill<T>(v: &mut Vec<T>, items: impl Iterator<Item = T>) {
    v.clear();
    v.extend(items);
}

/// The real and virtual branches' head-marker poses of every sample into
/// `w.real` / `w.virt`; the virtual one through the rig `world_from_rig_of`
/// gives for that sample.
fn fill_head_markers(
    w: &mut Work,
    config: &CalibrationConfig,
    samples: &[Sample],
    world_from_rig_of: impl Fn(&Sample) -> Pose,
) {
    fill(
        &mut w.real,
        samples
            .iter()
            .map(|s| s.world_from_real_head_marker(config)),
    );
    fill(
        &mut w.virt,
        samples
            .iter()
            .map(|s| s.world_from_virtual_head_marker(config, &world_from_rig_of(s))),
    );
}

/// Rejects position outliers given a rotation: samples whose residual
/// `real − (R·virtual + t)` (t the mean over the current inliers) is
/// improbable under its own error model. The residual's squared Mahalanobis
/// distance under the sample's gate information (`w.gate_information`: the
/// inverse of the part of its covariance the samples do not share) is χ²
/// with 3 degrees of freedom up to one scale, taken robustly from the
/// median; a residual beyond [`POSITION_GATE_CHI2`] of that scale is an
/// outlier. A gate on the residuals' lengths alone (k·MAD of |r|) rejected
/// honest samples: the head marker's depth error is many times its lateral
/// one, so the lengths have a long tail (the demo's still head at 1280×720:
/// 7 of 30 rejected, 4 of them unremarkable under their model: χ² tail
/// probabilities of 0.07–0.5).
fn position_inliers(
    rotation: &UnitQuaternion<f64>,
    model: bool,
    w: &mut Work,
) -> Result<(), CalibrationError> {
    let t = translation_given_rotation(rotation, &w.p_real, &w.p_virt, &w.inliers, &mut w.weights)?;
    fill(
        &mut w.residual_vectors,
        w.p_real
            .iter()
            .zip(&w.p_virt)
            .map(|(b, a)| b - (rotation * a + t)),
    );
    if !model {
        let shared = robust_information(w);
        fill(&mut w.gate_information, w.p_real.iter().map(|_| shared));
    }
    fill(
        &mut w.residuals,
        w.residual_vectors
            .iter()
            .zip(&w.gate_information)
            .map(|(r, info)| r.dot(&(info * r))),
    );
    fill(
        &mut w.kept_residuals,
        w.residuals
            .iter()
            .zip(w.inliers.iter())
            .filter(|(_, &ok)| ok)
            .map(|(d2, _)| *d2),
    );
    let scale = median_in(&w.kept_residuals, &mut w.sorted) / CHI2_3_MEDIAN;
    let threshold = POSITION_GATE_CHI2 * scale;
    for ((ok, d2), r) in w
        .inliers
        .iter_mut()
        .zip(&w.residuals)
        .zip(&w.residual_vectors)
    {
        *ok = *ok && (*d2 <= threshold || r.norm() <= POSITION_FLOOR_M);
    }
    Ok(())
}

/// Without an error model, the residuals' own shape, robustly: their
/// principal axes (from the inliers' covariance) with a robust scale along
/// each (1.4826 × the median absolute projection). Not the lengths alone:
/// where depth dominates, their tail would reject honest samples.
fn robust_information(w: &mut Work) -> Matrix3<f64> {
    let mut covariance = Matrix3::zeros();
    for (r, _) in w
        .residual_vectors
        .iter()
        .zip(&w.inliers)
        .filter(|(_, &ok)| ok)
    {
        covariance += r * r.transpose();
    }
    let axes = covariance.symmetric_eigen().eigenvectors;
    let mut information = Matrix3::zeros();
    for k in 0..3 {
        let axis: Vector3<f64> = axes.column(k).into();
        fill(
            &mut w.kept_residuals,
            w.residual_vectors
                .iter()
                .zip(&w.inliers)
                .filter(|(_, &ok)| ok)
                .map(|(r, _)| r.dot(&axis).abs()),
        );
        let sigma = (1.4826 * median_in(&w.kept_residuals, &mut w.sorted)).max(POSITION_FLOOR_M);
        information += axis * axis.transpose() / (sigma * sigma);
    }
    information
}

/// The median of χ² with 3 degrees of freedom.
const CHI2_3_MEDIAN: f64 = 2.365_974;
/// χ² with 3 degrees of freedom at 1 − 10⁻³: an honest sample is rejected
/// once in a thousand (and the median's scale, from few samples, varies).
const POSITION_GATE_CHI2: f64 = 16.266_236;

/// The position gate's information matrix of each sample (see
/// [`position_inliers`]): the inverse of its real head marker's position
/// covariance (world) less what it shares with the other samples of its view,
/// from the corner noise `noise`. Whether there is a model: without one,
/// [`position_inliers`] takes the residuals' own shape.
fn fill_gate_information(
    w: &mut Work,
    config: &CalibrationConfig,
    samples: &[Sample],
    noise: Option<&CornerNoise>,
) -> bool {
    let Some(noise) = noise else {
        return false;
    };
    let translation = |c: &Matrix6<f64>| -> Matrix3<f64> { c.fixed_view::<3, 3>(3, 3).into() };
    fill(
        &mut w.gate_information,
        samples.iter().map(|s| {
            RealBranchTerms::of(config, s, noise)
                .and_then(|t| {
                    let independent = t.covariance() - cross_sample_covariance(&t, &t, 1.0);
                    let c = translation(&independent);
                    let c = if c.determinant() > 0.0 {
                        c
                    } else {
                        translation(&t.covariance())
                    };
                    c.try_inverse()
                })
                .filter(|i| i.iter().all(|v| v.is_finite()))
                .unwrap_or_else(Matrix3::identity)
        }),
    );
    true
}

/// `t = mean(real) − R · mean(virtual)`: least squares given the rotation
/// (`weights` is a buffer for the inliers as 0/1 weights).
fn translation_given_rotation(
    rotation: &UnitQuaternion<f64>,
    real: &[Vector3<f64>],
    virt: &[Vector3<f64>],
    inliers: &[bool],
    weights: &mut Vec<f64>,
) -> Result<Vector3<f64>, CalibrationError> {
    fill(weights, inliers.iter().map(|&b| if b { 1.0 } else { 0.0 }));
    let b = mean_position(real, Some(weights))?;
    let a = mean_position(virt, Some(weights))?;
    Ok(b - rotation * a)
}

/// `out` := the elements of `v` whose `inliers` entry is true.
fn select_into<T: Copy>(out: &mut Vec<T>, v: &[T], inliers: &[bool]) {
    fill(
        out,
        v.iter().zip(inliers).filter(|(_, &ok)| ok).map(|(x, _)| *x),
    );
}

/// `world-yaw` (restrict = true) and `full` (restrict = false).
fn world_yaw(
    config: &CalibrationConfig,
    samples: &[Sample],
    restrict: bool,
    w: &mut Work,
) -> Result<CalibrationResult, CalibrationError> {
    let n = samples.len();
    let world_from_rig_ref = samples[n - 1].world_from_rig;
    // With the reference rig, so that `C_i = real_i · virtual_i⁻¹` is one constant
    // correction of the reference rig even if the rig moved between samples.
    fill_head_markers(w, config, samples, |_| world_from_rig_ref);
    fill(
        &mut w.rotations,
        w.real
            .iter()
            .zip(&w.virt)
            .map(|(r, v)| r.rotation * v.rotation.inverse()),
    );
    fill(&mut w.p_real, w.real.iter().map(|p| p.translation));
    fill(&mut w.p_virt, w.virt.iter().map(|p| p.translation));

    // 1. Rotation outliers (a flipped marker pose) against the geodesic median.
    let robust = mean_robust_in(&w.rotations, K_MAD, ROTATION_FLOOR_RAD, &mut w.average)?;
    fill(&mut w.inliers, w.average.inliers().iter().copied());
    // 2. Position outliers given the robust rotation (restricted or not).
    let provisional = if restrict {
        restrict_y(&robust.mean)?
    } else {
        robust.mean
    };
    select_into(&mut w.kept_samples, samples, &w.inliers);
    let gate_noise = CornerNoise::pooled(&w.kept_samples);
    let gate_model = fill_gate_information(w, config, samples, gate_noise.as_ref());
    position_inliers(&provisional, gate_model, w)?;
    let used = w.inliers.iter().filter(|&&b| b).count();
    if used == 0 {
        return Err(CalibrationError::NotEnoughSamples { needed: 1, got: 0 });
    }

    select_into(&mut w.kept_rotations, &w.rotations, &w.inliers);
    let mean_rotation = mean_markley(&w.kept_rotations, None)?;
    let discarded_tilt_deg = tilt_of(&mean_rotation)?.to_degrees();
    select_into(&mut w.kept_real, &w.p_real, &w.inliers);
    select_into(&mut w.kept_virt, &w.p_virt, &w.inliers);

    // Per-sample yaw of each correction, relative to the mean's yaw.
    let yaw_rot = yaw_of(&mean_rotation)?;
    w.per_sample_yaw.clear();
    for q in &w.kept_rotations {
        w.per_sample_yaw.push(wrap(yaw_of(q)? - yaw_rot));
    }
    let spread = sample_std_dev(&w.per_sample_yaw);

    // The error model of every kept sample: the covariance of its real head
    // marker in the world (from the corner noise pooled over the samples), or,
    // for poses fed without one, unit covariances (the spread alone then sets
    // the scale, classically).
    select_into(&mut w.kept_samples, samples, &w.inliers);
    let noise = CornerNoise::pooled(&w.kept_samples);
    w.covariances.clear();
    w.terms.clear();
    for s in &w.kept_samples {
        let terms = noise
            .as_ref()
            .and_then(|n| RealBranchTerms::of(config, s, n));
        w.covariances
            .push(terms.map_or_else(Matrix6::identity, |t| t.covariance()));
        w.terms.push(terms);
    }
    let model = noise.is_some();
    let prior_dof = if model { MODEL_PRIOR_DOF } else { 0.0 };
    let fit = align_yaw(&w.kept_virt, &w.kept_real, None).ok();
    let head_motion = fit.as_ref().map_or(0.0, |f| f.horizontal_spread);
    let use_positions = restrict && head_motion >= MIN_HEAD_SPREAD_M;
    let est = estimate_yaw(
        w,
        config,
        model,
        yaw_rot,
        fit.filter(|_| use_positions).map(|f| f.yaw),
        prior_dof,
    );
    // A still head's flip the corners could not settle (see FlipAmbiguity),
    // when the trajectory did not settle it either.
    let flip_variance = w
        .ambiguity
        .head_flip
        .filter(|_| est.yaw_from_positions.is_none())
        .map_or(0.0, |f| f.variance());
    let est = YawEstimate {
        std_error: est.std_error.map(|se| (se * se + flip_variance).sqrt()),
        ..est
    };
    let yaw = est.yaw;
    let yaw_from_positions = est.yaw_from_positions;
    let rotation = if restrict {
        yaw_rotation(yaw)
    } else {
        mean_rotation
    };
    let translation =
        translation_given_rotation(&rotation, &w.p_real, &w.p_virt, &w.inliers, &mut w.weights)?;
    let correction = Pose::new(rotation, translation);
    let world_from_rig = correction * world_from_rig_ref;

    let residual_rms = rms(w
        .kept_real
        .iter()
        .zip(&w.kept_virt)
        .map(|(r, v)| (r - correction.transform_point(v)).norm()));
    let position = position_uncertainty(w, config, &correction, prior_dof, model);
    let min_samples = if model {
        MIN_SAMPLES_FOR_STD_ERROR
    } else {
        MIN_SAMPLES_FOR_STD_ERROR_WITHOUT_MODEL
    };
    let enough = used >= min_samples;
    let yaw_se = est.std_error.filter(|v| enough && v.is_finite());
    let position_se = position.filter(|_| enough);
    Ok(CalibrationResult {
        world_from_rig,
        quality: Quality {
            samples_used: used,
            samples_rejected: n - used,
            position_residual_rms_mm: residual_rms * 1e3,
            yaw_spread_deg: spread.to_degrees(),
            yaw_std_error_deg: yaw_se.map(f64::to_degrees),
            position_std_error_mm: position_se.map(|p| p.std_error_m * 1e3),
            yaw_dof: yaw_se.map(|_| est.dof),
            position_dof: position_se.map(|p| p.dof),
            yaw_ci95_deg: yaw_se.map(|se| (se * student_t_quantile(0.95, est.dof)).to_degrees()),
            position_ci95_mm: position_se
                .map(|p| p.std_error_m * student_t_quantile(0.95, p.dof) * 1e3),
            position_std_error_world_mm: position_se.map(|p| p.axes_m.map(|v| v * 1e3)),
            corner_noise_px: noise.map(|n| [n.table_sigma_px, n.head_sigma_px]),
            discarded_tilt_deg: if restrict { discarded_tilt_deg } else { 0.0 },
            floor_tilt_deg: up_axis_tilt_deg(
                &world_from_rig_ref.rotation,
                &world_from_rig.rotation,
            ),
            yaw_from_rotation_deg: yaw_rot.to_degrees(),
            yaw_from_positions_deg: yaw_from_positions.map(f64::to_degrees),
            head_motion_m: head_motion,
            level_angle_deg: None,
            level_readings: 0,
            levelled_with_gravity: false,
            warnings: QualityWarnings {
                large_tilt_discarded: restrict && discarded_tilt_deg > TILT_WARNING_DEG,
                many_outliers: 4 * (n - used) > n,
                rotation_yaw_discarded: est.rotation_discarded,
                ..QualityWarnings::default()
            },
        },
        method: if restrict {
            Method::WorldYaw
        } else {
            Method::Full
        },
    })
}

/// The seed paper's literal formula: `D_i = virtual_i⁻¹ · real_i`, the paper's
/// sign-aligned mean, restriction about the head marker's own Y axis.
fn paper(
    config: &CalibrationConfig,
    samples: &[Sample],
    w: &mut Work,
) -> Result<CalibrationResult, CalibrationError> {
    let n = samples.len();
    let reference = &samples[n - 1];
    fill_head_markers(w, config, samples, |s| s.world_from_rig);
    // D_i, as its rotations and its translations.
    w.rotations.clear();
    w.p_real.clear();
    for (v, r) in w.virt.iter().zip(&w.real) {
        let d = v.inverse() * *r;
        w.rotations.push(d.rotation);
        w.p_real.push(d.translation);
    }
    let (d_rotations, d_positions) = (&w.rotations, &w.p_real);
    let d_mean_rotation = mean_sign_aligned(d_rotations, None)?;
    let d_restricted = Pose::new(
        restrict_y(&d_mean_rotation)?,
        mean_position(d_positions, None)?,
    );
    let world_from_virtual_ref =
        reference.world_from_virtual_head_marker(config, &reference.world_from_rig);
    let world_from_rig = world_from_virtual_ref
        * d_restricted
        * config.center_eye_from_head_marker.inverse()
        * reference.rig_from_center_eye.inverse();

    let mean_yaw = yaw_of(&d_mean_rotation).unwrap_or(0.0);
    w.per_sample_yaw.clear();
    for q in d_rotations {
        w.per_sample_yaw.push(wrap(yaw_of(q)? - mean_yaw));
    }
    let spread = sample_std_dev(&w.per_sample_yaw);
    // The paper's formula has no error model: the spread alone, Student-t.
    let enough = n >= MIN_SAMPLES_FOR_STD_ERROR_WITHOUT_MODEL;
    let dof = (n as f64 - 1.0).max(1.0);
    let residual_rms = rms(samples.iter().zip(&w.real).map(|(s, r)| {
        (s.world_from_virtual_head_marker(config, &world_from_rig)
            .translation
            - r.translation)
            .norm()
    }));
    Ok(CalibrationResult {
        world_from_rig,
        quality: Quality {
            samples_used: n,
            samples_rejected: 0,
            position_residual_rms_mm: residual_rms * 1e3,
            yaw_spread_deg: spread.to_degrees(),
            yaw_std_error_deg: enough.then(|| spread.to_degrees() / (n as f64).sqrt()),
            position_std_error_mm: enough.then(|| residual_rms / (n as f64).sqrt() * 1e3),
            yaw_dof: enough.then_some(dof),
            position_dof: enough.then_some(dof),
            yaw_ci95_deg: enough
                .then(|| spread.to_degrees() / (n as f64).sqrt() * student_t_quantile(0.95, dof)),
            position_ci95_mm: enough
                .then(|| residual_rms / (n as f64).sqrt() * 1e3 * student_t_quantile(0.95, dof)),
            position_std_error_world_mm: None,
            corner_noise_px: None,
            discarded_tilt_deg: tilt_of(&d_mean_rotation)?.to_degrees(),
            floor_tilt_deg: up_axis_tilt_deg(
                &reference.world_from_rig.rotation,
                &world_from_rig.rotation,
            ),
            yaw_from_rotation_deg: yaw_of(&d_mean_rotation)?.to_degrees(),
            yaw_from_positions_deg: None,
            head_motion_m: 0.0,
            level_angle_deg: None,
            level_readings: 0,
            levelled_with_gravity: false,
            warnings: QualityWarnings {
                large_tilt_discarded: tilt_of(&d_mean_rotation)?.to_degrees() > TILT_WARNING_DEG,
                ..QualityWarnings::default()
            },
        },
        method: Method::Paper,
    })
}

/// Sample standard deviation (n − 1); 0 for fewer than 2 values.
fn sample_std_dev(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return 0.0;
    }
    let m = values.iter().sum::<f64>() / n as f64;
    (values.iter().map(|d| (d - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
}

/// The fused yaw and its uncertainty.
struct YawEstimate {
    yaw: f64,
    yaw_from_positions: Option<f64>,
    /// Radians; `None` when no degree of freedom is left to scale the model.
    std_error: Option<f64>,
    dof: f64,
    /// The rotation's yaw disagreed with the trajectory's (see
    /// [`ROTATION_TRAJECTORY_MAX_CHI2`]) and was left out.
    rotation_discarded: bool,
}

/// Largest χ² (1 degree of freedom) of the difference between the yaw from
/// the rotations and the yaw from the trajectory that the two are fused at:
/// p = 0.001. Beyond it one of them is wrong by more than its model allows,
/// and it is the rotation's: a small marker's out-of-plane rotation is what a
/// planar flip or a corner bias along its edges corrupts (metres of lateral
/// position, which the trajectory rests on, are first order in the corners
/// and have no flip). Measured on the coverage test's step sessions: the
/// rotation's yaw 10–20° off while the trajectory's was within 0.5°.
pub const ROTATION_TRAJECTORY_MAX_CHI2: f64 = 10.83;

/// The cross covariance (world, 6×6) of the errors of kept samples i ≠ j
/// under the error model: the repeated part of the corner errors (see
/// [`super::uncertainty::SYSTEMATIC_VARIANCE_FRACTION`]).
fn cross(w: &Work, config: &CalibrationConfig, i: usize, j: usize) -> Matrix6<f64> {
    let (Some(a), Some(b)) = (&w.terms[i], &w.terms[j]) else {
        return Matrix6::zeros();
    };
    let k = head_systematic_correlation(config, &w.kept_samples[i], &w.kept_samples[j]);
    cross_sample_covariance(a, b, k)
}

/// The part of sample `i`'s own covariance (its real head marker, world)
/// that it shares with the other samples of its view: the covariance
/// `cross_sample_covariance` gives a sample with itself. Zero without the
/// corner-noise model, where nothing is known to be shared.
fn own_shared(w: &Work, i: usize) -> Matrix6<f64> {
    w.terms[i]
        .as_ref()
        .map_or_else(Matrix6::zeros, |t| cross_sample_covariance(t, t, 1.0))
}

/// [`own_shared`]'s yaw variance, rad².
fn own_shared_yaw(w: &Work, i: usize) -> f64 {
    let x: Matrix3<f64> = own_shared(w, i).fixed_view::<3, 3>(0, 0).into();
    w.yaw_gradients[i].dot(&(x * w.yaw_gradients[i])).max(0.0)
}

/// A model variance `total` checked against the residuals' spread, whose
/// ratio to the model's expectation is `scale`: the spread can vouch only
/// for the part of the variance it sees (`independent`); the errors the
/// samples share (the table marker's, a still head's) are the model's alone,
/// and a small spread must not shrink them.
fn scale_variance(scale: f64, independent: f64, total: f64) -> f64 {
    scale * independent + (total - independent)
}

/// Degrees of freedom of [`scale_variance`]'s result (Welch–Satterthwaite):
/// only the scaled part is estimated (with `dof`), the model's part is taken
/// as known.
fn scaled_dof(scale: f64, independent: f64, variance: f64, dof: f64) -> f64 {
    let estimated = scale * independent;
    if !(estimated > 0.0 && dof > 0.0) {
        return dof;
    }
    (dof * (variance / estimated).powi(2)).min(MAX_SCALED_DOF)
}

/// Beyond this many degrees of freedom a Student-t is a normal distribution
/// for every quantile the report uses.
const MAX_SCALED_DOF: f64 = 1000.0;

/// The yaw of the correction from the rotations (weighted by the model's
/// per-sample yaw variances) and, when `yaw_positions_start` is given, from
/// the head trajectory (generalised least squares with the model's horizontal
/// position covariances), fused with their joint covariance: both are linear
/// in the same per-sample pose errors, so the covariance between them (the
/// head marker's rotation and position errors are correlated, and the table
/// marker moves both) is known.
///
/// The model includes the errors a still view repeats in every frame
/// (correlated across samples, so they do not average out), and its scale
/// is checked against the residuals: `(ν₀ + χ²) / (ν₀ + E[χ²])`, where
/// `E[χ²]` is what the model expects of the residuals' χ² (less than n − 1
/// when samples share their errors: a spread cannot see a shared error).
/// `ν₀ + E[χ²]` are the degrees of freedom of the Student-t.
#[allow(clippy::too_many_arguments)]
fn estimate_yaw(
    w: &mut Work,
    config: &CalibrationConfig,
    model: bool,
    yaw_rot_mean: f64,
    yaw_positions_start: Option<f64>,
    prior_dof: f64,
) -> YawEstimate {
    let n = w.kept_rotations.len();
    // Rotation part: ψ_i − ψ̄ and its model variance g_iᵀ Σ_ωω g_i.
    w.yaw_gradients.clear();
    w.yaw_variances.clear();
    for (q, c) in w.kept_rotations.iter().zip(&w.covariances) {
        let g = yaw_gradient(q.to_rotation_matrix().matrix());
        let cov: Matrix3<f64> = c.fixed_view::<3, 3>(0, 0).into();
        // A sample without a model has unit covariance; its gradient then is ≈ e_y.
        w.yaw_gradients.push(g);
        w.yaw_variances.push(g.dot(&(cov * g)).max(1e-18));
    }
    let weight_sum: f64 = w.yaw_variances.iter().map(|v| 1.0 / v).sum();
    let a = |i: usize| 1.0 / (w.yaw_variances[i] * weight_sum);
    let offset = w
        .per_sample_yaw
        .iter()
        .zip(&w.yaw_variances)
        .map(|(d, v)| d / v)
        .sum::<f64>()
        / weight_sum;
    let yaw_rot = wrap(yaw_rot_mean + offset);
    let chi2_rot: f64 = w
        .per_sample_yaw
        .iter()
        .zip(&w.yaw_variances)
        .map(|(d, v)| (d - offset).powi(2) / v)
        .sum();
    // S_i = Cov(e_i, ψ̂) and q = Var(ψ̂) under the model (before its scale).
    w.weights.clear();
    for i in 0..n {
        let mut s_i = a(i) * w.yaw_variances[i];
        if model {
            for j in (0..n).filter(|&j| j != i) {
                let x: Matrix3<f64> = cross(w, config, i, j).fixed_view::<3, 3>(0, 0).into();
                s_i += a(j) * w.yaw_gradients[i].dot(&(x * w.yaw_gradients[j]));
            }
        }
        w.weights.push(s_i);
    }
    let q: f64 = (0..n).map(|i| a(i) * w.weights[i]).sum();
    // The part of q the spread can see: each sample's own variance less
    // what it shares with the others (the shared part shows in no spread).
    let q_independent: f64 = (0..n)
        .map(|i| a(i).powi(2) * (w.yaw_variances[i] - own_shared_yaw(w, i)))
        .sum::<f64>()
        .max(0.0)
        .min(q);
    let expected_chi2: f64 = (0..n)
        .map(|i| (w.yaw_variances[i] - 2.0 * w.weights[i] + q) / w.yaw_variances[i])
        .sum::<f64>()
        .max(0.0);
    let dof_rot = prior_dof + expected_chi2;
    let scale_rot = if dof_rot > 0.0 {
        (prior_dof + chi2_rot) / dof_rot
    } else {
        f64::NAN
    };
    let var_rot = scale_variance(scale_rot, q_independent, q);
    let dof_rot = scaled_dof(scale_rot, q_independent, var_rot, dof_rot);
    let spread_only = |std_error: f64| YawEstimate {
        yaw: yaw_rot,
        yaw_from_positions: None,
        std_error: (dof_rot > 0.0).then_some(std_error),
        dof: dof_rot,
        rotation_discarded: false,
    };
    let Some(start) = yaw_positions_start else {
        return spread_only(var_rot.sqrt());
    };
    let Some(pos) = yaw_from_positions_gls(w, start) else {
        return spread_only(var_rot.sqrt());
    };
    // The trajectory's residual χ² and variance under the model with the
    // shared errors: with H = JᵀWJ (W from each sample's own covariance)
    // and M = Σ_ij J_iᵀW_i Σ_ij W_j J_j, E[χ²] = 2n − tr(H⁻¹M) (2n − 3 for
    // independent samples) and Var = (H⁻¹MH⁻¹)₀₀ (the sandwich).
    let mut m = Matrix3::zeros();
    let mut m_independent = Matrix3::zeros();
    for i in 0..n {
        let (j_i, w_i) = gls_row(w, i, pos.yaw);
        let c = &w.covariances[i];
        let own = Matrix2::new(c[(3, 3)], c[(3, 5)], c[(5, 3)], c[(5, 5)]);
        let left = j_i.transpose() * w_i;
        m += left * own * left.transpose();
        let x = own_shared(w, i);
        let x_h = Matrix2::new(x[(3, 3)], x[(3, 5)], x[(5, 3)], x[(5, 5)]);
        m_independent += left * (own - x_h) * left.transpose();
        if model {
            for j in (0..n).filter(|&j| j != i) {
                let (j_j, w_j) = gls_row(w, j, pos.yaw);
                let x = cross(w, config, i, j);
                let x_h = Matrix2::new(x[(3, 3)], x[(3, 5)], x[(5, 3)], x[(5, 5)]);
                m += left * x_h * (j_j.transpose() * w_j).transpose();
            }
        }
    }
    let h_inv = pos.inverse_information;
    let expected_pos = (2.0 * n as f64 - (h_inv * m).trace()).max(0.0);
    let var_pos = (h_inv * m * h_inv)[(0, 0)];
    let var_pos_independent = (h_inv * m_independent * h_inv)[(0, 0)]
        .max(0.0)
        .min(var_pos);
    let dof_pos = prior_dof + expected_pos;
    if !(dof_pos > 0.0 && dof_rot > 0.0) {
        return YawEstimate {
            yaw_from_positions: Some(pos.yaw),
            ..spread_only(f64::NAN)
        };
    }
    let scale_pos = (prior_dof + pos.chi2) / dof_pos;
    // Model covariance between the two estimates: Σ_ij a_iᵀ Σ_ij b_j with
    // a_i the rotation estimate's sensitivity (on ω) and b_i the
    // trajectory's (on p).
    let (mut cov_rp, mut cov_rp_independent) = (0.0, 0.0);
    for i in 0..n {
        let a_i = w.yaw_gradients[i] * a(i);
        let c = &w.covariances[i];
        let c_wp: Matrix3<f64> = c.fixed_view::<3, 3>(0, 3).into();
        let x_wp: Matrix3<f64> = own_shared(w, i).fixed_view::<3, 3>(0, 3).into();
        let sensitivity = pos.sensitivity(w, i);
        cov_rp += a_i.dot(&(c_wp * sensitivity));
        cov_rp_independent += a_i.dot(&((c_wp - x_wp) * sensitivity));
        if model {
            for j in (0..n).filter(|&j| j != i) {
                let x = cross(w, config, i, j);
                let x_wp: Matrix3<f64> = x.fixed_view::<3, 3>(0, 3).into();
                cov_rp += a_i.dot(&(x_wp * pos.sensitivity(w, j)));
            }
        }
    }
    let v_rr = var_rot;
    let v_pp = scale_variance(scale_pos, var_pos_independent, var_pos);
    let dof_pos = scaled_dof(scale_pos, var_pos_independent, v_pp, dof_pos);
    // The cross-sample terms are first-order approximations, so the
    // sandwich can come out non-positive (seen in the coverage test with
    // small repeated errors): the trajectory's yaw then has no variance to
    // weigh it by, and the rotation's stands alone.
    if !(v_rr > 0.0 && v_pp > 0.0 && v_rr.is_finite() && v_pp.is_finite()) {
        return YawEstimate {
            yaw_from_positions: Some(pos.yaw),
            ..spread_only(var_rot.sqrt())
        };
    }
    // Keep the joint covariance positive definite.
    let bound = 0.95 * (v_rr * v_pp).sqrt();
    let v_rp = ((scale_rot * scale_pos).sqrt() * cov_rp_independent
        + (cov_rp - cov_rp_independent))
        .max(-bound)
        .min(bound);
    let den = v_rr + v_pp - 2.0 * v_rp;
    if !(den > 0.0) {
        return spread_only(var_rot.sqrt());
    }
    // Only with the corner-noise model: poses fed from outside carry no
    // physics that says which of the two to distrust.
    if model && wrap(pos.yaw - yaw_rot).powi(2) / den > ROTATION_TRAJECTORY_MAX_CHI2 {
        return YawEstimate {
            yaw: pos.yaw,
            yaw_from_positions: Some(pos.yaw),
            std_error: Some(v_pp.sqrt()),
            dof: dof_pos,
            rotation_discarded: true,
        };
    }
    let k = (v_rr - v_rp) / den;
    let var = ((v_rr * v_pp - v_rp * v_rp) / den).max(0.0);
    // Welch–Satterthwaite for the degrees of freedom of the combination.
    let (part_r, part_p) = ((1.0 - k).powi(2) * v_rr, k.powi(2) * v_pp);
    let dof = ((part_r + part_p).powi(2)
        / (part_r.powi(2) / dof_rot + part_p.powi(2) / dof_pos).max(1e-300))
    // max/min, not clamp: a NaN must not panic on the worker.
    .max(dof_rot.min(dof_pos))
    .min(dof_rot + dof_pos);
    YawEstimate {
        yaw: wrap(yaw_rot + k * wrap(pos.yaw - yaw_rot)),
        yaw_from_positions: Some(pos.yaw),
        std_error: Some(var.sqrt()),
        dof,
        rotation_discarded: false,
    }
}

/// The trajectory yaw by generalised least squares in the horizontal plane.
struct PositionYaw {
    yaw: f64,
    chi2: f64,
    /// `(JᵀWJ)⁻¹` over (ψ, t_x, t_z).
    inverse_information: Matrix3<f64>,
}

impl PositionYaw {
    /// ∂ψ/∂p_real,i (world), a 3-vector with no y component. At the
    /// optimum Σ JᵢᵀWᵢrᵢ = 0 and ∂rᵢ/∂p_real,i = I, so the estimate moves by
    /// −H⁻¹JᵢᵀWᵢ per unit of p_real,i.
    fn sensitivity(&self, w: &Work, i: usize) -> Vector3<f64> {
        let (j, weight) = gls_row(w, i, self.yaw);
        let row = -(self.inverse_information.row(0) * (j.transpose() * weight));
        Vector3::new(row[0], 0.0, row[1])
    }
}

/// Residual Jacobian (∂r/∂(ψ, t_x, t_z), 2×3) and weight (2×2) of sample i at ψ.
fn gls_row(w: &Work, i: usize, yaw: f64) -> (nalgebra::Matrix2x3<f64>, Matrix2<f64>) {
    let ra = yaw_rotation(yaw) * w.kept_virt[i];
    let j = nalgebra::Matrix2x3::new(-ra.z, -1.0, 0.0, ra.x, 0.0, -1.0);
    let c = &w.covariances[i];
    let horizontal = Matrix2::new(c[(3, 3)], c[(3, 5)], c[(5, 3)], c[(5, 5)]);
    let weight = horizontal.try_inverse().unwrap_or_else(Matrix2::identity);
    (j, weight)
}

fn yaw_from_positions_gls(w: &Work, start: f64) -> Option<PositionYaw> {
    let n = w.kept_virt.len();
    let residual = |i: usize, yaw: f64, t: &Vector2<f64>| {
        let d = w.kept_real[i] - yaw_rotation(yaw) * w.kept_virt[i];
        Vector2::new(d.x - t.x, d.z - t.y)
    };
    let mut yaw = start;
    let mut t = {
        let d = (0..n)
            .map(|i| w.kept_real[i] - yaw_rotation(yaw) * w.kept_virt[i])
            .sum::<Vector3<f64>>()
            / n as f64;
        Vector2::new(d.x, d.z)
    };
    let mut inverse = Matrix3::zeros();
    for _ in 0..10 {
        let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
        for i in 0..n {
            let (j, weight) = gls_row(w, i, yaw);
            let r = residual(i, yaw, &t);
            h += j.transpose() * weight * j;
            g += j.transpose() * weight * r;
        }
        inverse = h.try_inverse()?;
        let step = -(inverse * g);
        yaw = wrap(yaw + step[0]);
        t += Vector2::new(step[1], step[2]);
        if step.norm() < 1e-13 {
            break;
        }
    }
    let chi2: f64 = (0..n)
        .map(|i| {
            let (_, weight) = gls_row(w, i, yaw);
            let r = residual(i, yaw, &t);
            r.dot(&(weight * r))
        })
        .sum();
    let variance = inverse[(0, 0)];
    (variance.is_finite() && variance > 0.0).then_some(PositionYaw {
        yaw,
        chi2,
        inverse_information: inverse,
    })
}

/// Uncertainty of the head-marker position the correction gives.
#[derive(Clone, Copy)]
struct PositionUncertainty {
    std_error_m: f64,
    axes_m: [f64; 3],
    dof: f64,
}

/// The correction maps the mean virtual head marker onto the mean real one
/// exactly (`t = p̄_real − R·p̄_virtual`), so its position error there is the
/// error of `p̄_real`: `Σ_ij Σ_ij / n²` with the errors the samples share
/// (see [`estimate_yaw`]), its model scale checked against the 3-D
/// residuals as there, with `E[χ²]` (3n − 4 for independent samples: ψ and
/// t fitted). Without a model: the residuals' own covariance over n, with
/// n − 1 degrees of freedom.
fn position_uncertainty(
    w: &Work,
    config: &CalibrationConfig,
    correction: &Pose,
    prior_dof: f64,
    model: bool,
) -> Option<PositionUncertainty> {
    let n = w.kept_real.len();
    let nf = n as f64;
    let residual = |i: usize| w.kept_real[i] - correction.transform_point(&w.kept_virt[i]);
    let block = |c: &Matrix6<f64>| -> Matrix3<f64> { c.fixed_view::<3, 3>(3, 3).into() };
    let (covariance, dof) = if model {
        // Row sums R_i = Σ_j Σ_ij and the mean's covariance Q = Σ_i R_i / n².
        let (mut q, mut q_independent, mut chi2) = (Matrix3::zeros(), Matrix3::zeros(), 0.0);
        let row = |i: usize| {
            let mut r = block(&w.covariances[i]);
            for j in (0..n).filter(|&j| j != i) {
                r += block(&cross(w, config, i, j));
            }
            r
        };
        for i in 0..n {
            q += row(i);
            // What the spread can see (see `scale_variance`).
            q_independent += block(&w.covariances[i]) - block(&own_shared(w, i));
            let r = residual(i);
            chi2 += block(&w.covariances[i])
                .try_inverse()
                .map_or(0.0, |inv| r.dot(&(inv * r)));
        }
        q /= nf * nf;
        q_independent /= nf * nf;
        let mut expected = -1.0;
        for i in 0..n {
            let Some(inv) = block(&w.covariances[i]).try_inverse() else {
                continue;
            };
            expected += 3.0 - 2.0 / nf * (inv * row(i)).trace() + (inv * q).trace();
        }
        let dof = prior_dof + expected.max(0.0);
        let scale = (prior_dof + chi2) / dof;
        let covariance = q_independent * scale + (q - q_independent);
        (
            covariance,
            scaled_dof(scale, q_independent.trace(), covariance.trace(), dof),
        )
    } else {
        if n < 2 {
            return None;
        }
        let mut sum = Matrix3::zeros();
        for i in 0..n {
            let r = residual(i);
            sum += r * r.transpose();
        }
        (sum / (nf * (nf - 1.0)), nf - 1.0)
    };
    if !(dof > 0.0) {
        return None;
    }
    let largest = covariance.symmetric_eigenvalues().max();
    let d = covariance.diagonal();
    Some(PositionUncertainty {
        std_error_m: largest.max(0.0).sqrt(),
        axes_m: [d.x.sqrt(), d.y.sqrt(), d.z.sqrt()],
        dof,
    })
}

#[cfg(test)]
#[path = "method_tests.rs"]
mod tests;
