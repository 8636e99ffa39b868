//! Model-based corner refinement ("template"): fit the marker's known look —
//! its bit pattern, the one-cell white quiet zone and whatever lies beyond —
//! to the image's pixels, and read the corners from the fitted projection.
//!
//! Why: the edge refinement ([`super::refine`]) locates each side of the
//! black square on its own, so on small markers (cells of 2–4 px) the blur of
//! the inner bits next to the border and of the surround beyond the quiet
//! zone pulls those edges by up to 0.2 px, the same way in every frame of a
//! view. That repeated error, not noise, limited the 8 cm head marker
//! (issue 13: a yaw bias of 0.6–4° at 640×480). A model of every edge at
//! once has no such pull: the neighbours are part of the model.
//!
//! The model of a pixel's grey level, with the marker's projection `G`
//! (undistorted pixel → marker cells) and blur σ:
//!
//! - the pixel sees the printed grid convolved with an image-space Gaussian
//!   of variance σ² + 1/12 (the 1/12 is the pixel's own box), which `G`'s
//!   local Jacobian maps to a Gaussian in marker cells. Its fraction over
//!   each cell is separable term by term in the tetrachoric series of the
//!   bivariate normal: `Σᵢⱼ level(cellᵢⱼ)·(fxᵢ fyⱼ + ρ·gxᵢ gyⱼ + …)`, with
//!   `fx`, `fy` differences of Φ over the cell's edges and ρ the blur's
//!   correlation in marker cells (up to 0.7 where a marker is seen 65° off
//!   its normal about its diagonal; without the ρ terms such a view repeated
//!   0.1–0.2 px of corner error);
//! - the black and the white print each have an affine level across the
//!   image (uneven light); the four sides beyond the quiet zone each have a
//!   constant level (a headset's black plastic, a table edge) — the pixels
//!   used reach to the quiet zone's outer edge only, so clutter beyond it
//!   enters only through its blur. The quiet zone is the standard one cell:
//!   a narrower printed margin biases the fit (0.05 px at 0.75 cell).
//!
//! Solved by Levenberg–Marquardt with Huber weights over 19 parameters: the
//! 8 entries of `G` (in coordinates centred on the marker and scaled by its
//! side, g₂₂ = 1), σ, and 10 levels. The Jacobian is analytic but leaves out
//! how the blur's extent in cells and ρ change with `G` (a few per cent of
//! the geometric rows; the fixed point is the model's least-squares one all
//! the same, since the residuals are exact). A fit whose residuals hold
//! more than 5 % of pixels beyond 3 robust σ is refused: the model does not
//! hold there.

use super::refine::Lens;
use super::{MarkerPattern, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

type V2 = Vector2<f64>;

/// Parameters: the mapping's 8 entries (g₀₀ … g₂₁), blur σ, black (3), white (3),
/// outside (4).
const NP: usize = 19;
const SIGMA: usize = 8;
const BLACK: usize = 9;
const WHITE: usize = 12;
const OUTSIDE: usize = 15;

/// How far into the quiet zone the fitted pixels reach, in cells: all of it.
/// Beyond it is the unknown surround, which the model sees only as blur.
const ROI_QUIET_CELLS: f64 = 1.0;
/// Largest cell the fit is for, px: above it the edge refinement's repeated
/// error is already below 0.01 px and the fit would cost time for nothing.
pub(crate) const TEMPLATE_MAX_CELL_PX: f64 = 6.0;
/// Least cell the fit accepts, px.
const TEMPLATE_MIN_CELL_PX: f64 = 1.2;
const MAX_ITERATIONS: usize = 20;
/// Converged when no corner moves by more than this, px.
const STEP_TOLERANCE_PX: f64 = 2e-4;
/// Huber threshold in robust standard deviations of the residuals.
const HUBER_K: f64 = 2.5;
/// Blur σ the fit may end with, px: outside it the model does not hold.
const SIGMA_RANGE_PX: (f64, f64) = (0.05, 4.0);

/// One image pixel the fit uses.
#[derive(Debug, Clone, Copy)]
struct Px {
    /// Local coordinates ([`Frame`]); also the lighting gradient's coordinates.
    p: V2,
    value: f64,
}

/// Caller-owned buffers (the detector keeps one): no allocation once grown.
#[derive(Debug, Default)]
pub(crate) struct TemplateScratch {
    pixels: Vec<Px>,
    residuals: Vec<f64>,
    weights: Vec<f64>,
    white: Vec<f64>,
}

/// The result of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TemplateFit {
    /// OpenCV order and pixel convention, distorted (image) pixels.
    pub corners_px: [V2; 4],
    /// Fitted blur σ, px (pixel box excluded).
    pub blur_sigma_px: f64,
    /// Root mean square of the residuals, grey levels.
    pub residual_rms: f64,
    /// Fraction of pixels more than [`OUTLIER_SIGMAS`] robust σ off the model.
    pub outlier_fraction: f64,
    /// Black-to-white contrast at the marker's centre, grey levels.
    pub contrast: f64,
    pub iterations: usize,
    /// Pixels fitted.
    pub pixels: usize,
}

/// Why the model fit did not give corners. Plain data: the detector counts
/// failures on its worker every frame, where nothing may allocate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum FitFailure {
    BadImage,
    BadPattern,
    GridSize(usize),
    TooSmall(f64),
    LeavesImage,
    TooFewPixels(usize),
    Degenerate,
    NotConverged(usize),
    Blur(f64),
    NoContrast(f64),
    MovedTooFar {
        corner: usize,
        moved: f64,
        limit: f64,
    },
    Misfit {
        outliers: f64,
    },
}

impl std::fmt::Display for FitFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            FitFailure::BadImage => write!(f, "the image is empty or its size does not match its pixels"),
            FitFailure::BadPattern => write!(f, "the marker pattern is malformed"),
            FitFailure::GridSize(n) => write!(
                f,
                "the model fit supports markers of 6 to 11 cells per side, got {n}"
            ),
            FitFailure::TooSmall(c) => {
                write!(f, "marker cells of {c:.2} px are too small for the model fit")
            }
            FitFailure::LeavesImage => write!(f, "the marker's quiet zone leaves the image"),
            FitFailure::TooFewPixels(n) => write!(f, "only {n} pixels for the model fit"),
            FitFailure::Degenerate => write!(f, "the marker's projection is degenerate"),
            FitFailure::NotConverged(i) => {
                write!(f, "the model fit did not converge in {i} iterations")
            }
            FitFailure::Blur(s) => write!(
                f,
                "the model fit ended with blur σ {s:.2} px (outside {:.2}–{:.2})",
                SIGMA_RANGE_PX.0, SIGMA_RANGE_PX.1
            ),
            FitFailure::NoContrast(c) => {
                write!(f, "the model fit found no contrast ({c:.1} grey levels)")
            }
            FitFailure::MovedTooFar { corner, moved, limit } => write!(
                f,
                "the model fit moved corner {corner} by {moved:.2} px from the seed (limit {limit:.2} px)"
            ),
            FitFailure::Misfit { outliers } => write!(
                f,
                "the model does not explain the marker's pixels: {:.0} % of them are more than \
                 {OUTLIER_SIGMAS} σ off (at most {:.0} %; a quiet zone narrower than one cell, glare?)",
                100.0 * outliers,
                100.0 * MAX_OUTLIER_FRACTION
            ),
        }
    }
}

impl From<FitFailure> for VisionError {
    fn from(f: FitFailure) -> Self {
        match f {
            FitFailure::BadImage | FitFailure::BadPattern | FitFailure::GridSize(_) => {
                VisionError::InvalidInput(f.to_string())
            }
            _ => VisionError::Degenerate(f.to_string()),
        }
    }
}

/// Residuals beyond this many robust σ count as outliers.
const OUTLIER_SIGMAS: f64 = 3.0;
/// Most outliers a fit may leave (Gaussian noise alone: 0.3 %).
const MAX_OUTLIER_FRACTION: f64 = 0.05;

/// Undistorted pixels ↔ the fit's local coordinates (centred, in marker sides).
struct Frame {
    centre: V2,
    width: f64,
}

impl Frame {
    fn to_local(&self, p: V2) -> V2 {
        (p - self.centre) / self.width
    }
    fn to_pixel(&self, q: V2) -> V2 {
        self.centre + q * self.width
    }
}

/// The 8 free entries of a mapping scaled to g₂₂ = 1, row-major.
fn mapping_params(g: &Matrix3<f64>) -> [f64; 8] {
    let g = g / g[(2, 2)];
    [
        g[(0, 0)],
        g[(0, 1)],
        g[(0, 2)],
        g[(1, 0)],
        g[(1, 1)],
        g[(1, 2)],
        g[(2, 0)],
        g[(2, 1)],
    ]
}

fn mapping(params: &SVector<f64, NP>) -> Matrix3<f64> {
    Matrix3::new(
        params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7], 1.0,
    )
}

/// The corners (undistorted pixels) of the mapping in `params`.
fn corners_of(params: &SVector<f64, NP>, n: f64, frame: &Frame) -> Option<[V2; 4]> {
    let h = mapping(params).try_inverse()?;
    let mut out = [V2::zeros(); 4];
    for (c, (u, v)) in out.iter_mut().zip([(0.0, 0.0), (n, 0.0), (n, n), (0.0, n)]) {
        let w = h * Vector3::new(u, v, 1.0);
        if !(w.z.abs() > 1e-12) {
            return None;
        }
        *c = frame.to_pixel(V2::new(w.x / w.z, w.y / w.z));
    }
    Some(out)
}

/// The projective map taking marker cells (0,0), (n,0), (n,n), (0,n) to the
/// four corners.
fn marker_to_image(corners: &[V2; 4], n: f64) -> Option<Matrix3<f64>> {
    let [p0, p1, p2, p3] = *corners;
    let sx = p0.x - p1.x + p2.x - p3.x;
    let sy = p0.y - p1.y + p2.y - p3.y;
    let (dx1, dx2, dy1, dy2) = (p1.x - p2.x, p3.x - p2.x, p1.y - p2.y, p3.y - p2.y);
    let det = dx1 * dy2 - dx2 * dy1;
    if det.abs() < 1e-12 {
        return None;
    }
    let g = (sx * dy2 - dx2 * sy) / det;
    let h = (dx1 * sy - sx * dy1) / det;
    let unit = Matrix3::new(
        p1.x - p0.x + g * p1.x,
        p3.x - p0.x + h * p3.x,
        p0.x,
        p1.y - p0.y + g * p1.y,
        p3.y - p0.y + h * p3.y,
        p0.y,
        g,
        h,
        1.0,
    );
    Some(unit * Matrix3::new(1.0 / n, 0.0, 0.0, 0.0, 1.0 / n, 0.0, 0.0, 0.0, 1.0))
}

fn image_to_marker(corners: &[V2; 4], n: f64) -> Option<Matrix3<f64>> {
    marker_to_image(corners, n)?.try_inverse()
}

#[inline]
fn apply(g: &Matrix3<f64>, p: &V2) -> (f64, f64, f64) {
    let w = g * Vector3::new(p.x, p.y, 1.0);
    (w.x / w.z, w.y / w.z, w.z)
}

/// Φ(x), the standard normal distribution, with φ(x) (Abramowitz & Stegun
/// 7.1.26 for erf: absolute error below 1.5e-7, far under a grey level).
fn phi_cdf_pdf_direct(x: f64) -> (f64, f64) {
    const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
    let e = (-0.5 * x * x).exp();
    let z = x.abs() * std::f64::consts::FRAC_1_SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let tail = 0.5 * poly * e; // Φ(−|x|)
    let cdf = if x >= 0.0 { 1.0 - tail } else { tail };
    (cdf, INV_SQRT_2PI * e)
}

/// Φ and φ tabulated on [−5, 5] every 1/32 with their derivatives, for cubic
/// Hermite interpolation: within 3e-8 of [`phi_cdf_pdf_direct`] (itself within
/// 1.5e-7 of Φ) and without
/// its exponential and division (the fit evaluates it some 10⁵ times). Beyond ±5,
/// Φ is 0 or 1 and φ 0 (off by under 1.5e-6: edges that far do not move a
/// grey level).
const TABLE_MAX: f64 = 5.0;
const TABLE_STEP: f64 = 1.0 / 32.0;
const TABLE_LEN: usize = 321;

fn normal_table() -> &'static [[f64; 3]; TABLE_LEN] {
    static TABLE: std::sync::OnceLock<[[f64; 3]; TABLE_LEN]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [[0.0; 3]; TABLE_LEN];
        for (i, row) in t.iter_mut().enumerate() {
            let x = -TABLE_MAX + i as f64 * TABLE_STEP;
            let (c, p) = phi_cdf_pdf_direct(x);
            *row = [c, p, -x * p];
        }
        t
    })
}

#[inline]
fn phi_cdf_pdf(x: f64) -> (f64, f64) {
    // Written so that NaN lands in the first branch.
    if !(x > -TABLE_MAX) {
        return (0.0, 0.0);
    }
    if x >= TABLE_MAX {
        return (1.0, 0.0);
    }
    let s = (x + TABLE_MAX) / TABLE_STEP;
    let i = (s as usize).min(TABLE_LEN - 2);
    let t = s - i as f64;
    let table = normal_table();
    let ([c0, p0, d0], [c1, p1, d1]) = (table[i], table[i + 1]);
    let (t2, t3) = (t * t, t * t * t);
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = (t3 - 2.0 * t2 + t) * TABLE_STEP;
    let h01 = 3.0 * t2 - 2.0 * t3;
    let h11 = (t3 - t2) * TABLE_STEP;
    (
        h00 * c0 + h10 * p0 + h01 * c1 + h11 * p1,
        h00 * p0 + h10 * d0 + h01 * p1 + h11 * d1,
    )
}

/// Per axis, the fractions of the pixel's blur in each of the `NB` bins and
/// their derivatives by the centre coordinate and by the blur's extent;
/// only bins `lo..=hi` are non-zero.
struct Axis<const NB: usize> {
    f: [f64; NB],
    d_pos: [f64; NB],
    d_sigma: [f64; NB],
    /// Per bin, the difference of (a² − 1)·φ(a) over its edges: the third
    /// term of the correlation series (see [`normal`]).
    he2: [f64; NB],
    lo: usize,
    hi: usize,
}

/// Edges further than this many σ from the pixel change its value by under
/// 4e-6 of the contrast (under 0.001 grey levels): treated as fully on one side.
const EDGE_REACH_SIGMAS: f64 = 4.5;

/// Bins along one marker axis: outside, quiet zone, the pattern's cells,
/// quiet zone, outside. Edge k (between bins k − 1 and k, k = 1..NB−1) is
/// at k − 2 cells; bin 0 starts at −∞ and bin NB − 1 ends at +∞.
fn axis<const NB: usize>(pos: f64, sigma: f64) -> Axis<NB> {
    let mut out = Axis {
        f: [0.0; NB],
        d_pos: [0.0; NB],
        d_sigma: [0.0; NB],
        he2: [0.0; NB],
        lo: 0,
        hi: 0,
    };
    let reach = EDGE_REACH_SIGMAS * sigma;
    let k_lo = (pos + 2.0 - reach).ceil().max(1.0);
    let k_hi = (pos + 2.0 + reach).floor().min((NB - 1) as f64);
    if !(k_lo <= k_hi) {
        // No edge within reach: the pixel sees one bin only.
        let b = (pos + 2.0).floor().clamp(0.0, (NB - 1) as f64) as usize;
        out.f[b] = 1.0;
        out.lo = b;
        out.hi = b;
        return out;
    }
    let (k_lo, k_hi) = (k_lo as usize, k_hi as usize);
    // Below the first edge evaluated: Φ = 0, φ = 0.
    let (mut prev_cdf, mut prev_pdf, mut prev_a) = (0.0, 0.0, 0.0);
    for k in k_lo..=k_hi + 1 {
        // Edge k closes bin k − 1; past the last edge evaluated: Φ = 1, φ = 0.
        let (cdf, pdf, a) = if k <= k_hi {
            let a = ((k as f64 - 2.0) - pos) / sigma;
            let (c, p) = phi_cdf_pdf(a);
            (c, p, a)
        } else {
            (1.0, 0.0, 0.0)
        };
        let bin = k - 1;
        out.f[bin] = cdf - prev_cdf;
        out.d_pos[bin] = -(pdf - prev_pdf) / sigma;
        out.d_sigma[bin] = -(pdf * a - prev_pdf * prev_a) / sigma;
        out.he2[bin] = (a * a - 1.0) * pdf - (prev_a * prev_a - 1.0) * prev_pdf;
        prev_cdf = cdf;
        prev_pdf = pdf;
        prev_a = a;
    }
    out.lo = k_lo - 1;
    out.hi = k_hi;
    out
}

/// Refines a marker's corners by fitting its pattern (see the module docs).
/// `seed_px` are corners good to a fraction of a cell (the edge refinement's),
/// OpenCV order and convention. Fails, naming why, when the marker is too
/// small for the model (the largest cells it is used for are the detector's
/// choice: [`TEMPLATE_MAX_CELL_PX`]), its quiet zone leaves the image, the fit
/// does not settle near the seed, or the model does not explain the pixels.
pub(crate) fn refine_corners_template(
    scratch: &mut TemplateScratch,
    image: &GrayImage,
    seed_px: &[V2; 4],
    pattern: &MarkerPattern,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<TemplateFit, FitFailure> {
    if super::refine::check_image(image).is_err() {
        return Err(FitFailure::BadImage);
    }
    if pattern.validate().is_err() {
        return Err(FitFailure::BadPattern);
    }
    // The separable model is instantiated for the grid sizes of the supported
    // dictionaries (4×4 … 7×7 data bits plus the border).
    match pattern.cells {
        6 => fit::<10>(scratch, image, seed_px, pattern, intrinsics),
        7 => fit::<11>(scratch, image, seed_px, pattern, intrinsics),
        8 => fit::<12>(scratch, image, seed_px, pattern, intrinsics),
        9 => fit::<13>(scratch, image, seed_px, pattern, intrinsics),
        10 => fit::<14>(scratch, image, seed_px, pattern, intrinsics),
        11 => fit::<15>(scratch, image, seed_px, pattern, intrinsics),
        n => Err(FitFailure::GridSize(n)),
    }
}

/// Whites of the (NB × NB) bin grid, bin (i, j) = (along u, along v); the
/// outside bins are 0 (they have their own levels).
fn white_mask<const NB: usize>(pattern: &MarkerPattern) -> [[f64; NB]; NB] {
    let mut w = [[0.0; NB]; NB];
    for (i, col) in w.iter_mut().enumerate() {
        for (j, cell) in col.iter_mut().enumerate() {
            let outside = i == 0 || j == 0 || i == NB - 1 || j == NB - 1;
            let quiet = i == 1 || j == 1 || i == NB - 2 || j == NB - 2;
            *cell = if outside {
                0.0
            } else if quiet || pattern.is_white(i - 2, j - 2) {
                1.0
            } else {
                0.0
            };
        }
    }
    w
}

struct Normal {
    a: SMatrix<f64, NP, NP>,
    g: SVector<f64, NP>,
    cost: f64,
}

fn fit<const NB: usize>(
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
    scratch.weights.clear();
    scratch.weights.resize(count, 1.0);
    let degenerate = || FitFailure::Degenerate;
    {
        // Levels only: a linear solve at the seed geometry.
        let nrm = normal::<NB>(scratch, &mask, &params, &frame, true).ok_or_else(degenerate)?;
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
    // Residuals at the current parameters (left in the scratch by the last
    // evaluation there) → Huber weights → normal equations.
    let refresh = |scratch: &mut TemplateScratch, params: &SVector<f64, NP>| {
        update_weights(scratch)?;
        normal::<NB>(scratch, &mask, params, &frame, true).ok_or_else(degenerate)
    };
    normal::<NB>(scratch, &mask, &params, &frame, false).ok_or_else(degenerate)?;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut current = refresh(scratch, &params)?;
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
        let step = match (
            corners_of(&params, n, &frame),
            corners_of(&trial, n, &frame),
        ) {
            (Some(a), Some(b)) => (0..4).map(|k| (a[k] - b[k]).norm()).fold(0.0, f64::max),
            _ => f64::INFINITY,
        };
        match normal::<NB>(scratch, &mask, &trial, &frame, false) {
            Some(t) if t.cost < current.cost => {
                params = trial;
                lambda = (lambda / 3.0).max(1e-7);
                current = refresh(scratch, &params)?;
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
    normal::<NB>(scratch, &mask, &params, &frame, false).ok_or_else(degenerate)?;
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

/// Weighted normal equations of the model at `params` (residuals stored in
/// the scratch). With `jacobian` false only the cost is computed.
fn normal<const NB: usize>(
    scratch: &mut TemplateScratch,
    mask: &[[f64; NB]; NB],
    params: &SVector<f64, NP>,
    frame: &Frame,
    jacobian: bool,
) -> Option<Normal> {
    normal_blur_from::<NB>(scratch, mask, params, frame, jacobian, None)
}

/// [`normal`], with the blur's shape in marker cells (extent, ρ) taken from
/// `blur_mapping` instead of the parameters' mapping when given: the model
/// whose exact derivatives the Jacobian's geometric rows are (tests).
fn normal_blur_from<const NB: usize>(
    scratch: &mut TemplateScratch,
    mask: &[[f64; NB]; NB],
    params: &SVector<f64, NP>,
    frame: &Frame,
    jacobian: bool,
    blur_mapping: Option<&Matrix3<f64>>,
) -> Option<Normal> {
    let g = mapping(params);
    let sigma = params[SIGMA].max(1e-3);
    // Blur and pixel box, px² → local units.
    let s2 = sigma * sigma + 1.0 / 12.0;
    let s = s2.sqrt() / frame.width;
    let (b, wl, o) = (
        [params[BLACK], params[BLACK + 1], params[BLACK + 2]],
        [params[WHITE], params[WHITE + 1], params[WHITE + 2]],
        [
            params[OUTSIDE],
            params[OUTSIDE + 1],
            params[OUTSIDE + 2],
            params[OUTSIDE + 3],
        ],
    );
    let mut out = Normal {
        a: SMatrix::zeros(),
        g: SVector::zeros(),
        cost: 0.0,
    };
    let TemplateScratch {
        pixels,
        residuals,
        weights,
        ..
    } = scratch;
    residuals.clear();
    for (i, px) in pixels.iter().enumerate() {
        let wgt = weights.get(i).copied().unwrap_or(1.0);
        let (u, v, wz) = apply(&g, &px.p);
        if !(u.is_finite() && v.is_finite()) {
            return None;
        }
        let (bu, bv, bz, gb) = match blur_mapping {
            Some(gb) => {
                let (bu, bv, bz) = apply(gb, &px.p);
                (bu, bv, bz, gb)
            }
            None => (u, v, wz, &g),
        };
        let dudx = (gb[(0, 0)] - bu * gb[(2, 0)]) / bz;
        let dudy = (gb[(0, 1)] - bu * gb[(2, 1)]) / bz;
        let dvdx = (gb[(1, 0)] - bv * gb[(2, 0)]) / bz;
        let dvdy = (gb[(1, 1)] - bv * gb[(2, 1)]) / bz;
        let (grad_u, grad_v) = (
            (dudx * dudx + dudy * dudy).sqrt(),
            (dvdx * dvdx + dvdy * dvdy).sqrt(),
        );
        let sx = s * grad_u;
        let sy = s * grad_v;
        let ax = axis::<NB>(u, sx);
        let ay = axis::<NB>(v, sy);
        // White fraction and its derivatives: fxᵀ W fy.
        // Where the marker's axes are not perpendicular in the image, the
        // blur is correlated in marker cells (ρ): the bivariate normal's
        // tetrachoric series, Φ₂(a, b; ρ) = Φ(a)Φ(b) + φ(a)φ(b)·Σ ρᵏ/k!·
        // Heₖ₋₁(a)Heₖ₋₁(b), is separable term by term; three terms leave an
        // error of order ρ⁴/24 at cell corners (ρ up to 0.7 at 65° tilt).
        // The Jacobian keeps the uncorrelated term's derivatives only.
        let rho = ((dudx * dvdx + dudy * dvdy) / (grad_u * grad_v)).clamp(-0.95, 0.95);
        let (c1, c2, c3) = (
            rho * sx * sy,
            0.5 * rho * rho * sx * sy,
            rho * rho * rho / 6.0,
        );
        let (mut white, mut dw_du, mut dw_dv, mut dw_dsx, mut dw_dsy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut correlated = 0.0;
        // Only the bins the blur reaches (the outside bins have their own levels).
        let (i0, i1) = (ax.lo.max(1), ax.hi.min(NB - 2));
        let (j0, j1) = (ay.lo.max(1), ay.hi.min(NB - 2));
        for (ii, col) in mask.iter().enumerate().take(i1 + 1).skip(i0) {
            let (mut wf, mut wd, mut ws, mut wq) = (0.0, 0.0, 0.0, 0.0);
            for (jj, &m) in col.iter().enumerate().take(j1 + 1).skip(j0) {
                wf += m * ay.f[jj];
                wd += m * ay.d_pos[jj];
                ws += m * ay.d_sigma[jj];
                wq += m * ay.he2[jj];
            }
            white += ax.f[ii] * wf;
            dw_du += ax.d_pos[ii] * wf;
            dw_dsx += ax.d_sigma[ii] * wf;
            dw_dv += ax.f[ii] * wd;
            dw_dsy += ax.f[ii] * ws;
            // Δφ = −σ·d_pos and Δ(aφ) = −σ·d_sigma per bin.
            correlated += c1 * ax.d_pos[ii] * wd + c2 * ax.d_sigma[ii] * ws + c3 * ax.he2[ii] * wq;
        }
        white += correlated;
        let last = NB - 1;
        let inner = 1.0 - ax.f[0] - ax.f[last];
        let d_inner_du = -ax.d_pos[0] - ax.d_pos[last];
        let d_inner_dsx = -ax.d_sigma[0] - ax.d_sigma[last];
        // Outside fractions: left, right, top, bottom; and their derivatives by u, v, sx, sy.
        // The top and bottom strips span the inner bins: their correlated
        // terms sum over those bins, −(first + last) since all bins sum to 0.
        let strip = |j: usize| {
            -(c1 * ay.d_pos[j] * (ax.d_pos[0] + ax.d_pos[last])
                + c2 * ay.d_sigma[j] * (ax.d_sigma[0] + ax.d_sigma[last])
                + c3 * ay.he2[j] * (ax.he2[0] + ax.he2[last]))
        };
        let outs = [
            ax.f[0],
            ax.f[last],
            ay.f[0] * inner + strip(0),
            ay.f[last] * inner + strip(last),
        ];
        let d_outs = [
            [ax.d_pos[0], 0.0, ax.d_sigma[0], 0.0],
            [ax.d_pos[last], 0.0, ax.d_sigma[last], 0.0],
            [
                ay.f[0] * d_inner_du,
                ay.d_pos[0] * inner,
                ay.f[0] * d_inner_dsx,
                ay.d_sigma[0] * inner,
            ],
            [
                ay.f[last] * d_inner_du,
                ay.d_pos[last] * inner,
                ay.f[last] * d_inner_dsx,
                ay.d_sigma[last] * inner,
            ],
        ];
        let black = 1.0 - white - outs.iter().sum::<f64>();
        let (lx, ly) = (px.p.x, px.p.y);
        let lb = b[0] + b[1] * lx + b[2] * ly;
        let lw = wl[0] + wl[1] * lx + wl[2] * ly;
        let mut model = lb * black + lw * white;
        for k in 0..4 {
            model += o[k] * outs[k];
        }
        let r = px.value - model;
        residuals.push(r);
        out.cost += wgt * r * r;
        if !jacobian {
            continue;
        }
        // ∂model/∂(u, v, sx, sy): the levels weight the fractions' changes.
        let mut dq = [
            (lw - lb) * dw_du,
            (lw - lb) * dw_dv,
            (lw - lb) * dw_dsx,
            (lw - lb) * dw_dsy,
        ];
        for k in 0..4 {
            for (q, d) in dq.iter_mut().enumerate() {
                *d += (o[k] - lb) * d_outs[k][q];
            }
        }
        let mut row = [0.0; NP];
        // u = (g₀x + g₁y + g₂)/c, v = (g₃x + g₄y + g₅)/c, c = g₆x + g₇y + 1.
        let (x, y) = (px.p.x, px.p.y);
        let (du, dv) = (dq[0] / wz, dq[1] / wz);
        let dc = -(du * u + dv * v);
        row[..8].copy_from_slice(&[du * x, du * y, du, dv * x, dv * y, dv, dc * x, dc * y]);
        row[SIGMA] = (dq[2] * sx + dq[3] * sy) * sigma / s2;
        row[BLACK] = black;
        row[BLACK + 1] = black * lx;
        row[BLACK + 2] = black * ly;
        row[WHITE] = white;
        row[WHITE + 1] = white * lx;
        row[WHITE + 2] = white * ly;
        row[OUTSIDE..OUTSIDE + 4].copy_from_slice(&outs);
        for r1 in 0..NP {
            let wr = wgt * row[r1];
            if wr == 0.0 {
                continue;
            }
            out.g[r1] += wr * r;
            // The lower triangle, down column r1: contiguous in nalgebra's
            // column-major storage.
            for (r2, &v) in row.iter().enumerate().skip(r1) {
                out.a[(r2, r1)] += wr * v;
            }
        }
    }
    if jacobian {
        for r1 in 0..NP {
            for r2 in 0..r1 {
                out.a[(r2, r1)] = out.a[(r1, r2)];
            }
        }
    }
    Some(out)
}

/// The model fit of a small marker's corners (see the `vision::template` module
/// docs), with fresh buffers:
/// for tools and tests that refine one marker.
pub fn refine_corners_model(
    image: &GrayImage,
    seed_px: &[V2; 4],
    pattern: &MarkerPattern,
    intrinsics: Option<&CameraIntrinsics>,
) -> Result<[V2; 4], VisionError> {
    refine_corners_template(
        &mut TemplateScratch::default(),
        image,
        seed_px,
        pattern,
        intrinsics,
    )
    .map(|f| f.corners_px)
    .map_err(VisionError::from)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;
    use crate::synth::rig::look_at;
    use crate::synth::{Scene, SceneMarker};
    use crate::vision::{marker_pattern, refine_corners_edge, Dictionary};
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn tabulated_normal_matches_the_direct_one() {
        for i in -7000..=7000 {
            let x = i as f64 * 0.000_77;
            let (c, p) = phi_cdf_pdf(x);
            let (cd, pd) = phi_cdf_pdf_direct(x);
            let tol = if x.abs() < TABLE_MAX { 3e-8 } else { 1.5e-6 };
            assert!(
                (c - cd).abs() < tol && (p - pd).abs() < tol,
                "x {x}: {c} {p} vs {cd} {pd}"
            );
        }
        assert_eq!(phi_cdf_pdf(f64::NAN), (0.0, 0.0));
        assert_eq!(phi_cdf_pdf(7.0), (1.0, 0.0));
    }

    #[test]
    fn normal_distribution_is_accurate_and_consistent() {
        let (c0, p0) = phi_cdf_pdf(0.0);
        assert!((c0 - 0.5).abs() < 2e-7 && (p0 - 0.398_942_280_4).abs() < 1e-9);
        // Φ(1.96) = 0.975002105; Φ(−3) = 0.001349898.
        assert!((phi_cdf_pdf(1.96).0 - 0.975_002_105).abs() < 2e-7);
        assert!((phi_cdf_pdf(-3.0).0 - 0.001_349_898).abs() < 2e-7);
        let mut last = 0.0;
        for i in -60..=60 {
            let x = i as f64 * 0.1;
            let (c, p) = phi_cdf_pdf(x);
            assert!(c >= last, "Φ not monotonic at {x}");
            last = c;
            // φ is Φ's derivative.
            let d = (phi_cdf_pdf(x + 1e-4).0 - phi_cdf_pdf(x - 1e-4).0) / 2e-4;
            assert!((d - p).abs() < 2e-3, "x {x}: dΦ {d} vs φ {p}");
        }
    }

    #[test]
    fn axis_bins_sit_where_the_grid_is() {
        // Bin 1 is the quiet zone [−1, 0], bin 2 the first cell [0, 1].
        let a = axis::<12>(0.5, 0.05);
        assert!((a.f[2] - 1.0).abs() < 1e-9, "{:?}", a.f);
        let b = axis::<12>(0.0, 0.1);
        assert!(
            (b.f[1] - 0.5).abs() < 1e-6 && (b.f[2] - 0.5).abs() < 1e-6,
            "{:?}",
            b.f
        );
        let c = axis::<12>(-3.0, 0.2);
        assert!((c.f[0] - 1.0).abs() < 1e-9, "outside left: {:?}", c.f);
        let d = axis::<12>(8.5, 0.1);
        assert!(
            (d.f[10] - 1.0).abs() < 1e-9,
            "quiet zone right of 8 cells: {:?}",
            d.f
        );
    }

    #[test]
    fn jacobian_rows_match_finite_differences() {
        // One pixel at a time: then g = row·r and the row is g / r.
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let mask = white_mask::<12>(&pattern);
        let frame = Frame {
            centre: V2::new(100.0, 80.0),
            width: 24.0,
        };
        let corners = [(88.0, 68.0), (112.3, 68.4), (112.0, 92.1), (88.2, 91.7)]
            .map(|(x, y)| frame.to_local(V2::new(x, y)));
        let g = image_to_marker(&corners, 8.0).unwrap();
        let mut params = SVector::<f64, NP>::zeros();
        params
            .fixed_rows_mut::<8>(0)
            .copy_from_slice(&mapping_params(&g));
        params[SIGMA] = 0.9;
        let levels = [30.0, 2.0, -1.0, 220.0, -3.0, 4.0, 20.0, 25.0, 15.0, 18.0];
        for (k, l) in levels.iter().enumerate() {
            params[BLACK + k] = *l;
        }
        let mut checked = 0;
        // Pixels on the border's edges, a bit edge and the quiet zone's outer edge.
        for &(x, y) in &[
            (88.3, 75.0),
            (100.2, 68.1),
            (97.0, 80.4),
            (86.1, 84.0),
            (104.9, 91.9),
        ] {
            let mut scratch = TemplateScratch::default();
            scratch.pixels.push(Px {
                p: frame.to_local(V2::new(x, y)),
                value: 300.0,
            });
            scratch.weights.push(1.0);
            let at = normal::<12>(&mut scratch, &mask, &params, &frame, true).unwrap();
            let r = scratch.residuals[0];
            let mut numeric = [0.0; NP];
            for (q, d) in numeric.iter_mut().enumerate() {
                let h = if q < 8 { 1e-6 } else { 1e-5 };
                let mut up = params;
                up[q] += h;
                let mut down = params;
                down[q] -= h;
                let frozen = Some(&g);
                normal_blur_from::<12>(&mut scratch, &mask, &up, &frame, false, frozen).unwrap();
                let r_up = scratch.residuals[0];
                normal_blur_from::<12>(&mut scratch, &mask, &down, &frame, false, frozen).unwrap();
                let r_down = scratch.residuals[0];
                *d = -(r_up - r_down) / (2.0 * h);
            }
            // With the blur's shape frozen (what the Jacobian leaves out) the
            // geometric rows are the model's derivatives up to the ρ terms'
            // (small here: the marker is square to the image); the levels' exact.
            let scale = numeric[..8].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (q, &num) in numeric.iter().enumerate() {
                let analytic = at.g[q] / r;
                let tol = if q < 8 {
                    0.02 * scale + 1e-6
                } else if q == SIGMA {
                    // The ρ terms' dependence on σ is left out too.
                    0.1 * num.abs() + 1e-3
                } else {
                    1e-4 * (1.0 + num.abs())
                };
                assert!(
                    (num - analytic).abs() <= tol,
                    "pixel ({x}, {y}) parameter {q}: analytic {analytic} numeric {num}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 5 * NP);
    }

    #[test]
    fn axis_fractions_sum_to_one_and_match_their_derivatives() {
        for &(pos, sigma) in &[
            (-1.3, 0.4),
            (0.02, 0.3),
            (3.5, 0.8),
            (7.9, 0.05),
            (12.0, 0.5),
        ] {
            let a = axis::<12>(pos, sigma);
            let total: f64 = a.f.iter().sum();
            assert!(
                (total - 1.0).abs() < 1e-6,
                "pos {pos}: fractions sum to {total}"
            );
            let h = 1e-5;
            let (up, down) = (axis::<12>(pos + h, sigma), axis::<12>(pos - h, sigma));
            let (wide, narrow) = (axis::<12>(pos, sigma + h), axis::<12>(pos, sigma - h));
            for k in 0..12 {
                let d_pos = (up.f[k] - down.f[k]) / (2.0 * h);
                let d_sigma = (wide.f[k] - narrow.f[k]) / (2.0 * h);
                assert!((d_pos - a.d_pos[k]).abs() < 1e-3, "bin {k} at {pos}");
                assert!((d_sigma - a.d_sigma[k]).abs() < 1e-3, "bin {k} at {pos}");
            }
        }
    }

    /// An 8 cm tag36h11 marker at `distance_m` in front of a small camera
    /// (cells of about 2.4 px at 2.5 m), turned by `yaw_deg`, rolled by
    /// `roll_deg`, with black plastic touching its one-cell quiet zone.
    fn small_marker(distance_m: f64, yaw_deg: f64, roll_deg: f64, seed: u64) -> Scene {
        let cam = CameraIntrinsics::ideal(200, 150, 600.0);
        let mut scene = Scene::new(cam);
        let centre = Vector3::new(0.01, -0.02, distance_m);
        let facing = look_at(
            centre,
            centre * 2.0 - Vector3::new(yaw_deg.to_radians().sin(), 0.1, 0.0) * distance_m,
        );
        let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let mut marker = SceneMarker::new(pattern, 0.08, Pose::new(facing.rotation * roll, centre));
        marker.surround_cells = 2.0;
        marker.surround_level = 0.05;
        scene.markers.push(marker);
        scene.blur_sigma_px = 0.9;
        scene.noise_sigma = 2.0;
        scene.seed = seed;
        scene
    }

    #[test]
    fn model_fit_removes_the_edge_fits_repeated_error_on_small_markers() {
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let (mut edge_sq, mut model_sq, mut n) = (0.0, 0.0, 0);
        for (view, &(yaw, roll)) in [(-30.0, 10.0), (0.0, -35.0), (25.0, 60.0), (10.0, 170.0)]
            .iter()
            .enumerate()
        {
            let scene = small_marker(2.5, yaw, roll, view as u64);
            let truth = scene.marker_corners_px(0).unwrap();
            let image = scene.render();
            // A seed as the detector's would be: the edge fit from corners ~0.5 px off.
            let rough = truth.map(|c| c + V2::new(0.4, -0.3));
            let edge = refine_corners_edge(&image, &rough, pattern.cells, None).unwrap();
            let model = refine_corners_model(&image, &edge, &pattern, None).unwrap();
            for k in 0..4 {
                edge_sq += (edge[k] - truth[k]).norm_squared();
                model_sq += (model[k] - truth[k]).norm_squared();
                n += 2;
            }
        }
        let (edge_rms, model_rms) = ((edge_sq / n as f64).sqrt(), (model_sq / n as f64).sqrt());
        // Measured: edge 0.08–0.12 px, model about 0.015 px (noise included).
        assert!(model_rms < 0.035, "model fit corner RMS {model_rms:.4} px");
        assert!(
            model_rms < 0.4 * edge_rms,
            "model {model_rms:.4} px against edge {edge_rms:.4} px"
        );
    }

    #[test]
    fn model_fit_holds_for_markers_seen_at_a_grazing_angle() {
        // 15 cm at 1.2 m, 60° off its normal about its diagonal: the blur is
        // correlated in marker cells (ρ ≈ 0.6). Without the ρ terms the fit
        // repeated 0.1–0.2 px here (the review's numpy port of the model).
        let cam = CameraIntrinsics::ideal(260, 200, 600.0);
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let (mut sq, mut n) = (0.0, 0);
        for (i, roll) in [45.0f64, 135.0, -45.0].iter().enumerate() {
            let mut scene = Scene::new(cam);
            let centre = Vector3::new(0.0, 0.0, 1.2);
            let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 60f64.to_radians());
            let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll.to_radians());
            scene.markers.push(SceneMarker::new(
                pattern.clone(),
                0.15,
                Pose::new(tilt * spin, centre),
            ));
            scene.blur_sigma_px = 0.9;
            scene.noise_sigma = 1.0;
            scene.seed = i as u64;
            let truth = scene.marker_corners_px(0).unwrap();
            let image = scene.render();
            let edge = refine_corners_edge(&image, &truth.map(|c| c + V2::new(0.2, 0.2)), 8, None)
                .unwrap();
            let model = refine_corners_model(&image, &edge, &pattern, None).unwrap();
            for k in 0..4 {
                sq += (model[k] - truth[k]).norm_squared();
                n += 2;
            }
        }
        let rms = (sq / n as f64).sqrt();
        assert!(
            rms < 0.02,
            "model fit corner RMS {rms:.4} px at 60° about the diagonal"
        );
    }

    #[test]
    fn model_fit_never_returns_far_corners() {
        // Seeds up to most of a cell off: the fit either finds the marker
        // again (within 0.05 px) or says it did not settle — never a
        // corner somewhere between.
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let scene = small_marker(2.5, 15.0, 20.0, 9);
        let truth = scene.marker_corners_px(0).unwrap();
        let image = scene.render();
        let (mut found, mut refused) = (0, 0);
        for (i, shift) in [0.2, 0.5, 0.9, 1.3, 1.8].iter().enumerate() {
            let angle = i as f64 * 1.3;
            let offset = V2::new(angle.cos(), angle.sin()) * *shift;
            let seed = truth.map(|c| c + offset);
            match refine_corners_model(&image, &seed, &pattern, None) {
                Ok(c) => {
                    found += 1;
                    for k in 0..4 {
                        let e = (c[k] - truth[k]).norm();
                        assert!(e < 0.05, "seed {shift} px off: corner {k} off by {e:.3} px");
                    }
                }
                Err(e) => {
                    refused += 1;
                    assert!(matches!(e, VisionError::Degenerate(_)), "{e:?}");
                }
            }
        }
        assert!(found >= 2, "found {found}, refused {refused}");
    }

    #[test]
    fn model_fit_rejects_what_it_cannot_model() {
        let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
        let scene = small_marker(2.5, 0.0, 0.0, 1);
        let truth = scene.marker_corners_px(0).unwrap();
        let image = scene.render();
        // A quiet zone outside the image.
        let off = truth.map(|c| c - V2::new(truth[0].x - 1.0, 0.0));
        let e = refine_corners_model(&image, &off, &pattern, None).unwrap_err();
        assert!(e.to_string().contains("leaves the image"), "{e}");
        // A grid size without a model.
        let wrong = MarkerPattern::solid_black(4);
        let e = refine_corners_model(&image, &truth, &wrong, None).unwrap_err();
        assert!(e.to_string().contains("6 to 11 cells"), "{e}");
        // An empty image region (no marker): no contrast or no convergence.
        let blank = GrayImage {
            width: 200,
            height: 150,
            pixels: vec![128; 200 * 150],
        };
        assert!(refine_corners_model(&blank, &truth, &pattern, None).is_err());
    }
}
