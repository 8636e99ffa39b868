//! The model of a pixel's grey level (see the module docs of `vision::template`)
//! and its weighted normal equations.

use super::mapping::{apply, mapping, Frame};
use super::{MarkerPattern, TemplateScratch, BLACK, GAMMA, L_REF, NP, OUTSIDE, SIGMA, WHITE};
use nalgebra::{Matrix3, SMatrix, SVector};

/// Φ(x), the standard normal distribution, with φ(x) (Abramowitz & Stegun
/// 7.1.26 for erf: absolute error below 1.5e-7, far under a grey level).
pub(crate) fn phi_cdf_pdf_direct(x: f64) -> (f64, f64) {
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
pub(super) const TABLE_MAX: f64 = 5.0;
const TABLE_STEP: f64 = 1.0 / 32.0;
const TABLE_LEN: usize = 321;

/// Per node: Φ, φ and φ′.
pub(super) type NormalTable = [[f64; 3]; TABLE_LEN];

pub(super) fn normal_table() -> &'static NormalTable {
    static TABLE: std::sync::OnceLock<NormalTable> = std::sync::OnceLock::new();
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

#[cfg(test)]
pub(super) fn phi_cdf_pdf(x: f64) -> (f64, f64) {
    phi_cdf_pdf_from(normal_table(), x)
}

/// Φ(x) and φ(x) from the table, which the caller fetches once (not once a
/// call: its lazy initialisation is checked on every fetch).
#[inline]
pub(super) fn phi_cdf_pdf_from(table: &NormalTable, x: f64) -> (f64, f64) {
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
pub(super) struct Axis<const NB: usize> {
    pub(super) f: [f64; NB],
    pub(super) d_pos: [f64; NB],
    pub(super) d_sigma: [f64; NB],
    /// Per bin, the difference of (a² − 1)·φ(a) over its edges: the third
    /// term of the correlation series (see [`evaluate`]).
    pub(super) he2: [f64; NB],
    pub(super) lo: usize,
    pub(super) hi: usize,
}

/// ⌈x⌉ without a call: x86-64's baseline has no rounding instruction, so
/// `f64::ceil` is a libm call (the fit takes three of these a pixel and
/// axis). Equal to `f64::ceil` but for the sign of a zero result.
#[inline]
pub(super) fn ceil(x: f64) -> f64 {
    // From 2⁵² on every f64 is an integer; NaN and ±∞ fail the test too.
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t < x {
            t + 1.0
        } else {
            t
        }
    } else {
        x
    }
}

/// ⌊x⌋ likewise ([`ceil`]).
#[inline]
pub(super) fn floor(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x
    }
}

/// Edges further than this many σ from the pixel change its value by under
/// 4e-6 of the contrast (under 0.001 grey levels): treated as fully on one side.
const EDGE_REACH_SIGMAS: f64 = 4.5;

impl<const NB: usize> Axis<NB> {
    pub(super) fn new() -> Self {
        Axis {
            f: [0.0; NB],
            d_pos: [0.0; NB],
            d_sigma: [0.0; NB],
            he2: [0.0; NB],
            lo: 0,
            hi: 0,
        }
    }

    /// Sets the bins for a pixel at `pos` (cells) with blur `sigma` (cells).
    /// Bins along one marker axis: outside, quiet zone, the pattern's cells,
    /// quiet zone, outside. Edge k (between bins k − 1 and k, k = 1..NB−1) is
    /// at k − 2 cells; bin 0 starts at −∞ and bin NB − 1 ends at +∞.
    ///
    /// One `Axis` serves every pixel of an evaluation: only the last pixel's
    /// bins `lo..=hi` are cleared, not the whole arrays (twice a pixel, that
    /// zeroing was a measurable part of the fit).
    pub(super) fn set(&mut self, pos: f64, sigma: f64, table: &NormalTable) {
        for b in self.lo..=self.hi {
            self.f[b] = 0.0;
            self.d_pos[b] = 0.0;
            self.d_sigma[b] = 0.0;
            self.he2[b] = 0.0;
        }
        let reach = EDGE_REACH_SIGMAS * sigma;
        let k_lo = ceil(pos + 2.0 - reach).max(1.0);
        let k_hi = floor(pos + 2.0 + reach).min((NB - 1) as f64);
        if !(k_lo <= k_hi) {
            // No edge within reach: the pixel sees one bin only.
            let b = floor(pos + 2.0).clamp(0.0, (NB - 1) as f64) as usize;
            self.f[b] = 1.0;
            self.lo = b;
            self.hi = b;
            return;
        }
        let (k_lo, k_hi) = (k_lo as usize, k_hi as usize);
        // One division for the axis, not three a bin (the divisions were the
        // axis' cost). The only change of this module's arithmetic for speed:
        // corners move by ~1e-13 px (last bits).
        let inv_sigma = 1.0 / sigma;
        // Below the first edge evaluated: Φ = 0, φ = 0.
        let (mut prev_cdf, mut prev_pdf, mut prev_a) = (0.0, 0.0, 0.0);
        for k in k_lo..=k_hi + 1 {
            // Edge k closes bin k − 1; past the last edge evaluated: Φ = 1, φ = 0.
            let (cdf, pdf, a) = if k <= k_hi {
                let a = ((k as f64 - 2.0) - pos) * inv_sigma;
                let (c, p) = phi_cdf_pdf_from(table, a);
                (c, p, a)
            } else {
                (1.0, 0.0, 0.0)
            };
            let bin = k - 1;
            self.f[bin] = cdf - prev_cdf;
            self.d_pos[bin] = -(pdf - prev_pdf) * inv_sigma;
            self.d_sigma[bin] = -(pdf * a - prev_pdf * prev_a) * inv_sigma;
            self.he2[bin] = (a * a - 1.0) * pdf - (prev_a * prev_a - 1.0) * prev_pdf;
            prev_cdf = cdf;
            prev_pdf = pdf;
            prev_a = a;
        }
        self.lo = k_lo - 1;
        self.hi = k_hi;
    }
}

/// A fresh [`Axis`] set for one pixel (tests).
#[cfg(test)]
pub(super) fn axis<const NB: usize>(pos: f64, sigma: f64) -> Axis<NB> {
    let mut out = Axis::new();
    out.set(pos, sigma, normal_table());
    out
}

/// Whites of the (NB × NB) bin grid, bin (i, j) = (along u, along v); the
/// outside bins are 0 (they have their own levels).
pub(super) fn white_mask<const NB: usize>(pattern: &MarkerPattern) -> [[f64; NB]; NB] {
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

/// The weighted normal equations JᵀWJ, JᵀWr and the cost rᵀWr.
pub(super) struct Normal {
    pub(super) a: SMatrix<f64, NP, NP>,
    pub(super) g: SVector<f64, NP>,
    pub(super) cost: f64,
}

/// Evaluates the model at `params`: its residuals, and with `rows` its
/// Jacobian rows, into the scratch; returns the cost with the scratch's
/// weights. The rows are kept so that a trial step the fit accepts needs no
/// second evaluation for its normal equations ([`normal_equations`]).
pub(super) fn evaluate<const NB: usize>(
    scratch: &mut TemplateScratch,
    mask: &[[f64; NB]; NB],
    params: &SVector<f64, NP>,
    frame: &Frame,
    rows: bool,
) -> Option<f64> {
    evaluate_blur_from::<NB>(scratch, mask, params, frame, rows, None)
}

/// [`evaluate`], with the blur's shape in marker cells (extent, ρ) taken from
/// `blur_mapping` instead of the parameters' mapping when given: the model
/// whose exact derivatives the Jacobian's geometric rows are (tests).
pub(super) fn evaluate_blur_from<const NB: usize>(
    scratch: &mut TemplateScratch,
    mask: &[[f64; NB]; NB],
    params: &SVector<f64, NP>,
    frame: &Frame,
    rows: bool,
    blur_mapping: Option<&Matrix3<f64>>,
) -> Option<f64> {
    // Two instances: a cost-only evaluation computes no derivatives.
    if rows {
        evaluate_impl::<NB, true>(scratch, mask, params, frame, blur_mapping)
    } else {
        evaluate_impl::<NB, false>(scratch, mask, params, frame, blur_mapping)
    }
}

/// The weighted normal equations from the residuals and Jacobian rows of the
/// last evaluation ([`evaluate`] with rows) and the scratch's weights.
pub(super) fn normal_equations(scratch: &TemplateScratch) -> Normal {
    debug_assert_eq!(scratch.rows.len(), scratch.residuals.len());
    // The lower triangle by columns, in plain arrays: the zipped slices
    // vectorise (each entry is still summed pixel by pixel, in order).
    let mut a = [[0.0; NP]; NP];
    let mut g = [0.0; NP];
    let mut cost = 0.0;
    for (i, (row, &r)) in scratch.rows.iter().zip(&scratch.residuals).enumerate() {
        let wgt = scratch.weights.get(i).copied().unwrap_or(1.0);
        cost += wgt * r * r;
        for (r1, col) in a.iter_mut().enumerate() {
            let wr = wgt * row[r1];
            if wr == 0.0 {
                continue;
            }
            g[r1] += wr * r;
            for (entry, &v) in col[r1..].iter_mut().zip(&row[r1..]) {
                *entry += wr * v;
            }
        }
    }
    let mut out = Normal {
        a: SMatrix::zeros(),
        g: SVector::from(g),
        cost,
    };
    for (r1, col) in a.iter().enumerate() {
        for (r2, &v) in col.iter().enumerate().skip(r1) {
            out.a[(r2, r1)] = v;
            out.a[(r1, r2)] = v;
        }
    }
    out
}

fn evaluate_impl<const NB: usize, const ROWS: bool>(
    scratch: &mut TemplateScratch,
    mask: &[[f64; NB]; NB],
    params: &SVector<f64, NP>,
    frame: &Frame,
    blur_mapping: Option<&Matrix3<f64>>,
) -> Option<f64> {
    let g = mapping(params);
    let sigma = params[SIGMA].max(1e-3);
    let gamma = params[GAMMA].max(0.1);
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
    let mut cost = 0.0;
    let TemplateScratch {
        pixels,
        residuals,
        weights,
        rows,
        ..
    } = scratch;
    residuals.clear();
    rows.clear();
    let table = normal_table();
    let (mut ax, mut ay) = (Axis::<NB>::new(), Axis::<NB>::new());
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
        ax.set(u, sx, table);
        ay.set(v, sy, table);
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
        // Linear light…
        let mut linear = lb * black + lw * white;
        for k in 0..4 {
            linear += o[k] * outs[k];
        }
        // …through the camera's response: L_REF·(S/L_REF)^(1/γ), continued
        // as its tangent below a tiny S (a fit's trial levels may dip under 0).
        let s_floor = 1e-6 * L_REF;
        let s_eval = linear.max(s_floor);
        let ln_ratio = (s_eval / L_REF).ln();
        let curve = L_REF * (ln_ratio / gamma).exp();
        let slope = curve / (gamma * s_eval);
        let model = curve + slope * (linear - s_eval);
        let r = px.value - model;
        residuals.push(r);
        cost += wgt * r * r;
        if !ROWS {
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
        // Every parameter but γ reaches the model through S.
        for d in dq.iter_mut() {
            *d *= slope;
        }
        let mut row = [0.0; NP];
        // u = (g₀x + g₁y + g₂)/c, v = (g₃x + g₄y + g₅)/c, c = g₆x + g₇y + 1.
        let (x, y) = (px.p.x, px.p.y);
        let (du, dv) = (dq[0] / wz, dq[1] / wz);
        let dc = -(du * u + dv * v);
        row[..8].copy_from_slice(&[du * x, du * y, du, dv * x, dv * y, dv, dc * x, dc * y]);
        row[SIGMA] = (dq[2] * sx + dq[3] * sy) * sigma / s2;
        row[BLACK] = slope * black;
        row[BLACK + 1] = slope * black * lx;
        row[BLACK + 2] = slope * black * ly;
        row[WHITE] = slope * white;
        row[WHITE + 1] = slope * white * lx;
        row[WHITE + 2] = slope * white * ly;
        for k in 0..4 {
            row[OUTSIDE + k] = slope * outs[k];
        }
        row[GAMMA] = -curve * ln_ratio / (gamma * gamma);
        rows.push(row);
    }
    Some(cost)
}
