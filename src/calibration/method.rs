//! The rig correction from a set of samples (DESIGN §5).

use super::{CalibrationConfig, CalibrationError, Method, Sample};
use crate::geometry::{
    align_yaw, mean_markley, mean_position, mean_robust, mean_sign_aligned, restrict_y, tilt_of,
    up_axis_tilt_deg, yaw_of, yaw_rotation, GeometryError, Pose,
};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Outliers are inputs further than `K_MAD · 1.4826 · MAD` from the robust centre.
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
}

impl QualityWarnings {
    pub fn any(&self) -> bool {
        self.large_tilt_discarded
            || self.precision_not_reached
            || self.many_outliers
            || self.table_marker_tilted
            || self.levelling_not_applied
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
    /// Standard error of the final yaw (deg).
    pub yaw_std_error_deg: f64,
    /// Standard error of the final position (mm).
    pub position_std_error_mm: f64,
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
}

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
pub fn calibrate(
    config: &CalibrationConfig,
    samples: &[Sample],
) -> Result<CalibrationResult, CalibrationError> {
    config.validate()?;
    let needed = 1;
    if samples.len() < needed {
        return Err(CalibrationError::NotEnoughSamples {
            needed,
            got: samples.len(),
        });
    }
    for (i, s) in samples.iter().enumerate() {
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
    let resolved = resolve_ambiguities(config, samples)?;
    let samples = &resolved[..];
    match config.method {
        Method::WorldYaw => world_yaw(config, samples, true),
        Method::Full => world_yaw(config, samples, false),
        Method::Paper => paper(config, samples),
    }
}

/// Picks, in each sample, the planar solution of each marker that agrees with
/// everything else, and returns the samples with the alternatives consumed.
///
/// - Table marker: the camera stands on a tripod, so `camera_from_table_marker`
///   is the same in every sample; the solution closer to the geodesic median of
///   the best solutions wins.
/// - Head marker: the correction is a yaw, which leaves the direction of gravity
///   in the head marker's frame unchanged; the solution whose "up" agrees best with
///   the VR tracking's wins. A pitched head no longer relies on the marker's own,
///   ambiguous tilt.
pub fn resolve_ambiguities(
    config: &CalibrationConfig,
    samples: &[Sample],
) -> Result<Vec<Sample>, CalibrationError> {
    let mut out = samples.to_vec();
    if out.iter().any(|s| s.camera_from_table_marker_alt.is_some()) {
        let best: Vec<UnitQuaternion<f64>> = out
            .iter()
            .map(|s| s.camera_from_table_marker.rotation)
            .collect();
        let centre = mean_robust(&best, K_MAD, ROTATION_FLOOR_RAD)?.median;
        for s in &mut out {
            if let Some(alt) = s.camera_from_table_marker_alt.take() {
                if alt.rotation.angle_to(&centre)
                    < s.camera_from_table_marker.rotation.angle_to(&centre)
                {
                    s.camera_from_table_marker = alt;
                }
            }
        }
    }
    let up_in = |world_from_marker: &Pose| world_from_marker.rotation.inverse() * Vector3::y();
    for s in &mut out {
        if let Some(alt) = s.camera_from_head_marker_alt.take() {
            let up_virtual = up_in(&s.world_from_virtual_head_marker(config, &s.world_from_rig));
            let up_best = up_in(&s.world_from_real_head_marker(config));
            let alternative = Sample {
                camera_from_head_marker: alt,
                ..*s
            };
            let up_alt = up_in(&alternative.world_from_real_head_marker(config));
            if up_alt.angle(&up_virtual) < up_best.angle(&up_virtual) {
                s.camera_from_head_marker = alt;
            }
        }
    }
    Ok(out)
}

struct Branches {
    real: Vec<Pose>,
    /// With the reference rig, so that `C_i = real_i · virtual_i⁻¹` is one constant
    /// correction of the reference rig even if the rig moved between samples.
    virtual_ref: Vec<Pose>,
    world_from_rig_ref: Pose,
}

fn branches(config: &CalibrationConfig, samples: &[Sample]) -> Branches {
    let world_from_rig_ref = samples[samples.len() - 1].world_from_rig;
    Branches {
        real: samples
            .iter()
            .map(|s| s.world_from_real_head_marker(config))
            .collect(),
        virtual_ref: samples
            .iter()
            .map(|s| s.world_from_virtual_head_marker(config, &world_from_rig_ref))
            .collect(),
        world_from_rig_ref,
    }
}

/// Rejects position outliers given a rotation: residuals beyond k·MAD of
/// `real − (R·virtual + t)`, with t the mean over the current inliers.
fn position_inliers(
    rotation: &UnitQuaternion<f64>,
    real: &[Vector3<f64>],
    virt: &[Vector3<f64>],
    inliers: &mut [bool],
) -> Result<(), CalibrationError> {
    let t = translation_given_rotation(rotation, real, virt, inliers)?;
    let residuals: Vec<f64> = real
        .iter()
        .zip(virt)
        .map(|(b, a)| (b - (rotation * a + t)).norm())
        .collect();
    let kept: Vec<f64> = residuals
        .iter()
        .zip(inliers.iter())
        .filter(|(_, &ok)| ok)
        .map(|(r, _)| *r)
        .collect();
    let med = crate::geometry::median_of(&kept);
    let dev: Vec<f64> = kept.iter().map(|r| (r - med).abs()).collect();
    let mad = crate::geometry::median_of(&dev);
    let threshold = med + (K_MAD * 1.4826 * mad).max(POSITION_FLOOR_M);
    for (ok, r) in inliers.iter_mut().zip(&residuals) {
        *ok = *ok && *r <= threshold;
    }
    Ok(())
}

/// `t = mean(real) − R · mean(virtual)`: least squares given the rotation.
fn translation_given_rotation(
    rotation: &UnitQuaternion<f64>,
    real: &[Vector3<f64>],
    virt: &[Vector3<f64>],
    inliers: &[bool],
) -> Result<Vector3<f64>, CalibrationError> {
    let w: Vec<f64> = inliers.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
    let b = mean_position(real, Some(&w))?;
    let a = mean_position(virt, Some(&w))?;
    Ok(b - rotation * a)
}

fn select<T: Copy>(v: &[T], inliers: &[bool]) -> Vec<T> {
    v.iter()
        .zip(inliers)
        .filter(|(_, &ok)| ok)
        .map(|(x, _)| *x)
        .collect()
}

/// `world-yaw` (restrict = true) and `full` (restrict = false).
fn world_yaw(
    config: &CalibrationConfig,
    samples: &[Sample],
    restrict: bool,
) -> Result<CalibrationResult, CalibrationError> {
    let b = branches(config, samples);
    let n = samples.len();
    let corrections: Vec<UnitQuaternion<f64>> = b
        .real
        .iter()
        .zip(&b.virtual_ref)
        .map(|(r, v)| r.rotation * v.rotation.inverse())
        .collect();
    let p_real: Vec<Vector3<f64>> = b.real.iter().map(|p| p.translation).collect();
    let p_virt: Vec<Vector3<f64>> = b.virtual_ref.iter().map(|p| p.translation).collect();

    // 1. Rotation outliers (a flipped marker pose) against the geodesic median.
    let robust = mean_robust(&corrections, K_MAD, ROTATION_FLOOR_RAD)?;
    let mut inliers = robust.inliers.clone();
    // 2. Position outliers given the robust rotation (restricted or not).
    let provisional = if restrict {
        restrict_y(&robust.mean)?
    } else {
        robust.mean
    };
    position_inliers(&provisional, &p_real, &p_virt, &mut inliers)?;
    let used = inliers.iter().filter(|&&b| b).count();
    if used == 0 {
        return Err(CalibrationError::NotEnoughSamples { needed: 1, got: 0 });
    }

    let kept_corrections = select(&corrections, &inliers);
    let mean_rotation = mean_markley(&kept_corrections, None)?;
    let discarded_tilt_deg = tilt_of(&mean_rotation)?.to_degrees();
    let kept_real = select(&p_real, &inliers);
    let kept_virt = select(&p_virt, &inliers);

    // Per-sample yaw of each correction, relative to the mean's yaw, for the spread.
    let yaw_rot = yaw_of(&mean_rotation)?;
    let per_sample: Vec<f64> = kept_corrections
        .iter()
        .map(|q| yaw_of(q).map(|y| wrap(y - yaw_rot)))
        .collect::<Result<_, GeometryError>>()?;
    let spread = if per_sample.len() > 1 {
        let m = per_sample.iter().sum::<f64>() / per_sample.len() as f64;
        (per_sample.iter().map(|d| (d - m).powi(2)).sum::<f64>() / (per_sample.len() - 1) as f64)
            .sqrt()
    } else {
        0.0
    };
    let var_rot = spread * spread / used as f64;

    // 3. Yaw from the head trajectory, combined by inverse variance.
    let mut yaw_from_positions = None;
    let mut head_motion = 0.0;
    let (yaw, yaw_se) = match align_yaw(&kept_virt, &kept_real, None) {
        Ok(fit) => {
            head_motion = fit.horizontal_spread;
            if restrict
                && fit.horizontal_spread >= MIN_HEAD_SPREAD_M
                && fit.yaw_std_error.is_finite()
            {
                yaw_from_positions = Some(fit.yaw);
                let var_pos = fit.yaw_std_error.powi(2);
                let d = wrap(fit.yaw - yaw_rot);
                if var_rot + var_pos > 0.0 {
                    let w_pos = var_rot / (var_rot + var_pos);
                    let var = var_rot * var_pos / (var_rot + var_pos);
                    (wrap(yaw_rot + w_pos * d), var.sqrt())
                } else {
                    (yaw_rot, 0.0)
                }
            } else {
                (yaw_rot, var_rot.sqrt())
            }
        }
        Err(_) => (yaw_rot, var_rot.sqrt()),
    };

    let rotation = if restrict {
        yaw_rotation(yaw)
    } else {
        mean_rotation
    };
    let translation = translation_given_rotation(&rotation, &p_real, &p_virt, &inliers)?;
    let correction = Pose::new(rotation, translation);
    let world_from_rig = correction * b.world_from_rig_ref;

    let residuals: Vec<f64> = kept_real
        .iter()
        .zip(&kept_virt)
        .map(|(r, v)| (r - correction.transform_point(v)).norm())
        .collect();
    let residual_rms = rms(residuals.iter().copied());
    Ok(CalibrationResult {
        world_from_rig,
        quality: Quality {
            samples_used: used,
            samples_rejected: n - used,
            position_residual_rms_mm: residual_rms * 1e3,
            yaw_spread_deg: spread.to_degrees(),
            yaw_std_error_deg: yaw_se.to_degrees(),
            position_std_error_mm: residual_rms / (used as f64).sqrt() * 1e3,
            discarded_tilt_deg: if restrict { discarded_tilt_deg } else { 0.0 },
            floor_tilt_deg: up_axis_tilt_deg(
                &b.world_from_rig_ref.rotation,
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
) -> Result<CalibrationResult, CalibrationError> {
    let n = samples.len();
    let reference = &samples[n - 1];
    let real: Vec<Pose> = samples
        .iter()
        .map(|s| s.world_from_real_head_marker(config))
        .collect();
    let virt: Vec<Pose> = samples
        .iter()
        .map(|s| s.world_from_virtual_head_marker(config, &s.world_from_rig))
        .collect();
    let d: Vec<Pose> = virt
        .iter()
        .zip(&real)
        .map(|(v, r)| v.inverse() * *r)
        .collect();
    let d_rotations: Vec<UnitQuaternion<f64>> = d.iter().map(|p| p.rotation).collect();
    let d_positions: Vec<Vector3<f64>> = d.iter().map(|p| p.translation).collect();
    let d_mean_rotation = mean_sign_aligned(&d_rotations, None)?;
    let d_restricted = Pose::new(
        restrict_y(&d_mean_rotation)?,
        mean_position(&d_positions, None)?,
    );
    let world_from_virtual_ref =
        reference.world_from_virtual_head_marker(config, &reference.world_from_rig);
    let world_from_rig = world_from_virtual_ref
        * d_restricted
        * config.center_eye_from_head_marker.inverse()
        * reference.rig_from_center_eye.inverse();

    let per_sample: Vec<f64> = d_rotations
        .iter()
        .map(|q| yaw_of(q).map(|y| wrap(y - yaw_of(&d_mean_rotation).unwrap_or(0.0))))
        .collect::<Result<_, GeometryError>>()?;
    let spread = if n > 1 {
        let m = per_sample.iter().sum::<f64>() / n as f64;
        (per_sample.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    let residual_rms = rms(samples.iter().zip(&real).map(|(s, r)| {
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
            yaw_std_error_deg: spread.to_degrees() / (n as f64).sqrt(),
            position_std_error_mm: residual_rms / (n as f64).sqrt() * 1e3,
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
