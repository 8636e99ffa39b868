//! Infinitesimal Plane-based Pose Estimation for a square (Collins & Bartoli
//! 2014, "Infinitesimal Plane-Based Pose Estimation", IJCV): the two planar
//! pose solutions of a square marker from its four corners in normalised,
//! undistorted image coordinates, on the stack and without OpenCV (its
//! `SOLVEPNP_IPPE_SQUARE` through `solvePnPGeneric` took 13–19 µs per marker,
//! this 0.6 µs, and made 119 C++ heap allocations; docs/performance.md).
//!
//! Method: the homography of the square's plane to the image, its Jacobian
//! at the square's centre, and the two rotations that give that Jacobian
//! (they differ by a reflection of the plane's normal about the line of
//! sight); each translation then by linear least squares over the corners.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// One planar pose solution: `camera_from_square = (rotation, translation)`
/// in the OpenCV camera frame, and its RMS error in normalised image
/// coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub rms_normalized: f64,
}

/// The square's corners in its own frame (OpenCV marker convention: +Z out
/// of the face, z = 0), in the order `ippe_square` expects: top-left,
/// top-right, bottom-right, bottom-left.
pub fn square_corners(size_m: f64) -> [Vector3<f64>; 4] {
    let h = size_m / 2.0;
    [
        Vector3::new(-h, h, 0.0),
        Vector3::new(h, h, 0.0),
        Vector3::new(h, -h, 0.0),
        Vector3::new(-h, -h, 0.0),
    ]
}

/// The two pose solutions of a square of edge `size_m` whose corners
/// ([`square_corners`] order) are seen at `normalized` (undistorted image
/// coordinates x/z, y/z), the one with the lower error first (the first of
/// the two on a tie). `None` when the corners do not determine a pose
/// (collinear, coincident, not finite, or the square's centre at infinity).
pub fn ippe_square(normalized: &[Vector2<f64>; 4], size_m: f64) -> Option<[PlanarPose; 2]> {
    if !(size_m.is_finite() && size_m > 0.0)
        || normalized
            .iter()
            .any(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        return None;
    }
    // A homography needs no three of the corners on a line: each triangle
    // of three corners must have an area, relative to the quad's size.
    let mut extent2: f64 = 0.0;
    let mut min_area2 = f64::INFINITY;
    for k in 0..4 {
        let (a, b, c) = (
            normalized[k],
            normalized[(k + 1) % 4],
            normalized[(k + 2) % 4],
        );
        extent2 = extent2.max((c - a).norm_squared());
        let (u, w) = (b - a, c - a);
        min_area2 = min_area2.min((u.x * w.y - u.y * w.x).abs());
    }
    if !(min_area2 > 1e-9 * extent2) {
        return None;
    }
    let object = square_corners(size_m);
    let h = homography_of_square(normalized, size_m / 2.0)?;

    // The image of the square's centre, and the Jacobian of the homography there.
    let v = Vector2::new(h[(0, 2)], h[(1, 2)]);
    let jacobian = Matrix2::new(
        h[(0, 0)] - h[(2, 0)] * h[(0, 2)],
        h[(0, 1)] - h[(2, 1)] * h[(0, 2)],
        h[(1, 0)] - h[(2, 0)] * h[(1, 2)],
        h[(1, 1)] - h[(2, 1)] * h[(1, 2)],
    );

    // With the plane's centre at t = t_z (v, 1), the projection's Jacobian at
    // the centre is J = (1/t_z) [I | −v] R_{:, 0..2}. `rv` turns the line of
    // sight (v, 1) onto +Z, which makes [I | −v] rv^T = [B | 0].
    let rv = rotation_onto_z(&Vector3::new(v.x, v.y, 1.0));
    let projection = SMatrix::<f64, 2, 3>::new(1.0, 0.0, -v.x, 0.0, 1.0, -v.y);
    let m = projection * rv.transpose();
    let b = Matrix2::new(m[(0, 0)], m[(0, 1)], m[(1, 0)], m[(1, 1)]);
    // J = (1/t_z) B · (rows 0..2 of rv R_{:, 0..2}); that 2x2 block of two
    // orthonormal columns has largest singular value 1, which fixes t_z.
    let a = b.try_inverse()? * jacobian;
    let frobenius2 = a.norm_squared();
    let det = a.determinant();
    let gamma2 = 0.5 * (frobenius2 + (frobenius2 * frobenius2 - 4.0 * det * det).max(0.0).sqrt());
    if !(gamma2.is_finite() && gamma2 > 0.0) {
        return None;
    }
    let c = a / gamma2.sqrt();
    // The third row (b1, b2) completes the columns to unit length and makes
    // them orthogonal; its sign is the two-fold ambiguity.
    let b1 = (1.0 - c[(0, 0)].powi(2) - c[(1, 0)].powi(2))
        .max(0.0)
        .sqrt();
    let mut b2 = (1.0 - c[(0, 1)].powi(2) - c[(1, 1)].powi(2))
        .max(0.0)
        .sqrt();
    if c[(0, 0)] * c[(0, 1)] + c[(1, 0)] * c[(1, 1)] > 0.0 {
        b2 = -b2;
    }
    let solution = |sign: f64| -> Option<PlanarPose> {
        let c1 = Vector3::new(c[(0, 0)], c[(1, 0)], sign * b1);
        let c2 = Vector3::new(c[(0, 1)], c[(1, 1)], sign * b2);
        let rotated = Matrix3::from_columns(&[c1, c2, c1.cross(&c2)]);
        let rotation = rv.transpose() * rotated;
        let translation = translation_given_rotation(&object, normalized, &rotation)?;
        let rms_normalized = rms_normalized(&object, normalized, &rotation, &translation);
        Some(PlanarPose {
            rotation,
            translation,
            rms_normalized,
        })
    };
    let (first, second) = (solution(1.0)?, solution(-1.0)?);
    if second.rms_normalized < first.rms_normalized {
        Some([second, first])
    } else {
        Some([first, second])
    }
}

/// The homography (h₂₂ = 1) from the square's plane coordinates (x, y) of
/// [`square_corners`] with half-side `half` to the image points: exact for
/// four points. `None` when the points are degenerate.
pub fn homography_of_square(image: &[Vector2<f64>; 4], half: f64) -> Option<Matrix3<f64>> {
    // Solved for the unit square (±1), then scaled: better conditioned.
    let unit = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)];
    let mut m = SMatrix::<f64, 8, 8>::zeros();
    let mut rhs = SVector::<f64, 8>::zeros();
    for (k, (&(x, y), p)) in unit.iter().zip(image).enumerate() {
        let (u, w) = (p.x, p.y);
        let r = 2 * k;
        m.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        m.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -w * x, -w * y]);
        rhs[r] = u;
        rhs[r + 1] = w;
    }
    let h = m.lu().solve(&rhs)?;
    if h.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let s = 1.0 / half;
    Some(Matrix3::new(
        h[0] * s,
        h[1] * s,
        h[2],
        h[3] * s,
        h[4] * s,
        h[5],
        h[6] * s,
        h[7] * s,
        1.0,
    ))
}

/// The rotation taking the direction of `d` onto +Z by the shortest arc
/// (identity when `d` is along +Z already).
fn rotation_onto_z(d: &Vector3<f64>) -> Matrix3<f64> {
    let d = d.normalize();
    // Axis d × e_z = (d_y, −d_x, 0); |d × e_z| = sin θ, d · e_z = cos θ.
    let axis = Vector3::new(d.y, -d.x, 0.0);
    let sin = axis.norm();
    let cos = d.z;
    if sin < 1e-15 {
        return Matrix3::identity();
    }
    let k = axis / sin;
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + kx * sin + kx * kx * (1.0 - cos)
}

/// The translation minimising the algebraic error of `normalized ×
/// (rotation · p + t)` over the points (linear least squares).
fn translation_given_rotation(
    object: &[Vector3<f64>; 4],
    normalized: &[Vector2<f64>; 4],
    rotation: &Matrix3<f64>,
) -> Option<Vector3<f64>> {
    // Per point: t_x − u t_z = u q_z − q_x and t_y − v t_z = v q_z − q_y, q = R p.
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (p, n) in object.iter().zip(normalized) {
        let q = rotation * p;
        for (row, rhs) in [
            (Vector3::new(1.0, 0.0, -n.x), n.x * q.z - q.x),
            (Vector3::new(0.0, 1.0, -n.y), n.y * q.z - q.y),
        ] {
            ata += row * row.transpose();
            atb += row * rhs;
        }
    }
    let t = ata.try_inverse()? * atb;
    t.iter().all(|v| v.is_finite()).then_some(t)
}

fn rms_normalized(
    object: &[Vector3<f64>; 4],
    normalized: &[Vector2<f64>; 4],
    rotation: &Matrix3<f64>,
    translation: &Vector3<f64>,
) -> f64 {
    let mut sum = 0.0;
    for (p, n) in object.iter().zip(normalized) {
        let q = rotation * p + translation;
        if !(q.z > 0.0) {
            return f64::INFINITY;
        }
        sum += (Vector2::new(q.x / q.z, q.y / q.z) - n).norm_squared();
    }
    (sum / 4.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn project(r: &Matrix3<f64>, t: &Vector3<f64>, size: f64) -> [Vector2<f64>; 4] {
        square_corners(size).map(|p| {
            let q = r * p + t;
            Vector2::new(q.x / q.z, q.y / q.z)
        })
    }

    #[test]
    fn exact_corners_give_the_true_pose_as_one_of_two() {
        // A square facing the camera, tilted, off-centre; OpenCV frame.
        for (axis, angle, t) in [
            (Vector3::x(), 0.3, Vector3::new(0.1, -0.05, 1.5)),
            (
                Vector3::new(1.0, 1.0, 0.2),
                0.6,
                Vector3::new(-0.3, 0.2, 2.0),
            ),
            (Vector3::y(), 0.05, Vector3::new(0.0, 0.0, 0.8)),
        ] {
            let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
                * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
            let r = *r.matrix();
            let image = project(&r, &t, 0.15);
            let [best, other] = ippe_square(&image, 0.15).expect("pose");
            assert!(best.rms_normalized < 1e-12, "{}", best.rms_normalized);
            assert!(other.rms_normalized >= best.rms_normalized);
            assert!((best.rotation - r).norm() < 1e-9, "{}", best.rotation);
            assert!((best.translation - t).norm() < 1e-9, "{}", best.translation);
            for s in [best, other] {
                let det = s.rotation.determinant();
                assert!((det - 1.0).abs() < 1e-9);
                assert!((s.rotation.transpose() * s.rotation - Matrix3::identity()).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn degenerate_corners_are_none() {
        let line = [0.0, 0.1, 0.2, 0.3].map(|x| Vector2::new(x, x));
        assert!(ippe_square(&line, 0.1).is_none());
        let same = [Vector2::new(0.1, 0.1); 4];
        assert!(ippe_square(&same, 0.1).is_none());
        let mut nan = project(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 1.0), 0.1);
        nan[2].x = f64::NAN;
        assert!(ippe_square(&nan, 0.1).is_none());
        let ok = project(&Matrix3::identity(), &Vector3::new(0.0, 0.0, 1.0), 0.1);
        assert!(ippe_square(&ok, 0.0).is_none());
    }
}
