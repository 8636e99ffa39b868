//! Exact 2-D coverage helpers: polygon clipping, areas, the pixel-local
//! homography, polygon filling with area coverage, and the Gaussian blur.

use nalgebra::Matrix3;

pub(crate) type P2 = (f64, f64);

/// Sutherland–Hodgman clip of `inp` by the half-plane `a·x + b·y + c ≥ 0`.
/// Exact in area for any simple subject polygon (concave ones may gain
/// zero-area slivers, which do not change the area).
pub(crate) fn clip_halfplane(inp: &[P2], out: &mut Vec<P2>, a: f64, b: f64, c: f64) {
    out.clear();
    let n = inp.len();
    if n == 0 {
        return;
    }
    let f = |p: P2| a * p.0 + b * p.1 + c;
    for i in 0..n {
        let p = inp[i];
        let q = inp[(i + 1) % n];
        let (fp, fq) = (f(p), f(q));
        if fp >= 0.0 {
            out.push(p);
        }
        if (fp >= 0.0) != (fq >= 0.0) {
            let k = fp / (fp - fq);
            out.push((p.0 + k * (q.0 - p.0), p.1 + k * (q.1 - p.1)));
        }
    }
}

/// Clips `poly` to the axis-aligned rectangle [x0, x1] × [y0, y1]; the result is in `a`.
pub(crate) fn clip_rect(
    poly: &[P2],
    a: &mut Vec<P2>,
    b: &mut Vec<P2>,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
) {
    clip_halfplane(poly, a, 1.0, 0.0, -x0);
    clip_halfplane(a, b, -1.0, 0.0, x1);
    clip_halfplane(b, a, 0.0, 1.0, -y0);
    clip_halfplane(a, b, 0.0, -1.0, y1);
    std::mem::swap(a, b);
}

/// Absolute area (shoelace).
pub(crate) fn area(poly: &[P2]) -> f64 {
    signed_area(poly).abs()
}

pub(crate) fn signed_area(poly: &[P2]) -> f64 {
    let n = poly.len();
    let mut s = 0.0;
    for i in 0..n {
        let p = poly[i];
        let q = poly[(i + 1) % n];
        s += p.0 * q.1 - q.0 * p.1;
    }
    0.5 * s
}

/// Whether a quadrilateral is strictly convex (either orientation).
pub(crate) fn is_convex_quad(q: &[P2; 4]) -> bool {
    let mut sign = 0.0;
    for i in 0..4 {
        let a = q[i];
        let b = q[(i + 1) % 4];
        let c = q[(i + 2) % 4];
        let cross = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
        if !cross.is_finite() || cross.abs() <= 1e-300 {
            return false;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    true
}

/// The projective map of the unit square onto `quad` ((0,0)→q0, (1,0)→q1,
/// (1,1)→q2, (0,1)→q3), Heckbert's closed form; `None` when degenerate.
pub(crate) fn square_to_quad(q: &[P2; 4]) -> Option<Matrix3<f64>> {
    let [(x0, y0), (x1, y1), (x2, y2), (x3, y3)] = *q;
    let sx = x0 - x1 + x2 - x3;
    let sy = y0 - y1 + y2 - y3;
    let (dx1, dx2, dy1, dy2) = (x1 - x2, x3 - x2, y1 - y2, y3 - y2);
    let den = dx1 * dy2 - dx2 * dy1;
    if den.is_nan() || den.abs() <= 1e-300 {
        return None;
    }
    let g = (sx * dy2 - dx2 * sy) / den;
    let h = (dx1 * sy - sx * dy1) / den;
    let m = Matrix3::new(
        x1 - x0 + g * x1,
        x3 - x0 + h * x3,
        x0,
        y1 - y0 + g * y1,
        y3 - y0 + h * y3,
        y0,
        g,
        h,
        1.0,
    );
    m.iter().all(|v| v.is_finite()).then_some(m)
}

#[inline]
pub(crate) fn apply_h(m: &Matrix3<f64>, p: P2) -> P2 {
    let w = m[(2, 0)] * p.0 + m[(2, 1)] * p.1 + m[(2, 2)];
    (
        (m[(0, 0)] * p.0 + m[(0, 1)] * p.1 + m[(0, 2)]) / w,
        (m[(1, 0)] * p.0 + m[(1, 1)] * p.1 + m[(1, 2)]) / w,
    )
}

/// Scratch buffers for clipping, reused across pixels.
#[derive(Default)]
pub(crate) struct Scratch {
    pub a: Vec<P2>,
    pub b: Vec<P2>,
}

/// How a filled polygon is painted (reflectance, 0 = black ink, 1 = white paper).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Paint {
    Solid(f64),
    /// Linear ramp: level `l0` at `origin`, changing by `(l1 − l0)` per `1/len` along `dir`.
    Linear {
        origin: P2,
        dir: P2,
        len: f64,
        l0: f64,
        l1: f64,
    },
}

impl Paint {
    fn at(&self, p: P2) -> f64 {
        match *self {
            Paint::Solid(l) => l,
            Paint::Linear {
                origin,
                dir,
                len,
                l0,
                l1,
            } => {
                let s = ((p.0 - origin.0) * dir.0 + (p.1 - origin.1) * dir.1) / len;
                l0 + (l1 - l0) * s.clamp(0.0, 1.0)
            }
        }
    }
}

/// Composites a polygon given in pixel coordinates over `buf` with its exact
/// area coverage per pixel (OpenCV pixel-centre convention).
pub(crate) fn fill_polygon(
    buf: &mut [f32],
    width: usize,
    height: usize,
    poly: &[P2],
    paint: Paint,
    scratch: &mut Scratch,
) {
    if poly.len() < 3 || poly.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
        return;
    }
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in poly {
        xmin = xmin.min(p.0);
        xmax = xmax.max(p.0);
        ymin = ymin.min(p.1);
        ymax = ymax.max(p.1);
    }
    let u0 = (xmin + 0.5).floor().max(0.0) as usize;
    let v0 = (ymin + 0.5).floor().max(0.0) as usize;
    let u1 = (xmax + 0.5).floor().min(width as f64 - 1.0);
    let v1 = (ymax + 0.5).floor().min(height as f64 - 1.0);
    if u1 < 0.0 || v1 < 0.0 {
        return;
    }
    let (u1, v1) = (u1 as usize, v1 as usize);
    // A convex polygon allows a fast interior/exterior test by edge distances.
    let convex = is_convex(poly);
    let orient = signed_area(poly).signum();
    let edges: Vec<(f64, f64, f64)> = (0..poly.len())
        .map(|i| {
            let p = poly[i];
            let q = poly[(i + 1) % poly.len()];
            let (dx, dy) = (q.0 - p.0, q.1 - p.1);
            let n = (dx * dx + dy * dy).sqrt().max(1e-300);
            // Distance to the edge line, positive inside.
            let (a, b) = (-dy * orient / n, dx * orient / n);
            (a, b, -(a * p.0 + b * p.1))
        })
        .collect();
    for v in v0..=v1 {
        for u in u0..=u1 {
            let (x, y) = (u as f64, v as f64);
            let cover = if convex {
                let mut min_d = f64::MAX;
                for &(a, b, c) in &edges {
                    min_d = min_d.min(a * x + b * y + c);
                }
                if min_d >= std::f64::consts::FRAC_1_SQRT_2 {
                    1.0
                } else if min_d <= -std::f64::consts::FRAC_1_SQRT_2 {
                    0.0
                } else {
                    pixel_coverage(poly, x, y, scratch)
                }
            } else {
                pixel_coverage(poly, x, y, scratch)
            };
            if cover > 0.0 {
                let i = v * width + u;
                let level = paint.at((x, y));
                buf[i] = ((1.0 - cover) * buf[i] as f64 + cover * level) as f32;
            }
        }
    }
}

fn pixel_coverage(poly: &[P2], x: f64, y: f64, s: &mut Scratch) -> f64 {
    clip_rect(poly, &mut s.a, &mut s.b, x - 0.5, x + 0.5, y - 0.5, y + 0.5);
    area(&s.a).min(1.0)
}

fn is_convex(poly: &[P2]) -> bool {
    let n = poly.len();
    let mut sign = 0.0;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let c = poly[(i + 2) % n];
        let cross = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
        if cross != 0.0 {
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                return false;
            }
        }
    }
    sign != 0.0
}

/// Separable Gaussian blur with edge replication; the kernel is symmetric and
/// normalised, so edges do not move.
pub(crate) fn gaussian_blur(
    buf: &mut [f32],
    tmp: &mut Vec<f32>,
    width: usize,
    height: usize,
    sigma: f64,
) {
    if sigma.is_nan() || sigma <= 1e-3 || width == 0 || height == 0 {
        return;
    }
    let r = (4.0 * sigma).ceil() as isize;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let mut k: Vec<f32> = k.iter().map(|&v| v as f32).collect();
    // Put the f32 rounding into the centre tap so the taps sum to 1 in f32
    // too; otherwise a flat image would brighten by ~1e-7 per pass.
    let others: f64 = k.iter().map(|&v| v as f64).sum::<f64>() - k[r as usize] as f64;
    k[r as usize] = (1.0 - others) as f32;
    tmp.clear();
    tmp.resize(width * height, 0.0);
    let h = height as isize;
    // Horizontal pass into tmp: one edge-replicated padded row, then one
    // vectorisable multiply-add per tap.
    let ru = r as usize;
    let mut padded = vec![0.0f32; width + 2 * ru];
    for y in 0..height {
        let row = &buf[y * width..(y + 1) * width];
        padded[..ru].fill(row[0]);
        padded[ru..ru + width].copy_from_slice(row);
        padded[ru + width..].fill(row[width - 1]);
        let out = &mut tmp[y * width..(y + 1) * width];
        out.fill(0.0);
        for (j, &kv) in k.iter().enumerate() {
            for (o, s) in out.iter_mut().zip(&padded[j..j + width]) {
                *o += kv * s;
            }
        }
    }
    // Vertical pass back into buf, row by row for cache friendliness.
    for y in 0..h {
        let out_row = y as usize * width;
        buf[out_row..out_row + width].fill(0.0);
        for (j, kv) in k.iter().enumerate() {
            let yi = (y + j as isize - r).clamp(0, h - 1) as usize;
            let src = &tmp[yi * width..(yi + 1) * width];
            let dst = &mut buf[out_row..out_row + width];
            for (d, s) in dst.iter_mut().zip(src) {
                *d += kv * s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_and_area() {
        let tri = [(0.0, 0.0), (2.0, 0.0), (0.0, 2.0)];
        let mut s = Scratch::default();
        clip_rect(&tri, &mut s.a, &mut s.b, 0.0, 1.0, 0.0, 1.0);
        // The unit square minus nothing: the hypotenuse x + y = 2 only touches (1,1).
        assert!((area(&s.a) - 1.0).abs() < 1e-12);
        clip_rect(&tri, &mut s.a, &mut s.b, 0.5, 1.5, 0.5, 1.5);
        assert!((area(&s.a) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn homography_maps_corners() {
        let q = [(1.0, 1.0), (3.0, 1.5), (2.5, 4.0), (0.5, 3.0)];
        let m = square_to_quad(&q).unwrap();
        for (s, e) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .zip(q)
        {
            let p = apply_h(&m, *s);
            assert!((p.0 - e.0).abs() < 1e-12 && (p.1 - e.1).abs() < 1e-12);
        }
        assert!(is_convex_quad(&q));
        assert!(!is_convex_quad(&[
            (0.0, 0.0),
            (1.0, 0.0),
            (0.2, 0.2),
            (0.0, 1.0)
        ]));
    }

    #[test]
    fn blur_preserves_mass_and_symmetry() {
        let (w, h) = (31, 5);
        let mut buf = vec![0.0f32; w * h];
        for y in 0..h {
            buf[y * w + 15] = 1.0;
        }
        let mut tmp = Vec::new();
        gaussian_blur(&mut buf, &mut tmp, w, h, 1.3);
        let row = &buf[2 * w..3 * w];
        let s: f32 = row.iter().sum();
        assert!((s - 1.0).abs() < 1e-5);
        for d in 1..10 {
            assert!((row[15 - d] - row[15 + d]).abs() < 1e-7);
        }
    }
}
