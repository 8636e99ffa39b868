//! The Levenberg–Marquardt driver: pixels, start, iterations, refusal checks.

use super::mapping::{apply, corners_of, image_to_marker, mapping_params, marker_to_image, Frame};
use super::model::{evaluate, normal_equations, white_mask, Normal};
use super::{
    FitFailure, Px, TemplateFit, TemplateScratch, BLACK, GAMMA, GAMMA_RANGE, HUBER_K,
    MAX_ITERATIONS, MAX_OUTLIER_FRACTION, NP, OUTLIER_SIGMAS, ROI_QUIET_CELLS, SIGMA,
    SIGMA_RANGE_PX, STEP_TOLERANCE_PX, TEMPLATE_MIN_CELL_PX, V2, WHITE,
};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use crate::vision::refine::Lens;
use crate::vision::MarkerPattern;
use nalgebra::{SMatrix, SVector, Vector3};

pub(super) fn fit<const NB: usize>(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    seed_px: &[V2; 4],
    pattern: &MarkerPattern,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<TemplateFit, FitFailure> {
    let n = pattern.cells as f64;
    let lens = Lens::new(intrinsics);
    let seed_u = seed_px.map(|c| lens.undistort(c));
    let side = (0..4)
        .map(|k| (seed_u[(k + 1) % 4] - seed_u[k]).norm())
        .fold(f64::INFINITY, f64::min);
    let cell_px = side / n;
    if !(cell_px >= TEMPLATE_MIN_CELL_PX) {
        return Err(FitFailure::TooSmall(cell_px));
    }
    let g0 = image_to_marker(&seed_u, n).ok_or(FitFailure::Degenerate)?;
    let h0 = marker_to_image(&seed_u, n).ok_or(FitFailure::Degenerate)?;

    // The pixels: every pixel centre inside the quiet zone's outer edge.
    let reach = ROI_QUIET_CELLS;
    let outer = [
        (-reach, -reach),
        (n + reach, -reach),
        (n + reach, n + reach),
        (-reach, n + reach),
    ]
    .map(|(u, v)| {
        let w = h0 * Vector3::new(u, v, 1.0);
        lens.distort(V2::new(w.x / w.z, w.y / w.z))
    });
    let (mut x0, mut y0, mut x1, mut y1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &outer {
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    if !(x0 >= 0.0
        && y0 >= 0.0
        && x1 <= (image.width - 1) as f64
        && y1 <= (image.height - 1) as f64)
    {
        return Err(FitFailure::LeavesImage);
    }
    // Pixels are fitted in coordinates centred on the marker and scaled by
    // its side, so that the mapping's 8 parameters are of similar size.
    let centre = seed_u.iter().sum::<V2>() / 4.0;
    let width = side.max(1.0);
    let frame = Frame { centre, width };
    let mask = white_mask::<NB>(pattern);
    let pixels = &mut scratch.pixels;
    pixels.clear();
    let w = image.width as usize;
    for y in (y0.ceil() as usize)..=(y1.floor() as usize) {
        for x in (x0.ceil() as usize)..=(x1.floor() as usize) {
            let p = lens.undistort(V2::new(x as f64, y as f64));
            let (u, v, _) = apply(&g0, &p);
            // Written so that a NaN (an undistortion that failed) is skipped too.
            if !(u >= -reach && v >= -reach && u <= n + reach && v <= n + reach) {
                continue;
            }
            pixels.push(Px {
                p: frame.to_local(p),
                value: image.pixels[y * w + x] as f64,
            });
        }
    }
    let count = pixels.len();
    if count < 4 * NP {
        return Err(FitFailure::TooFewPixels(count));
    }

    // Start: the seed's mapping, σ 0.8 px, and the levels by linear least squares.
    let seed_local = seed_u.map(|c| frame.to_local(c));
    let mut params = SVector::<f64, NP>::zeros();
    let g_seed = image_to_marker(&seed_local, n)
        .filter(|g| g[(2, 2)].abs() > 1e-12)
        .ok_or(FitFailure::Degenerate)?;
    params
        .fixed_rows_mut::<8>(0)
        .copy_from_slice(&mapping_params(&g_seed));
    params[SIGMA] = 0.8;
    params[GAMMA] = 1.0;
    scratch.weights.clear();
    scratch.weights.resize(count, 1.0);
    let degenerate = || FitFailure::Degenerate;
    {
        // Levels only: a linear solve at the seed geometry.
        evaluate::<NB>(scratch, &mask, &params, &frame, true).ok_or_else(degenerate)?;
        let nrm = normal_equations(scratch);
        let mut a = SMatrix::<f64, 10, 10>::zeros();
        let mut g = SVector::<f64, 10>::zeros();
        for r in 0..10 {
            g[r] = nrm.g[BLACK + r];
            for c in 0..10 {
                a[(r, c)] = nrm.a[(BLACK + r, BLACK + c)];
            }
            a[(r, r)] += 1e-9 * (1.0 + a[(r, r)]);
        }
        let delta = a.cholesky().ok_or_else(degenerate)?.solve(&g);
        for r in 0..10 {
            params[BLACK + r] += delta[r];
        }
    }
    // Residuals and Jacobian rows at the current parameters (left in the
    // scratch by the last evaluation, there) → Huber weights → normal equations.
    let refresh = |scratch: &mut TemplateScratch| -> Result<Normal, FitFailure> {
        update_weights(scratch)?;
        Ok(normal_equations(scratch))
    };
    evaluate::<NB>(scratch, &mask, &params, &frame, true).ok_or_else(degenerate)?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut current = refresh(scratch)?;
    // Whether the scratch holds the residuals at `params` (not a rejected trial's).
    let mut at_params = true;
    let mut converged = false;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let mut a = current.a;
        let trace = (0..NP).map(|i| a[(i, i)]).sum::<f64>() / NP as f64;
        for i in 0..NP {
            a[(i, i)] += lambda * a[(i, i)] + 1e-9 * trace;
        }
        let Some(chol) = a.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let delta = chol.solve(&current.g);
        let mut trial = params + delta;
        trial[SIGMA] = trial[SIGMA].abs().max(SIGMA_RANGE_PX.0 * 0.5);
        trial[GAMMA] = trial[GAMMA].clamp(0.5 * GAMMA_RANGE.0, 2.0 * GAMMA_RANGE.1);
        let step = match (
            corners_of(&params, n, &frame),
            corners_of(&trial, n, &frame),
        ) {
            (Some(a), Some(b)) => (0..4).map(|k| (a[k] - b[k]).norm()).fold(0.0, f64::max),
            _ => f64::INFINITY,
        };
        // With rows: when the step is taken, its normal equations need no
        // second evaluation of the model.
        let cost = evaluate::<NB>(scratch, &mask, &trial, &frame, true);
        at_params = false;
        match cost {
            Some(cost) if cost < current.cost => {
                params = trial;
                at_params = true;
                lambda = (lambda / 3.0).max(1e-7);
                current = refresh(scratch)?;
                if step < STEP_TOLERANCE_PX {
                    converged = true;
                    break;
                }
            }
            _ => {
                lambda *= 4.0;
                if step < STEP_TOLERANCE_PX || lambda > 1e8 {
                    converged = step < STEP_TOLERANCE_PX;
                    break;
                }
            }
        }
    }
    if !converged {
        return Err(FitFailure::NotConverged(iterations));
    }
    let corners_u = corners_of(&params, n, &frame).ok_or_else(degenerate)?;
    let sigma = params[SIGMA];
    if !(SIGMA_RANGE_PX.0..=SIGMA_RANGE_PX.1).contains(&sigma) {
        return Err(FitFailure::Blur(sigma));
    }
    let gamma = params[GAMMA];
    if !(GAMMA_RANGE.0..=GAMMA_RANGE.1).contains(&gamma) {
        return Err(FitFailure::Response(gamma));
    }
    let contrast = params[WHITE] - params[BLACK];
    if !(contrast >= 8.0) {
        return Err(FitFailure::NoContrast(contrast));
    }
    // Under half a cell: a fit one cell off would be a different registration.
    let limit = (0.4 * cell_px).max(0.5);
    for k in 0..4 {
        let moved = (corners_u[k] - seed_u[k]).norm();
        if !(moved <= limit) {
            return Err(FitFailure::MovedTooFar {
                corner: k,
                moved,
                limit,
            });
        }
    }
    if !at_params {
        evaluate::<NB>(scratch, &mask, &params, &frame, false).ok_or_else(degenerate)?;
    }
    let rms = (scratch.residuals.iter().map(|r| r * r).sum::<f64>() / count as f64).sqrt();
    // The model must explain the pixels: a narrower quiet zone than the
    // standard one cell, glare, or a view the model does not hold for leave
    // structured residuals, far above the noise, where they bias the corners
    // (measured: 0.02–0.14 px at residuals of 2.4–18 grey levels without noise).
    let scale = robust_scale(scratch).ok_or_else(degenerate)?;
    let outliers = scratch
        .residuals
        .iter()
        .filter(|r| r.abs() > OUTLIER_SIGMAS * scale)
        .count() as f64
        / count as f64;
    if !(outliers <= MAX_OUTLIER_FRACTION) {
        return Err(FitFailure::Misfit { outliers });
    }
    Ok(TemplateFit {
        corners_px: corners_u.map(|c| lens.distort(c)),
        blur_sigma_px: sigma,
        response_gamma: gamma,
        residual_rms: rms,
        outlier_fraction: outliers,
        contrast,
        iterations,
        pixels: count,
    })
}

/// The residuals' robust standard deviation (1.4826 × their median absolute
/// value, at least half a grey level: the quantisation).
fn robust_scale(scratch: &mut TemplateScratch) -> Option<f64> {
    let TemplateScratch {
        residuals, white, ..
    } = scratch;
    white.clear();
    white.extend(residuals.iter().map(|r| r.abs()));
    if white.is_empty() {
        return None;
    }
    let mid = white.len() / 2;
    let (_, median, _) = white.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some((1.4826 * *median).max(0.5))
}

/// Huber weights from the residuals at `params` (robust scale by the MAD).
fn update_weights(scratch: &mut TemplateScratch) -> Result<(), FitFailure> {
    let scale = robust_scale(scratch).ok_or(FitFailure::Degenerate)?;
    let TemplateScratch {
        residuals, weights, ..
    } = scratch;
    let limit = HUBER_K * scale;
    for (w, r) in weights.iter_mut().zip(residuals.iter()) {
        *w = if r.abs() <= limit {
            1.0
        } else {
            limit / r.abs()
        };
    }
    Ok(())
}
