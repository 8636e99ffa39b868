//! The Levenberg–Marquardt driver: pixels, start, iterations, refusal checks.

use super::mapping::{
    apply, corners_of, image_to_marker, mapping, mapping_params, marker_to_image, Frame,
};
use super::model::{evaluate, normal_equations, white_mask, Normal};
use super::{
    FitFailure, Px, TemplateFit, TemplateScratch, WarmStart, BLACK, GAMMA, GAMMA_RANGE, HUBER_K,
    MAX_ITERATIONS, MAX_OUTLIER_FRACTION, NP, OUTLIER_SIGMAS, OUTSIDE, ROI_QUIET_CELLS, SIGMA,
    SIGMA_RANGE_PX, STEP_TOLERANCE_PX, TEMPLATE_MIN_CELL_PX, V2, WHITE,
};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use crate::vision::refine::Lens;
use crate::vision::MarkerPattern;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

pub(super) fn fit<const NB: usize>(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    seed_px: &[V2; 4],
    pattern: &MarkerPattern,
    intrinsics: Option<&CameraIntrinsics>,
    warm: Option<&WarmStart>,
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
    if let Some(warm) = warm {
        // When it fails, the marker changed more than its seed showed: a cold start.
        if let Ok(fit) = warm_fit::<NB>(scratch, image, pattern, &lens, warm, &seed_u, cell_px, n) {
            return Ok(TemplateFit {
                warm_started: true,
                ..fit
            });
        }
    }
    // Pixels are fitted in coordinates centred on the marker and scaled by
    // its side, so that the mapping's 8 parameters are of similar size.
    let centre = seed_u.iter().sum::<V2>() / 4.0;
    let frame = Frame {
        centre,
        width: side.max(1.0),
    };
    let seed_local = seed_u.map(|c| frame.to_local(c));
    let g_seed = image_to_marker(&seed_local, n)
        .filter(|g| g[(2, 2)].abs() > 1e-12)
        .ok_or(FitFailure::Degenerate)?;
    two_passes::<NB>(
        scratch,
        image,
        pattern,
        &lens,
        frame,
        Start::Seed(g_seed),
        &seed_u,
        cell_px,
        n,
    )
}

/// [`two_passes`] from a previous frame's fit.
#[allow(clippy::too_many_arguments)]
fn warm_fit<const NB: usize>(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    pattern: &MarkerPattern,
    lens: &Lens,
    warm: &WarmStart,
    seed_u: &[V2; 4],
    cell_px: f64,
    n: f64,
) -> Result<TemplateFit, FitFailure> {
    let frame = Frame {
        centre: warm.centre,
        width: warm.width,
    };
    two_passes::<NB>(
        scratch,
        image,
        pattern,
        lens,
        frame,
        Start::Fit(warm.params),
        seed_u,
        cell_px,
        n,
    )
}

/// The fit (see the module docs) from `start`: pass 1 over the whole quiet
/// zone, pass 2 when a side's surround is cluttered.
#[allow(clippy::too_many_arguments)]
fn two_passes<const NB: usize>(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    pattern: &MarkerPattern,
    lens: &Lens,
    frame: Frame,
    start: Start,
    seed_u: &[V2; 4],
    cell_px: f64,
    n: f64,
) -> Result<TemplateFit, FitFailure> {
    let start_corners = match &start {
        Start::Seed(_) => *seed_u,
        Start::Fit(p) => corners_of(p, n, &frame).ok_or(FitFailure::Degenerate)?,
    };
    let h0 = marker_to_image(&start_corners, n).ok_or(FitFailure::Degenerate)?;
    let seed_u = *seed_u;
    let setup = Setup { lens, frame, n, h0 };
    // Pass 1: the pixels reach the quiet zone's outer edge on every side,
    // and each side's surround is fitted as one level.
    let first = fit_pass::<NB>(
        scratch,
        image,
        pattern,
        &setup,
        &start,
        [ROI_QUIET_CELLS; 4],
    )?;
    // Pass 2, only where a side's surround is not one level (clutter, a
    // shadow's edge): its blur leaves structured residuals in the outer band
    // of the quiet zone, and pulls the corners. Fitted again without that band.
    let Some(inner) = quiet_reach(cell_px, first.fit.blur_sigma_px) else {
        return finish(first.fit, &seed_u, cell_px);
    };
    let cluttered = first
        .band
        .map(|b| b.pixels >= BAND_MIN_PIXELS && b.mean_sq > BAND_CLUTTER_RATIO);
    if !cluttered.contains(&true) {
        return finish(first.fit, &seed_u, cell_px);
    }
    let reach = cluttered.map(|c| if c { inner } else { ROI_QUIET_CELLS });
    let second = fit_pass::<NB>(
        scratch,
        image,
        pattern,
        &setup,
        &Start::Fit(first.params),
        reach,
    )?;
    let mut fit = second.fit;
    fit.sides_inset = cluttered.iter().filter(|&&c| c).count();
    finish(fit, &seed_u, cell_px)
}

/// The blur σ (px) a fit starts from.
const SIGMA_START_PX: f64 = 0.8;
/// How far the blur of what lies beyond the quiet zone reaches into it, in
/// the blur's σ (with the pixel's box): nearer the quiet zone's outer edge
/// the pixels see the surround.
const SURROUND_REACH_SIGMAS: f64 = 3.0;
/// A side's pixels stop short of the surround's blur only when this much of
/// the quiet zone (in σ) is left beside the black border: the border's
/// outer edge must still be seen from its white side.
const MIN_QUIET_KEPT_SIGMAS: f64 = 2.0;
/// A side's outer band is cluttered when its residuals' mean square is this
/// many times the fit's robust noise variance (noise alone: 0.7–1.2 over a
/// band of a 15 cm marker at 2 m, 1280×720)…
const BAND_CLUTTER_RATIO: f64 = 1.5;
/// …over at least this many pixels.
const BAND_MIN_PIXELS: usize = 20;

/// How far into the quiet zone the pixels of a side whose surround is not
/// one level may reach (cells), when they can stop short of its blur; `None`
/// on cells too small for that (the surround's blur reaches the black
/// border, and must be modelled). Clutter touching the quiet zone pulled
/// the fit by 0.03–0.04 px (a 0.25° error of the 15 cm table marker's pose
/// at 2 m) in one frame of six of the rendered lab.
fn quiet_reach(cell_px: f64, sigma_px: f64) -> Option<f64> {
    let blur = (sigma_px * sigma_px + 1.0 / 12.0).sqrt();
    let margin = SURROUND_REACH_SIGMAS * blur;
    (cell_px - margin >= MIN_QUIET_KEPT_SIGMAS * blur).then(|| ROI_QUIET_CELLS - margin / cell_px)
}

/// The checks on a finished fit that need the seed.
fn finish(fit: TemplateFit, seed_u: &[V2; 4], cell_px: f64) -> Result<TemplateFit, FitFailure> {
    // Under half a cell: a fit one cell off would be a different registration.
    let limit = (0.4 * cell_px).max(0.5);
    for (k, (fitted, seed)) in fit.corners_u.iter().zip(seed_u).enumerate() {
        let moved = (fitted - seed).norm();
        if !(moved <= limit) {
            return Err(FitFailure::MovedTooFar {
                corner: k,
                moved,
                limit,
            });
        }
    }
    Ok(fit)
}

/// What every pass shares.
struct Setup<'a> {
    lens: &'a Lens<'a>,
    frame: Frame,
    /// Cells a side.
    n: f64,
    /// Marker cells → undistorted pixels, the seed's.
    h0: Matrix3<f64>,
}

/// Where a pass starts.
enum Start {
    /// The seed's mapping (local coordinates → cells), blur σ 0.8 px, γ 1,
    /// the levels by linear least squares.
    Seed(Matrix3<f64>),
    /// A previous pass's parameters.
    Fit(SVector<f64, NP>),
}

/// A side's outer band (where the surround's blur reaches into the quiet
/// zone): its pixels and their residuals' mean square over the noise's.
#[derive(Clone, Copy, Default)]
struct Band {
    pixels: usize,
    mean_sq: f64,
}

struct Pass {
    fit: TemplateFit,
    params: SVector<f64, NP>,
    /// Left, right, top, bottom (the surround levels' order).
    band: [Band; 4],
}

/// One Levenberg–Marquardt fit over the pixels within `reach` cells beyond
/// the black border on each side (left, right, top, bottom); a side reaching
/// less than the whole quiet zone has its surround level held at the white's.
fn fit_pass<const NB: usize>(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    pattern: &MarkerPattern,
    setup: &Setup,
    start: &Start,
    reach: [f64; 4],
) -> Result<Pass, FitFailure> {
    let Setup {
        lens,
        ref frame,
        n,
        h0,
    } = *setup;
    let held = reach.map(|r| r < ROI_QUIET_CELLS);
    // The pixels: every pixel centre inside the quiet zone's outer edge (or
    // the side's reach), as the start's mapping places the marker.
    let full = ROI_QUIET_CELLS;
    let outer = [
        (-full, -full),
        (n + full, -full),
        (n + full, n + full),
        (-full, n + full),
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
    let mut params = match start {
        Start::Seed(g) => {
            let mut p = SVector::<f64, NP>::zeros();
            p.fixed_rows_mut::<8>(0).copy_from_slice(&mapping_params(g));
            p[SIGMA] = SIGMA_START_PX;
            p[GAMMA] = 1.0;
            p
        }
        Start::Fit(p) => *p,
    };
    let g_select = mapping(&params);
    let mask = white_mask::<NB>(pattern);
    let pixels = &mut scratch.pixels;
    pixels.clear();
    let w = image.width as usize;
    for y in (y0.ceil() as usize)..=(y1.floor() as usize) {
        for x in (x0.ceil() as usize)..=(x1.floor() as usize) {
            let p = frame.to_local(lens.undistort(V2::new(x as f64, y as f64)));
            let (u, v, _) = apply(&g_select, &p);
            // Written so that a NaN (an undistortion that failed) is skipped too.
            if !(u >= -reach[0] && u <= n + reach[1] && v >= -reach[2] && v <= n + reach[3]) {
                continue;
            }
            pixels.push(Px {
                p,
                value: image.pixels[y * w + x] as f64,
            });
        }
    }
    let count = pixels.len();
    if count < 4 * NP {
        return Err(FitFailure::TooFewPixels(count));
    }
    scratch.weights.clear();
    scratch.weights.resize(count, 1.0);
    let degenerate = || FitFailure::Degenerate;
    if matches!(start, Start::Seed(_)) {
        // Levels only: a linear solve at the seed geometry.
        evaluate::<NB>(scratch, &mask, &params, frame, true).ok_or_else(degenerate)?;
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
    for k in (0..4).filter(|&k| held[k]) {
        // Not seen: the white print taken to go on beyond the pixels.
        params[OUTSIDE + k] = params[WHITE];
    }
    // Residuals and Jacobian rows at the current parameters (left in the
    // scratch by the last evaluation, there) → Huber weights → normal equations.
    let refresh = |scratch: &mut TemplateScratch| -> Result<Normal, FitFailure> {
        update_weights(scratch)?;
        Ok(normal_equations(scratch))
    };
    evaluate::<NB>(scratch, &mask, &params, frame, true).ok_or_else(degenerate)?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut current = refresh(scratch)?;
    // Whether the scratch holds the residuals at `params` (not a rejected trial's).
    let mut at_params = true;
    let mut converged = false;
    while iterations < MAX_ITERATIONS {
        iterations += 1;
        let (mut a, mut g) = (current.a, current.g);
        for k in (0..4).filter(|&k| held[k]) {
            freeze(&mut a, &mut g, OUTSIDE + k);
        }
        let trace = (0..NP).map(|i| a[(i, i)]).sum::<f64>() / NP as f64;
        for i in 0..NP {
            a[(i, i)] += lambda * a[(i, i)] + 1e-9 * trace;
        }
        let Some(chol) = a.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let delta = chol.solve(&g);
        let mut trial = params + delta;
        trial[SIGMA] = trial[SIGMA].abs().max(SIGMA_RANGE_PX.0 * 0.5);
        trial[GAMMA] = trial[GAMMA].clamp(0.5 * GAMMA_RANGE.0, 2.0 * GAMMA_RANGE.1);
        let step = match (corners_of(&params, n, frame), corners_of(&trial, n, frame)) {
            (Some(a), Some(b)) => (0..4).map(|k| (a[k] - b[k]).norm()).fold(0.0, f64::max),
            _ => f64::INFINITY,
        };
        // With rows: when the step is taken, its normal equations need no
        // second evaluation of the model.
        let cost = evaluate::<NB>(scratch, &mask, &trial, frame, true);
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
    let corners_u = corners_of(&params, n, frame).ok_or_else(degenerate)?;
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
    if !at_params {
        evaluate::<NB>(scratch, &mask, &params, frame, false).ok_or_else(degenerate)?;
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
    // Each side's outer band, by the fitted mapping: whether its surround
    // is the one level the model has.
    let mut band = [Band::default(); 4];
    let g_fit = mapping(&params);
    let band_cells =
        SURROUND_REACH_SIGMAS * (sigma * sigma + 1.0 / 12.0).sqrt() / cell_px_of(&corners_u, n);
    for (px, r) in scratch.pixels.iter().zip(&scratch.residuals) {
        let (u, v, _) = apply(&g_fit, &px.p);
        let d = [u + full, n + full - u, v + full, n + full - v];
        let (k, dk) =
            (0..4)
                .map(|k| (k, d[k]))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        if dk < band_cells {
            band[k].pixels += 1;
            band[k].mean_sq += r * r;
        }
    }
    for b in band.iter_mut() {
        b.mean_sq /= (b.pixels.max(1) as f64) * scale * scale;
    }
    let fit = TemplateFit {
        corners_px: corners_u.map(|c| lens.distort(c)),
        corners_u,
        blur_sigma_px: sigma,
        response_gamma: gamma,
        residual_rms: rms,
        outlier_fraction: outliers,
        contrast,
        iterations,
        pixels: count,
        sides_inset: 0,
        warm: WarmStart {
            centre: frame.centre,
            width: frame.width,
            params,
        },
        warm_started: false,
    };
    Ok(Pass { fit, params, band })
}

/// The mean cell of a quad, px.
fn cell_px_of(corners: &[V2; 4], n: f64) -> f64 {
    (0..4)
        .map(|k| (corners[(k + 1) % 4] - corners[k]).norm())
        .sum::<f64>()
        / (4.0 * n)
}

/// Holds parameter `k` of the normal equations fixed: its row and column
/// become the identity's, its gradient 0 (no step).
fn freeze(a: &mut SMatrix<f64, NP, NP>, g: &mut SVector<f64, NP>, k: usize) {
    a.row_mut(k).fill(0.0);
    a.column_mut(k).fill(0.0);
    a[(k, k)] = 1.0;
    g[k] = 0.0;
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
