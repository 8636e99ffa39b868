//! The VR head track sampled at any instant, and how much the head rotated.

use super::model::{HeadOffsetError, HeadOffsetOptions, HeadPose, MotionCoverage};
use crate::geometry::Pose;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Two VR poses further apart than this are not interpolated between (µs),
/// as in the calibration session.
const MAX_GAP_US: f64 = 100_000.0;

/// `rig_from_center_eye` over time, sorted by timestamp.
pub struct HeadTrack<'a> {
    poses: &'a [HeadPose],
}

impl<'a> HeadTrack<'a> {
    /// Checks that the poses are finite and in time order.
    pub fn new(poses: &'a [HeadPose]) -> Result<Self, HeadOffsetError> {
        for (i, p) in poses.iter().enumerate() {
            if !p.rig_from_center_eye.is_finite() {
                return Err(HeadOffsetError::InvalidInput(format!(
                    "VR pose {i} (at {} µs) contains NaN or infinity",
                    p.timestamp_us
                )));
            }
            if i > 0 && p.timestamp_us < poses[i - 1].timestamp_us {
                return Err(HeadOffsetError::InvalidInput(format!(
                    "VR pose {i} (at {} µs) is older than the one before it",
                    p.timestamp_us
                )));
            }
        }
        Ok(HeadTrack { poses })
    }

    /// Lerp / slerp at `t_us` (fractional µs); `None` outside the span or in a gap.
    pub fn at(&self, t_us: f64) -> Option<Pose> {
        let (first, last) = (self.poses.first()?, self.poses.last()?);
        if !(t_us >= first.timestamp_us as f64 && t_us <= last.timestamp_us as f64) {
            return None;
        }
        let i = self
            .poses
            .partition_point(|p| (p.timestamp_us as f64) < t_us);
        let b = &self.poses[i];
        if i == 0 || b.timestamp_us as f64 == t_us {
            return Some(b.rig_from_center_eye);
        }
        let a = &self.poses[i - 1];
        // Widened: poses at INT64_MIN and INT64_MAX are a gap, not a wrap.
        let span = (i128::from(b.timestamp_us) - i128::from(a.timestamp_us)) as f64;
        if span > MAX_GAP_US {
            return None;
        }
        let s = (t_us - a.timestamp_us as f64) / span;
        let (pa, pb) = (a.rig_from_center_eye, b.rig_from_center_eye);
        Some(Pose::new(
            pa.rotation.slerp(&pb.rotation, s),
            pa.translation.lerp(&pb.translation, s),
        ))
    }
}

/// The rotation nearest (chordally) to the sum of the matrices: `U diag(1, 1, det) Vᵀ`.
pub fn project_to_rotation(m: &Matrix3<f64>) -> Option<UnitQuaternion<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(r),
    ))
}

/// How the head rotated over `rotations` (rig_from_center_eye), in its own frame.
pub fn motion_coverage(
    rotations: &[UnitQuaternion<f64>],
    options: &HeadOffsetOptions,
) -> (MotionCoverage, Vector3<f64>) {
    let none = MotionCoverage {
        turn_range_deg: 0.0,
        nod_range_deg: 0.0,
        first_axis_rms_deg: 0.0,
        second_axis_rms_deg: 0.0,
        fraction: 0.0,
    };
    if rotations.is_empty() {
        return (none, Vector3::y());
    }
    let sum: Matrix3<f64> = rotations
        .iter()
        .map(|q| *q.to_rotation_matrix().matrix())
        .sum();
    let Some(mean) = project_to_rotation(&sum) else {
        return (none, Vector3::y());
    };
    let mut scatter = Matrix3::zeros();
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for q in rotations {
        // In the head's own (mean) frame: +Y is turning, +X nodding.
        let w = (mean.inverse() * q).scaled_axis();
        scatter += w * w.transpose();
        lo = lo.inf(&w);
        hi = hi.sup(&w);
    }
    scatter /= rotations.len() as f64;
    let eig = scatter.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let rms = |k: usize| eig.eigenvalues[order[k]].max(0.0).sqrt().to_degrees();
    let (first, second) = (rms(0), rms(1));
    let fraction = (first / options.min_first_axis_rms_deg)
        .min(second / options.min_second_axis_rms_deg)
        .clamp(0.0, 1.0);
    (
        MotionCoverage {
            turn_range_deg: (hi.y - lo.y).max(0.0).to_degrees(),
            nod_range_deg: (hi.x - lo.x).max(0.0).to_degrees(),
            first_axis_rms_deg: first,
            second_axis_rms_deg: second,
            fraction,
        },
        eig.eigenvectors.column(order[0]).into_owned(),
    )
}

/// Refuses motion about one axis only, naming what to add.
pub fn check_coverage(
    coverage: &MotionCoverage,
    first_axis: &Vector3<f64>,
    options: &HeadOffsetOptions,
) -> Result<(), HeadOffsetError> {
    if coverage.first_axis_rms_deg < options.min_first_axis_rms_deg {
        return Err(HeadOffsetError::MissingMotion(format!(
            "the head hardly rotated ({:.1}° RMS, at least {:.1}° needed): turn your head left and right \
             and nod it up and down while facing the camera",
            coverage.first_axis_rms_deg, options.min_first_axis_rms_deg
        )));
    }
    if coverage.second_axis_rms_deg < options.min_second_axis_rms_deg {
        let missing = if first_axis.y.abs() > 0.8 {
            "the head only turned (about its vertical axis): nod as well as turn"
        } else if first_axis.x.abs() > 0.8 {
            "the head only nodded (about its left-right axis): turn as well as nod"
        } else {
            "the head rotated about one axis only: turn as well as nod"
        };
        return Err(HeadOffsetError::MissingMotion(format!(
            "{missing} — with rotation about one axis the marker's offset along that axis cannot be \
             measured ({:.1}° RMS about a second axis, at least {:.1}° needed; turned {:.0}°, nodded {:.0}° peak to peak)",
            coverage.second_axis_rms_deg,
            options.min_second_axis_rms_deg,
            coverage.turn_range_deg,
            coverage.nod_range_deg
        )));
    }
    Ok(())
}
