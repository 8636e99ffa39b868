//! Our sub-pixel corner refinement ("edge"): fit a straight line to each side
//! of the outer black square and intersect adjacent lines.
//!
//! OpenCV's corners are biased inwards by 0.2–0.9 px (DESIGN §6). Here each
//! side is sampled at many points; at each, the edge (white quiet zone → black
//! border) is located along the side's normal by the *area method*: across a
//! window `[c − w, c + w]` of the interpolated profile, the dark-to-bright
//! step sits at `c + w − ∫(I − B)/(W − B)`, where `B`, `W` are the profile's
//! dark and bright ends (means over the window's outer tenths). The integrals
//! are exact integrals of the bilinear interpolant (Simpson's rule per pixel
//! cell crossed), not sums of fine samples. Re-centring the window on the estimate until it stops
//! moving makes the window symmetric about the edge, and a symmetric blur
//! (any point-spread function with `psf(−x) = psf(x)`, pixel integration
//! included) then gives zero bias, even with truncated blur tails. The window
//! half-width is 0.3 cell (measured best; see docs/vision-accuracy.md) so the
//! blurred inner edge of the one-cell black border (inner bits may be white)
//! stays out of the window.
//!
//! Sides are straight only without lens distortion, so points are fitted in
//! undistorted pixel coordinates and the corners mapped back with the model.

mod dilation;

use super::{MarkerPattern, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::{Matrix2, Vector2};

type V2 = Vector2<f64>;

/// Spacing of the samples the plateau (dark and bright end) estimates average, px.
const PLATEAU_STEP_PX: f64 = 0.05;
/// Minimum dark-to-bright difference for a profile to count, grey levels.
const MIN_CONTRAST: f64 = 8.0;
/// Refinement passes: each resamples the sides along the previous fit.
const PASSES: usize = 2;
/// Least fraction of a side's edge profiles that must end on its fitted
/// line (measured: whole sides keep over 90 % even at noise σ 5 and blur
/// σ 1.5; a hidden corner leaves less).
const MIN_SIDE_ON_LINE: f64 = 0.6;

/// Refines the 4 corners of a detected marker (OpenCV order and pixel
/// convention) to the intersections of the fitted outer edges.
///
/// `cells` is the number of cells per side of the black square (data bits + 2).
/// With `intrinsics` having distortion, the fit is done in undistorted pixels.
/// Fails when a side has too few measurable edge points (occluded, off-image,
/// too small) or the fit moved a corner implausibly far. The edges stay as
/// measured: on a non-linear camera use [`refine_corners_edge_with_pattern`].
pub fn refine_corners_edge(
    image: &GrayImage,
    corners_px: &[V2; 4],
    cells: usize,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<[V2; 4], VisionError> {
    refine_with_fresh_buffers(image, corners_px, cells, None, intrinsics)
}

/// [`refine_corners_edge`] for a marker whose printed cells are known (the
/// detector's case: the decoded id gives them): the outer edges are then also
/// corrected for the apparent growth δ of white into black that a non-linear
/// camera (gamma), JPEG or ink spread gives every edge, measured from the
/// black border's inner edges (about 0.3 px at an sRGB-like response and blur
/// σ 0.8 px; docs/vision-accuracy.md, "The camera's response"). Without the
/// pattern, [`refine_corners_edge`] keeps the edges as measured: right for a
/// linear camera, the outer square δ too small on every side otherwise.
///
/// `corners_px` must be in the pattern's printed order (corner 0 at its
/// top-left, as the detector returns them): the white border cells are
/// looked up from it. Where δ cannot be measured (cells under 3 px, fewer
/// than 8 inner-edge profiles, or more than a quarter cell) the result is
/// that of [`refine_corners_edge`].
pub fn refine_corners_edge_with_pattern(
    image: &GrayImage,
    corners_px: &[V2; 4],
    pattern: &MarkerPattern,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<[V2; 4], VisionError> {
    refine_with_fresh_buffers(image, corners_px, pattern.cells, Some(pattern), intrinsics)
}

/// The public one-marker refinements: fresh buffers, the corners only.
fn refine_with_fresh_buffers(
    image: &GrayImage,
    corners_px: &[V2; 4],
    cells: usize,
    pattern: Option<&MarkerPattern>,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<[V2; 4], VisionError> {
    let mut scratch = RefineScratch::default();
    refine_corners_edge_with(&mut scratch, image, corners_px, cells, pattern, intrinsics)
        .map(|r| r.corners_px)
}

/// The temporary buffers of [`refine_corners_edge`], kept by the caller so
/// that refining allocates nothing once they have grown (the detector keeps
/// one). The results do not depend on what the buffers held before.
#[derive(Debug, Default)]
pub(crate) struct RefineScratch {
    points: Vec<V2>,
    contrasts: Vec<f64>,
    values: Vec<f64>,
    kept: Vec<V2>,
    /// Per profile: its contrast across the edge window over its contrast
    /// half a cell either side (see [`Refined::sharpness`]).
    ratios: Vec<f64>,
}

/// The refined corners and how sharp the marker's edges are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Refined {
    pub corners_px: [V2; 4],
    /// Median over the edge profiles of the last pass of the contrast across
    /// the ±0.3-cell window over the contrast between the centres of the
    /// quiet-zone cell and the border cell (half a cell either side of the
    /// edge): near 1 for a sharp edge, smaller the more the blur spreads it
    /// over the cell. What the corner error a view repeats depends on, with
    /// the cell size (`calibration::uncertainty::repeated_corner_sigma_px`).
    pub sharpness: f64,
}

/// [`refine_corners_edge`] with caller-owned buffers. With the marker's
/// `pattern` (its cells, as printed), the outer edges are also corrected for
/// the apparent growth of white into black that a non-linear camera (gamma),
/// JPEG or ink spread gives every edge ([`dilation`]); without it they stay
/// as measured.
pub(crate) fn refine_corners_edge_with(
    scratch: &mut RefineScratch,
    image: &GrayImage,
    corners_px: &[V2; 4],
    cells: usize,
    pattern: Option<&MarkerPattern>,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<Refined, VisionError> {
    check_image(image)?;
    if cells < 3 {
        return Err(VisionError::InvalidInput(format!(
            "a marker needs at least 3 cells per side, got {cells}"
        )));
    }
    if corners_px
        .iter()
        .any(|c| !(c.x.is_finite() && c.y.is_finite()))
    {
        return Err(VisionError::InvalidInput(
            "marker corner is NaN or infinite".into(),
        ));
    }
    let lens = Lens::new(intrinsics);
    let initial_u: [V2; 4] = corners_px.map(|c| lens.undistort(c));
    let mut corners_u = initial_u;
    let mut sharpness = [f64::NAN; 4];
    let mut lines = [Line::default(); 4];
    for pass in 0..PASSES {
        for (k, line) in lines.iter_mut().enumerate() {
            let (fitted, on_line, sharp) = fit_side(scratch, image, &lens, &corners_u, k, cells)?;
            sharpness[k] = sharp;
            // On the last pass (sampled along the previous fit) most of each
            // side must lie on its line: otherwise part of it is hidden or
            // is something else, and the corners cannot be trusted.
            if pass + 1 == PASSES && on_line < MIN_SIDE_ON_LINE {
                return Err(VisionError::Degenerate(format!(
                    "marker side {k}: only {:.0} % of its edge lies on the fitted line \
                     (partly hidden?)",
                    100.0 * on_line
                )));
            }
            *line = fitted;
        }
        corners_u = intersect_sides(&lines)?;
    }
    let delta =
        pattern.and_then(|p| dilation::border_dilation_px(scratch, image, &lens, &corners_u, p));
    if let Some(delta) = delta {
        // Every side outwards by δ, back to where the black square's edge is.
        let centre = corners_u.iter().sum::<V2>() / 4.0;
        for line in &mut lines {
            let mut outward = V2::new(line.dir.y, -line.dir.x);
            if outward.dot(&(line.point - centre)) < 0.0 {
                outward = -outward;
            }
            line.point += outward * delta;
        }
        corners_u = intersect_sides(&lines)?;
    }
    // A correct refinement moves corners by about a pixel; far more means the
    // fit locked onto something else.
    let side = (0..4)
        .map(|k| (initial_u[(k + 1) % 4] - initial_u[k]).norm())
        .fold(f64::INFINITY, f64::min);
    let limit = 2.0 + 0.5 * side / cells as f64;
    for k in 0..4 {
        let moved = (corners_u[k] - initial_u[k]).norm();
        if moved.is_nan() || moved > limit {
            return Err(VisionError::Degenerate(format!(
                "edge refinement moved corner {k} by {moved:.2} px (limit {limit:.2} px)"
            )));
        }
    }
    sharpness.sort_unstable_by(|a, b| a.total_cmp(b));
    Ok(Refined {
        corners_px: corners_u.map(|c| lens.distort(c)),
        // The median of the four sides: one side against a different surround
        // does not set it.
        sharpness: 0.5 * (sharpness[1] + sharpness[2]),
    })
}

/// The corners where adjacent sides meet (corner k on sides k − 1 and k).
fn intersect_sides(lines: &[Line; 4]) -> Result<[V2; 4], VisionError> {
    let mut corners = [V2::zeros(); 4];
    for (k, corner) in corners.iter_mut().enumerate() {
        *corner = lines[(k + 3) % 4].intersect(&lines[k]).ok_or_else(|| {
            VisionError::Degenerate(format!("marker sides {} and {k} are parallel", (k + 3) % 4))
        })?;
    }
    Ok(corners)
}

pub(crate) fn check_image(image: &GrayImage) -> Result<(), VisionError> {
    if image.width == 0 || image.height == 0 {
        return Err(VisionError::InvalidInput(format!(
            "image is empty ({}x{})",
            image.width, image.height
        )));
    }
    let expected = image.width as usize * image.height as usize;
    if image.pixels.len() != expected {
        return Err(VisionError::InvalidInput(format!(
            "image of {}x{} has {} bytes, expected {expected}",
            image.width,
            image.height,
            image.pixels.len()
        )));
    }
    Ok(())
}

/// Maps between distorted (image) and undistorted pixels; identity without distortion.
pub(crate) struct Lens<'a> {
    intrinsics: Option<&'a CameraIntrinsics>,
}

impl<'a> Lens<'a> {
    pub(crate) fn new(intrinsics: Option<&'a CameraIntrinsics>) -> Self {
        Lens {
            intrinsics: intrinsics.filter(|k| k.has_distortion()),
        }
    }

    pub(crate) fn undistort(&self, p: V2) -> V2 {
        match self.intrinsics {
            Some(k) => k.undistort_pixel(&p),
            None => p,
        }
    }

    pub(crate) fn distort(&self, p: V2) -> V2 {
        match self.intrinsics {
            Some(k) => {
                let n = V2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy);
                let d = k.distort_normalized(n);
                V2::new(k.fx * d.x + k.cx, k.fy * d.y + k.cy)
            }
            None => p,
        }
    }
}

/// A 2D line through `point` along unit `dir`.
#[derive(Debug, Clone, Copy, Default)]
struct Line {
    point: V2,
    dir: V2,
}

impl Line {
    fn intersect(&self, other: &Line) -> Option<V2> {
        let m = Matrix2::from_columns(&[self.dir, -other.dir]);
        let det = m.determinant();
        if det.abs() < 1e-6 {
            return None;
        }
        let ab = m.try_inverse()? * (other.point - self.point);
        Some(self.point + self.dir * ab.x)
    }

    fn distance(&self, p: &V2) -> f64 {
        let d = p - self.point;
        d.x * self.dir.y - d.y * self.dir.x
    }
}

/// Total least squares line through points (principal axis of their scatter).
fn fit_line(points: &[V2]) -> Option<Line> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(V2::zeros(), |a, p| a + p) / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p - mean;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    // Direction of the larger eigenvalue of [[sxx, sxy], [sxy, syy]].
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = V2::new(angle.cos(), angle.sin());
    if !(dir.x.is_finite() && dir.y.is_finite()) || sxx + syy <= 0.0 {
        return None;
    }
    Some(Line { point: mean, dir })
}

/// Bilinear interpolation with OpenCV's convention (pixel (0,0) centre at (0,0)).
/// `None` outside the area where all four neighbours exist.
pub(crate) fn sample(image: &GrayImage, p: V2) -> Option<f64> {
    // floor(x) + 1 < width ⇔ x < width − 1; inside, a cast truncates, which
    // is `floor` for x ≥ 0 (exactly, and without the library call that
    // `floor` is on baseline x86-64: this is the refinement's inner loop).
    if !(p.x >= 0.0
        && p.y >= 0.0
        && p.x < (image.width - 1) as f64
        && p.y < (image.height - 1) as f64)
    {
        return None;
    }
    let (xi, yi) = (p.x as usize, p.y as usize);
    let (fx, fy) = (p.x - xi as f64, p.y - yi as f64);
    let w = image.width as usize;
    let i = yi * w + xi;
    let px = &image.pixels;
    let top = px[i] as f64 * (1.0 - fx) + px[i + 1] as f64 * fx;
    let bottom = px[i + w] as f64 * (1.0 - fx) + px[i + w + 1] as f64 * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// `x.floor()` by truncation where that is exact (0 ≤ x < 2⁵²: inside any
/// image), avoiding the library call; the same value for every input.
fn floor_nonneg(x: f64) -> f64 {
    if (0.0..4.0e15).contains(&x) {
        x as i64 as f64
    } else {
        x.floor()
    }
}

/// `x.ceil()`, the same way as [`floor_nonneg`].
fn ceil_nonneg(x: f64) -> f64 {
    if (0.0..4.0e15).contains(&x) {
        let t = x as i64 as f64;
        if t < x {
            t + 1.0
        } else {
            t
        }
    } else {
        x.ceil()
    }
}

/// `∫ I(p + s·n) ds` over `[lo, hi]` of the bilinear interpolant, exactly:
/// along a line the interpolant is a quadratic inside each pixel cell, so
/// Simpson's rule per cell has no discretisation error (no sampling step to
/// tune, and a few evaluations per pixel crossed instead of twenty).
/// `None` when part of the segment has no four neighbours in the image.
fn line_integral(image: &GrayImage, p: V2, n: V2, lo: f64, hi: f64) -> Option<f64> {
    let mut s0 = lo;
    let mut f0 = sample(image, p + n * s0)?;
    let mut total = 0.0;
    while s0 < hi {
        let q = p + n * s0;
        // The next grid line crossed along the segment (cell boundary).
        let mut s1 = hi;
        if n.x > 1e-12 {
            s1 = s1.min((floor_nonneg(q.x) + 1.0 - p.x) / n.x);
        } else if n.x < -1e-12 {
            s1 = s1.min((ceil_nonneg(q.x) - 1.0 - p.x) / n.x);
        }
        if n.y > 1e-12 {
            s1 = s1.min((floor_nonneg(q.y) + 1.0 - p.y) / n.y);
        } else if n.y < -1e-12 {
            s1 = s1.min((ceil_nonneg(q.y) - 1.0 - p.y) / n.y);
        }
        if s1.is_nan() {
            return None;
        }
        if s1 <= s0 {
            // Rounding at a crossing: step over it.
            s1 = (s0 + 1e-9).min(hi);
        }
        let fm = sample(image, p + n * (0.5 * (s0 + s1)))?;
        let f1 = sample(image, p + n * s1)?;
        total += (s1 - s0) / 6.0 * (f0 + 4.0 * fm + f1);
        s0 = s1;
        f0 = f1;
    }
    Some(total)
}

/// Locates the dark→bright edge along `p + s·n` (n: unit, pointing to the
/// bright side) near s = 0. Returns (s, contrast).
fn locate_edge(
    image: &GrayImage,
    p: V2,
    n: V2,
    half_width: f64,
    max_shift: f64,
) -> Option<(f64, f64)> {
    // Plateau estimates average the outermost tenth of the window on each
    // side: samples every ~0.05 px, as many as fit in a tenth (which samples
    // they are matters for small cells, where the border's inner edge blurs
    // into the dark end).
    let steps = (2.0 * half_width / PLATEAU_STEP_PX).round().max(4.0) as usize;
    let h = 2.0 * half_width / steps as f64;
    let end = (steps / 10).max(1);
    let mut c = 0.0;
    let mut contrast = 0.0;
    // Re-centring converges only linearly (the window is about as wide as
    // the blur) and mostly ends at the pass limit, a little short of its
    // fixed point. A secant reaching the fixed point in half the passes was
    // tried (docs/performance.md, "Session 3"): the fixed point is the more
    // biased for small cells, where the border's inner edge reaches into the
    // window, and the lab's head marker lost 20–50 % of position accuracy.
    // The 0.3-cell window was tuned with this iteration as it is.
    for _ in 0..8 {
        let (lo, hi) = (c - half_width, c + half_width);
        let (mut dark, mut bright) = (0.0, 0.0);
        for j in 0..end {
            dark += sample(image, p + n * (lo + j as f64 * h))?;
            bright += sample(image, p + n * (lo + (steps - j) as f64 * h))?;
        }
        let dark = dark / end as f64;
        let bright = bright / end as f64;
        contrast = bright - dark;
        if contrast < MIN_CONTRAST {
            return None;
        }
        let window = line_integral(image, p, n, lo, hi)?;
        // Integral of the normalised profile over the window.
        let area = (window - dark * 2.0 * half_width) / contrast;
        let next = c + half_width - area;
        if next.is_nan() || next.abs() > max_shift {
            return None;
        }
        let done = (next - c).abs() < 1e-4;
        c = next;
        if done {
            break;
        }
    }
    Some((c, contrast))
}

/// Samples side k (corner k → corner k+1, undistorted) and fits its outer edge.
fn fit_side(
    scratch: &mut RefineScratch,
    image: &GrayImage,
    lens: &Lens,
    corners_u: &[V2; 4],
    k: usize,
    cells: usize,
) -> Result<(Line, f64, f64), VisionError> {
    let a = corners_u[k];
    let b = corners_u[(k + 1) % 4];
    let length = (b - a).norm();
    let cell_px = length / cells as f64;
    if cell_px.is_nan() || cell_px < 0.75 {
        return Err(VisionError::Degenerate(format!(
            "marker side {k} is {length:.1} px long: too small to refine"
        )));
    }
    let dir = (b - a) / length;
    let centre = corners_u.iter().fold(V2::zeros(), |s, c| s + c) / 4.0;
    let mut normal = V2::new(dir.y, -dir.x);
    if normal.dot(&(a - centre)) < 0.0 {
        normal = -normal;
    }
    // 0.3 cell keeps the border's blurred inner edge out of the window; a
    // narrower window only adds noise (truncation itself is unbiased).
    let half_width = (0.3 * cell_px).clamp(0.8, 3.0);
    let max_shift = half_width.min(0.35 * cell_px + 1.0).max(1.0);
    // Skip the ends, where the adjacent side's edge blurs into the profile.
    let mut margin = (0.1 * length).max(half_width + 2.5);
    if margin > 0.3 * length {
        margin = 0.3 * length;
    }
    let usable = length - 2.0 * margin;
    let count = (usable.floor() as usize).clamp(4, 120);

    let RefineScratch {
        points,
        contrasts,
        values,
        kept,
        ratios,
    } = scratch;
    points.clear();
    contrasts.clear();
    ratios.clear();
    for i in 0..count {
        let t = margin + usable * (i as f64 + 0.5) / count as f64;
        let p_u = a + dir * t;
        let p_d = lens.distort(p_u);
        // The normal in the distorted image; any crossing direction works for
        // a symmetric blur, so the distortion's non-conformality is harmless.
        let n_d = lens.distort(p_u + normal * 0.5) - lens.distort(p_u - normal * 0.5);
        let n_len = n_d.norm();
        if n_len.is_nan() || n_len <= 1e-9 {
            continue;
        }
        let n_d = n_d / n_len;
        if let Some((s, contrast)) = locate_edge(image, p_d, n_d, half_width, max_shift) {
            points.push(lens.undistort(p_d + n_d * s));
            contrasts.push(contrast);
            let half_cell = 0.5 * cell_px;
            if let (Some(bright), Some(dark)) = (
                sample(image, p_d + n_d * (s + half_cell)),
                sample(image, p_d + n_d * (s - half_cell)),
            ) {
                if bright - dark >= MIN_CONTRAST {
                    ratios.push(contrast / (bright - dark));
                }
            }
        }
    }
    let needed = (count / 4).max(3);
    // Occluded stretches show as low contrast: keep profiles near the side's typical contrast.
    if contrasts.len() >= needed {
        values.clear();
        values.extend_from_slice(contrasts);
        let median = median(values);
        kept.clear();
        kept.extend(
            points
                .iter()
                .zip(contrasts.iter())
                .filter(|(_, &c)| c >= 0.5 * median)
                .map(|(p, _)| *p),
        );
        std::mem::swap(points, kept);
    }
    if points.len() < needed {
        return Err(VisionError::Degenerate(format!(
            "marker side {k}: only {} of {count} edge profiles measurable",
            points.len()
        )));
    }
    // Iterative outlier rejection by residual MAD.
    let mut line = fit_line(points)
        .ok_or_else(|| VisionError::Degenerate(format!("marker side {k}: line fit failed")))?;
    for _ in 0..3 {
        values.clear();
        values.extend(points.iter().map(|p| line.distance(p).abs()));
        let sigma = 1.4826 * median(values);
        let limit = (3.0 * sigma).max(0.05);
        kept.clear();
        kept.extend(
            points
                .iter()
                .copied()
                .filter(|p| line.distance(p).abs() <= limit),
        );
        if kept.len() == points.len() {
            break;
        }
        if kept.len() < needed {
            return Err(VisionError::Degenerate(format!(
                "marker side {k}: edge points are not on a line"
            )));
        }
        std::mem::swap(points, kept);
        line = fit_line(points)
            .ok_or_else(|| VisionError::Degenerate(format!("marker side {k}: line fit failed")))?;
    }
    let sharpness = if ratios.is_empty() {
        f64::NAN
    } else {
        median(ratios)
    };
    Ok((line, points.len() as f64 / count as f64, sharpness))
}

fn median(v: &mut [f64]) -> f64 {
    // Unstable sorting allocates nothing; equal keys under total_cmp are identical bits.
    v.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
