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
//!   enters only through its blur. Where that blur is not one level (an
//!   object's edge touching part of a side), it leaves structured residuals
//!   in the quiet zone's outer band and pulls the corners (0.03–0.04 px on
//!   the rendered lab's table marker in one frame of six): a second pass
//!   then leaves that side's band out, where the cells are large enough to
//!   keep some quiet zone beside the border (`fit::quiet_reach`). The quiet
//!   zone is the standard one cell: a narrower printed margin biases the fit
//!   (0.05 px at 0.75 cell).
//!
//! - the levels are linear light, and the pixel's grey level is the blurred
//!   light through the camera's response, `255·(S/255)^(1/γ)`: a colour
//!   camera's gamma curve (γ ≈ 2.2) moves every edge towards its dark side
//!   (0.33 px at σ 0.8 px for the edge fit), which a linear model would take
//!   for a smaller marker (docs/vision-accuracy.md, "The camera's response").
//!
//! Solved by Levenberg–Marquardt with Huber weights over 20 parameters: the
//! 8 entries of `G` (in coordinates centred on the marker and scaled by its
//! side, g₂₂ = 1), σ, 10 levels and γ (started at 1). The Jacobian is analytic but leaves out
//! how the blur's extent in cells and ρ change with `G` (a few per cent of
//! the geometric rows; the fixed point is the model's least-squares one all
//! the same, since the residuals are exact). A fit whose residuals hold
//! more than 5 % of pixels beyond 3 robust σ is refused: the model does not
//! hold there.
//!
//! A marker that has not moved since the last frame (the table marker) starts
//! from that frame's fit ([`WarmStart`]): the same minimum in fewer
//! iterations.
//!
//! Files: `model` (the grey-level model and its normal equations), `fit`
//! (the Levenberg–Marquardt driver and its checks), `mapping` (the marker's
//! projective mapping and the fit's local coordinates).

mod fit;
mod mapping;
mod model;

#[cfg(test)]
mod tests;

pub(crate) use model::phi_cdf_pdf_direct;

use super::{MarkerPattern, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use fit::fit;
use nalgebra::Vector2;

type V2 = Vector2<f64>;

/// Parameters: the mapping's 8 entries (g₀₀ … g₂₁), blur σ, black (3), white (3),
/// outside (4), the camera's response exponent γ.
const NP: usize = 20;
const SIGMA: usize = 8;
const BLACK: usize = 9;
const WHITE: usize = 12;
const OUTSIDE: usize = 15;
const GAMMA: usize = 19;
/// The grey level the response curve is normalised at: a pixel's value is
/// `L_REF · (S / L_REF)^(1/γ)` for the blurred linear light `S` (the levels
/// are linear light in these units), so the levels stay near their grey
/// values whatever γ is.
const L_REF: f64 = 255.0;
/// γ the fit may end with: outside it the model does not hold.
const GAMMA_RANGE: (f64, f64) = (0.4, 3.5);

/// How far into the quiet zone the fitted pixels reach, in cells: all of it.
/// Beyond it is the unknown surround, which the model sees only as blur.
const ROI_QUIET_CELLS: f64 = 1.0;
/// Largest cell the fit is for, px. The edge refinement repeats 0.005–0.009 px
/// on clean views of any cell size, but where clutter touches the quiet zone
/// it repeats 0.08 px at 6.5 px cells (blur σ 1.3 px), which the fit brings
/// to 0.01 px (the coverage test's table marker: a 0.7° yaw error became
/// 0.04°). At 8.5 px cells (the 15 cm table marker at 2 m, 1280×720) the
/// edges still repeat a view's error that the fit does not: fitted, the
/// sessions' yaw error fell from −0.11° to −0.03° on our renderer (still
/// head) and from +0.12…0.15° to +0.05…0.07° through a second, gamma-encoded
/// image formation (swaying head; docs/accuracy.md, session 10). At 12.9 px
/// (1920×1080) the edges were the better of the two (0.3–0.8 mm against
/// 0.8–1.4 mm), hence 10. The cost: a 1280×720 frame took 4.5× as long with
/// the table marker fitted, 2.7× since the fit of a still marker starts from
/// its last frame's (docs/performance.md).
pub(crate) const TEMPLATE_MAX_CELL_PX: f64 = 10.0;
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
    /// Local coordinates ([`mapping::Frame`]); also the lighting gradient's coordinates.
    p: V2,
    value: f64,
}

/// Caller-owned buffers (the detector keeps one): no allocation once grown.
#[derive(Debug, Default)]
pub(crate) struct TemplateScratch {
    pixels: Vec<Px>,
    residuals: Vec<f64>,
    weights: Vec<f64>,
    /// The Jacobian rows of the last evaluation (see `model::evaluate`).
    rows: Vec<[f64; NP]>,
    white: Vec<f64>,
}

impl TemplateScratch {
    /// Buffers for the largest marker of `cells` cells a side that the fit
    /// takes ([`TEMPLATE_MAX_CELL_PX`]), with room for perspective: so that a
    /// large marker first seen mid-session does not allocate on the worker.
    pub(crate) fn for_cells(cells: usize) -> Self {
        let side = (cells as f64 + 2.0 * ROI_QUIET_CELLS) * TEMPLATE_MAX_CELL_PX;
        let pixels = (1.3 * side * side) as usize;
        TemplateScratch {
            pixels: Vec::with_capacity(pixels),
            residuals: Vec::with_capacity(pixels),
            weights: Vec::with_capacity(pixels),
            rows: Vec::with_capacity(pixels),
            white: Vec::with_capacity(pixels),
        }
    }
}

/// The result of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TemplateFit {
    /// OpenCV order and pixel convention, distorted (image) pixels.
    pub corners_px: [V2; 4],
    /// The same, undistorted.
    pub corners_u: [V2; 4],
    /// Fitted blur σ, px (pixel box excluded).
    pub blur_sigma_px: f64,
    /// Fitted response exponent: 1 for a linear camera, about 2.2 for an
    /// sRGB-like colour camera.
    pub response_gamma: f64,
    /// Root mean square of the residuals, grey levels.
    pub residual_rms: f64,
    /// Fraction of pixels more than [`OUTLIER_SIGMAS`] robust σ off the model.
    pub outlier_fraction: f64,
    /// Black-to-white contrast at the marker's centre, grey levels.
    pub contrast: f64,
    pub iterations: usize,
    /// Pixels fitted.
    pub pixels: usize,
    /// Sides whose cluttered surround was left out (a second pass; see `fit`).
    pub sides_inset: usize,
    /// Where the next frame's fit of an unmoved marker may start.
    pub warm: WarmStart,
    /// Whether this fit started from a previous one's (a warm start that
    /// failed is fitted again cold).
    pub warm_started: bool,
}

/// A finished fit's parameters in its local coordinates: the start of the
/// next frame's fit of the same marker when it has not moved, which then
/// takes a few iterations instead of a cold start's 7–11 (the fitted
/// corners are the same minimum, to the convergence tolerance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct WarmStart {
    centre: V2,
    width: f64,
    params: nalgebra::SVector<f64, NP>,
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
    Response(f64),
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
            FitFailure::Response(g) => write!(
                f,
                "the model fit ended with response exponent γ {g:.2} (outside {:.2}–{:.2})",
                GAMMA_RANGE.0, GAMMA_RANGE.1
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
    warm: Option<&WarmStart>,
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
        6 => fit::<10>(scratch, image, seed_px, pattern, intrinsics, warm),
        7 => fit::<11>(scratch, image, seed_px, pattern, intrinsics, warm),
        8 => fit::<12>(scratch, image, seed_px, pattern, intrinsics, warm),
        9 => fit::<13>(scratch, image, seed_px, pattern, intrinsics, warm),
        10 => fit::<14>(scratch, image, seed_px, pattern, intrinsics, warm),
        11 => fit::<15>(scratch, image, seed_px, pattern, intrinsics, warm),
        n => Err(FitFailure::GridSize(n)),
    }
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
        None,
    )
    .map(|f| f.corners_px)
    .map_err(VisionError::from)
}
