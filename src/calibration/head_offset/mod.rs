//! The head-offset procedure (issue 15): measures the head marker's mounting
//! `center_eye_from_head_marker` and the camera's latency from a few seconds
//! of the head turning and nodding in front of the fixed camera, with the rig
//! fixed. Per frame `camera_from_head_marker_i = camera_from_rig ·
//! rig_from_center_eye(t_i − latency) · center_eye_from_head_marker`: the
//! robot-world/hand-eye problem AX = ZB with a time offset.
//!
//! Pure Rust on the corners and the VR poses: no OpenCV, no raw pointers.

mod model;
mod procedure;
mod solve;
mod track;

pub use model::{
    HeadMarkerView, HeadOffsetError, HeadOffsetOptions, HeadOffsetRejections, HeadOffsetResult,
    HeadPose, MotionCoverage,
};
pub use procedure::{HeadOffsetProblem, HeadOffsetProcedure, HeadOffsetState, HeadOffsetStatus};
pub use track::motion_coverage;

use solve::{median, Problem, PARAMETERS};
use track::{check_coverage, HeadTrack};

/// Rounds of refinement and outlier rejection.
const MAX_ROUNDS: usize = 4;

/// Estimates the mounting and the latency from the head marker's `views` and
/// the VR head track `poses` (both in time order).
pub fn estimate_head_offset(
    views: &[HeadMarkerView],
    poses: &[HeadPose],
    options: &HeadOffsetOptions,
) -> Result<HeadOffsetResult, HeadOffsetError> {
    options
        .intrinsics
        .validate()
        .map_err(|e| HeadOffsetError::InvalidInput(format!("camera intrinsics: {e}")))?;
    if !(options.marker_size_m.is_finite() && options.marker_size_m > 0.0) {
        return Err(HeadOffsetError::InvalidInput(format!(
            "head marker size {} m must be a positive number",
            options.marker_size_m
        )));
    }
    // The configuration's own range for a camera latency: the search below
    // takes one step per 2 ms of it, so an unbounded range is unbounded work.
    for v in [options.latency_min_us, options.latency_max_us] {
        if !(0..=2_000_000).contains(&v) {
            return Err(HeadOffsetError::InvalidInput(format!(
                "latency bound {v} µs must be between 0 and 2 s"
            )));
        }
    }
    if options.latency_max_us < options.latency_min_us {
        return Err(HeadOffsetError::InvalidInput(format!(
            "latency range {} to {} µs is empty",
            options.latency_min_us, options.latency_max_us
        )));
    }
    for (i, v) in views.iter().enumerate() {
        let finite = v
            .corners_px
            .iter()
            .all(|c| c.x.is_finite() && c.y.is_finite())
            && v.camera_from_head_marker.is_finite()
            && v.alternative.is_none_or(|a| a.is_finite());
        if !finite {
            return Err(HeadOffsetError::InvalidInput(format!(
                "head-marker view {i} (at {} µs) contains NaN or infinity",
                v.timestamp_us
            )));
        }
        if i > 0 && v.timestamp_us < views[i - 1].timestamp_us {
            return Err(HeadOffsetError::InvalidInput(format!(
                "head-marker view {i} (at {} µs) is older than the one before it",
                v.timestamp_us
            )));
        }
    }
    let track = HeadTrack::new(poses)?;
    let problem = Problem {
        views,
        track: &track,
        options,
    };

    // The motion first: with one rotation axis nothing below is determined.
    let middle = 0.5 * (options.latency_min_us as f64 + options.latency_max_us as f64);
    let rotations: Vec<_> = (0..views.len())
        .filter_map(|i| {
            problem
                .head_at(i, middle)
                .or_else(|| problem.head_at(i, 0.0))
        })
        .map(|p| p.rotation)
        .collect();
    let (motion, first_axis) = motion_coverage(&rotations, options);
    if rotations.len() < options.min_views {
        return Err(HeadOffsetError::NotEnoughViews {
            needed: options.min_views,
            got: rotations.len(),
        });
    }
    check_coverage(&motion, &first_axis, options)?;

    let latency = problem.search_latency();
    let mut used: Vec<usize> = (0..views.len())
        .filter(|&i| problem.head_at(i, latency).is_some())
        .collect();
    if used.len() < options.min_views {
        return Err(HeadOffsetError::NotEnoughViews {
            needed: options.min_views,
            got: used.len(),
        });
    }

    // Closed form, then each view's planar solution chosen against it, and
    // views far off the start (flips without an alternative) left out of the next one.
    let mut choice = vec![0u8; views.len()];
    let mut start_set = used.clone();
    let mut start = None;
    for _ in 0..3 {
        let Some(u) = problem.closed_form(latency, &start_set, &choice) else {
            break;
        };
        start = Some(u);
        let mut errors = Vec::with_capacity(used.len());
        for &i in &used {
            let best = problem.rotation_residual(&u, i, 0).unwrap_or(f64::INFINITY);
            let alt = problem.rotation_residual(&u, i, 1).unwrap_or(f64::INFINITY);
            choice[i] = u8::from(alt < best);
            errors.push((i, best.min(alt)));
        }
        let mut sorted: Vec<f64> = errors.iter().map(|e| e.1).collect();
        let limit = (3.0 * median(&mut sorted)).max(2f64.to_radians());
        start_set = errors
            .iter()
            .filter(|e| e.1 <= limit)
            .map(|e| e.0)
            .collect();
    }
    let mut u = start.ok_or_else(|| {
        HeadOffsetError::Degenerate(
            "the closed-form start found no rotation (too little motion)".into(),
        )
    })?;
    let alternatives_chosen = used.iter().filter(|&&i| choice[i] == 1).count();

    // Joint refinement; views far beyond the typical corner residual are outliers.
    let mut jtj = None;
    for _ in 0..MAX_ROUNDS {
        // A view the current model does not project (no VR pose at this
        // latency, behind the camera) cannot enter the sum; counted below.
        used.retain(|&i| problem.residuals(&u, i).is_some());
        if used.len() < options.min_views {
            return Err(HeadOffsetError::NotEnoughViews {
                needed: options.min_views,
                got: used.len(),
            });
        }
        let (refined, information) = problem.refine(u, &used).ok_or_else(|| {
            HeadOffsetError::Degenerate("the refinement left a view behind the camera".into())
        })?;
        u = refined;
        jtj = Some(information);
        let mut rms: Vec<(usize, f64)> = used
            .iter()
            .filter_map(|&i| {
                let r = problem.residuals(&u, i)?;
                Some((i, (r.iter().map(|e| e * e).sum::<f64>() / 4.0).sqrt()))
            })
            .collect();
        let mut values: Vec<f64> = rms.iter().map(|r| r.1).collect();
        let limit = (options.outlier_factor * median(&mut values)).max(options.outlier_floor_px);
        rms.retain(|r| r.1 <= limit);
        if rms.len() == used.len() {
            break;
        }
        used = rms.into_iter().map(|r| r.0).collect();
        if used.len() < options.min_views {
            return Err(HeadOffsetError::NotEnoughViews {
                needed: options.min_views,
                got: used.len(),
            });
        }
        jtj = None;
    }
    let jtj = match jtj {
        Some(j) => j,
        None => problem
            .refine(u, &used)
            .map(|(r, j)| {
                u = r;
                j
            })
            .ok_or_else(|| HeadOffsetError::Degenerate("the final refinement failed".into()))?,
    };

    // Every view not used, by reason.
    let mut rejected = model::HeadOffsetRejections::default();
    for i in 0..views.len() {
        if used.binary_search(&i).is_ok() {
            continue;
        }
        if problem.head_at(i, u.latency_us).is_none() {
            rejected.no_vr_pose += 1;
        } else if problem.residuals(&u, i).is_none() {
            rejected.degenerate += 1;
        } else {
            rejected.outlier += 1;
        }
    }

    // Statistics: σ² from the residuals, covariance σ² (JᵀJ)⁻¹.
    let (mut ssr, mut ssr_mm) = (0.0, 0.0);
    for &i in &used {
        let r = problem.residuals(&u, i).expect("used views project");
        let s: f64 = r.iter().map(|e| e * e).sum();
        ssr += s;
        ssr_mm += s * problem.metres_per_px(&u, i).unwrap_or(0.0).powi(2) * 1e6;
    }
    let m = 8 * used.len();
    let dof = (m - PARAMETERS) as f64;
    let sigma2 = ssr / dof;
    let scale: Vec<f64> = (0..PARAMETERS)
        .map(|k| 1.0 / jtj[(k, k)].max(1e-300).sqrt())
        .collect();
    let scaled = nalgebra::DMatrix::from_fn(PARAMETERS, PARAMETERS, |a, b| {
        jtj[(a, b)] * scale[a] * scale[b]
    });
    let eig = scaled.clone().symmetric_eigen();
    let (lmin, lmax) = eig
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let condition_number = if lmin > 0.0 {
        lmax / lmin
    } else {
        f64::INFINITY
    };
    let covariance = jtj
        .clone()
        .try_inverse()
        .filter(|c| c.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            HeadOffsetError::Degenerate(
                "the normal matrix is singular: the motion does not determine the offset (turn and nod)".into(),
            )
        })?
        * sigma2;
    let se = |k: usize| covariance[(k, k)].max(0.0).sqrt();
    let latency_us = u.latency_us;
    Ok(HeadOffsetResult {
        center_eye_from_head_marker: u.center_eye_from_head_marker,
        camera_from_rig: u.camera_from_rig,
        camera_latency_us: latency_us.round() as i64,
        position_std_error_mm: [se(9) * 1e3, se(10) * 1e3, se(11) * 1e3],
        rotation_std_error_deg: [se(6).to_degrees(), se(7).to_degrees(), se(8).to_degrees()],
        latency_std_error_us: se(12) * 1e3,
        samples_used: used.len(),
        samples_rejected: rejected.total(),
        rejected,
        alternatives_chosen,
        residual_rms_px: (ssr / (4 * used.len()) as f64).sqrt(),
        residual_rms_mm: (ssr_mm / (4 * used.len()) as f64).sqrt(),
        corner_sigma_px: sigma2.sqrt(),
        condition_number,
        motion,
    })
}

#[cfg(test)]
mod tests;
