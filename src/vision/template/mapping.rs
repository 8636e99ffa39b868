//! The marker's projective mapping and the fit's local coordinates.

use super::{NP, V2};
use nalgebra::{Matrix3, SVector, Vector3};

/// Undistorted pixels ↔ the fit's local coordinates (centred, in marker sides).
#[derive(Debug, Clone, Copy)]
pub(super) struct Frame {
    pub(super) centre: V2,
    pub(super) width: f64,
}

impl Frame {
    pub(super) fn to_local(self, p: V2) -> V2 {
        (p - self.centre) / self.width
    }
    pub(super) fn to_pixel(self, q: V2) -> V2 {
        self.centre + q * self.width
    }
}

/// The 8 free entries of a mapping scaled to g₂₂ = 1, row-major.
pub(super) fn mapping_params(g: &Matrix3<f64>) -> [f64; 8] {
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

pub(super) fn mapping(params: &SVector<f64, NP>) -> Matrix3<f64> {
    Matrix3::new(
        params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7], 1.0,
    )
}

/// The corners (undistorted pixels) of the mapping in `params`.
pub(super) fn corners_of(params: &SVector<f64, NP>, n: f64, frame: &Frame) -> Option<[V2; 4]> {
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
pub(super) fn marker_to_image(corners: &[V2; 4], n: f64) -> Option<Matrix3<f64>> {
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

pub(super) fn image_to_marker(corners: &[V2; 4], n: f64) -> Option<Matrix3<f64>> {
    marker_to_image(corners, n)?.try_inverse()
}

#[inline]
pub(super) fn apply(g: &Matrix3<f64>, p: &V2) -> (f64, f64, f64) {
    let w = g * Vector3::new(p.x, p.y, 1.0);
    (w.x / w.z, w.y / w.z, w.z)
}
