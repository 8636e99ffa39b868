//! Pose refinement by reprojection error: Levenberg–Marquardt over a rotation
//! increment and a translation, with the analytic Jacobian of the pinhole and
//! OpenCV distortion model.
//!
//! It minimises what OpenCV's `solvePnPRefineLM` minimises (the sum of squared
//! pixel distances between projected object points and measured image points)
//! on the stack, without allocating: a marker has four corners, and OpenCV's
//! general-purpose solver spent ~0.2 ms per solution on overhead.

use super::CameraIntrinsics;
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, Vector2, Vector3, Vector6};

/// Iteration limit; a four-point problem converges in a handful.
const MAX_ITERATIONS: usize = 50;
/// Damping limit: beyond it no step lowers the cost (a minimum to rounding).
const MAX_DAMPING: f64 = 1e12;
/// A step this small (radians and metres) is convergence.
const STEP_TOLERANCE: f64 = 1e-12;

/// The squared reprojection error of `camera_from_object = (r, t)` summed
/// over the points; `None` when a point is not in front of the camera.
pub fn reprojection_cost(
    object: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    intrinsics: &CameraIntrinsics,
) -> Option<f64> {
    let mut sum = 0.0;
    for (p, q) in object.iter().zip(image_px) {
        sum += (intrinsics.project_cv(&(r * p + t))? - q).norm_squared();
    }
    Some(sum)
}

/// Refines `camera_from_object = (r, t)` (OpenCV camera frame, object points
/// in metres) to the least-squares reprojection error of `image_px`. Returns
/// the refined pose, or the input unchanged when no step improves it (also
/// when the input puts a point behind the camera). `object` and `image_px`
/// have the same length (at least 3 points for a unique pose).
pub fn refine_pose_reprojection<const N: usize>(
    object: &[Vector3<f64>; N],
    image_px: &[Vector2<f64>; N],
    r: Matrix3<f64>,
    t: Vector3<f64>,
    intrinsics: &CameraIntrinsics,
) -> (Matrix3<f64>, Vector3<f64>) {
    let Some(mut cost) = reprojection_cost(object, image_px, &r, &t, intrinsics) else {
        return (r, t);
    };
    let mut rotation = Rotation3::from_matrix_unchecked(r);
    let mut t = t;
    let mut damping = 1e-3;
    let focal = Matrix2x3::new(intrinsics.fx, 0.0, 0.0, 0.0, intrinsics.fy, 0.0);
    for _ in 0..MAX_ITERATIONS {
        // Normal equations J^T J δ = −J^T e, accumulated point by point.
        let mut jtj = Matrix6::<f64>::zeros();
        let mut jte = Vector6::<f64>::zeros();
        for (p, q) in object.iter().zip(image_px) {
            let rotated = rotation * p;
            let c = rotated + t;
            if !(c.z > 1e-9) {
                return (rotation.into_inner(), t);
            }
            let n = Vector2::new(c.x / c.z, c.y / c.z);
            let d = intrinsics.distort_normalized(n);
            let e = Vector2::new(
                intrinsics.fx * d.x + intrinsics.cx - q.x,
                intrinsics.fy * d.y + intrinsics.cy - q.y,
            );
            let j = point_jacobian(&focal, intrinsics, &rotated, &c);
            jtj += j.transpose() * j;
            jte += j.transpose() * e;
        }
        let mut improved = false;
        while damping <= MAX_DAMPING {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += damping * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&-jte)) else {
                damping *= 10.0;
                continue;
            };
            // Steps below 1e-12 (rad, m) change nothing that can be measured:
            // converged (also stops the damping from climbing on rounding).
            if step.norm() <= STEP_TOLERANCE {
                break;
            }
            let next_rotation = Rotation3::new(Vector3::new(step[0], step[1], step[2])) * rotation;
            let next_t = t + Vector3::new(step[3], step[4], step[5]);
            let next_cost = reprojection_cost(
                object,
                image_px,
                next_rotation.matrix(),
                &next_t,
                intrinsics,
            );
            match next_cost {
                Some(c) if c < cost => {
                    rotation = next_rotation;
                    t = next_t;
                    cost = c;
                    damping = (damping * 0.1).max(1e-9);
                    improved = true;
                    break;
                }
                _ => damping *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    // Re-orthonormalise the product of many small rotations.
    let rotation = Rotation3::from_matrix_eps(rotation.matrix(), 1e-15, 10, rotation);
    (rotation.into_inner(), t)
}

/// `JᵀJ` of the reprojection residuals at `camera_from_object = (r, t)`, in
/// the parameters of [`refine_pose_reprojection`] (a left rotation increment
/// ω, then a translation step, both in the OpenCV camera frame). At the
/// least-squares solution, `σ² (JᵀJ)⁻¹` is the pose covariance for i.i.d.
/// corner noise of σ px per coordinate. `None` when a point is behind the camera.
pub fn reprojection_information<const N: usize>(
    object: &[Vector3<f64>; N],
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    intrinsics: &CameraIntrinsics,
) -> Option<Matrix6<f64>> {
    let focal = Matrix2x3::new(intrinsics.fx, 0.0, 0.0, 0.0, intrinsics.fy, 0.0);
    let mut jtj = Matrix6::<f64>::zeros();
    for p in object {
        let rotated = r * p;
        let c = rotated + t;
        if !(c.z > 1e-9) {
            return None;
        }
        let j = point_jacobian(&focal, intrinsics, &rotated, &c);
        jtj += j.transpose() * j;
    }
    Some(jtj)
}

/// The 2×6 Jacobian of one point's pixel position in the pose parameters of
/// [`refine_pose_reprojection`]: `rotated` = R p, `c` = R p + t (z > 0).
fn point_jacobian(
    focal: &Matrix2x3<f64>,
    intrinsics: &CameraIntrinsics,
    rotated: &Vector3<f64>,
    c: &Vector3<f64>,
) -> SMatrix<f64, 2, 6> {
    let n = Vector2::new(c.x / c.z, c.y / c.z);
    let dn_dc = Matrix2x3::new(
        1.0 / c.z,
        0.0,
        -c.x / (c.z * c.z),
        0.0,
        1.0 / c.z,
        -c.y / (c.z * c.z),
    );
    // Pixel per camera-frame point: focal · distortion · projection.
    let du_dc = focal.fixed_view::<2, 2>(0, 0) * intrinsics.distortion_jacobian(n) * dn_dc;
    // The point moves by ω × (R p) for a rotation increment ω applied on the
    // left (R ← exp(ω) R), and by δt for a translation step.
    let mut j = SMatrix::<f64, 2, 6>::zeros();
    j.fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(du_dc * -rotated.cross_matrix()));
    j.fixed_view_mut::<2, 3>(0, 3).copy_from(&du_dc);
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::square_corners;
    use rand::{Rng, SeedableRng};

    fn project(
        object: &[Vector3<f64>; 4],
        r: &Matrix3<f64>,
        t: &Vector3<f64>,
        k: &CameraIntrinsics,
    ) -> [Vector2<f64>; 4] {
        object.map(|p| k.project_cv(&(r * p + t)).expect("in front"))
    }

    fn distorted_camera() -> CameraIntrinsics {
        let mut k = CameraIntrinsics::ideal(1280, 720, 900.0);
        k.distortion = [0.12, -0.25, 0.001, -0.0015, 0.08];
        k
    }

    #[test]
    fn distortion_jacobian_matches_finite_differences() {
        let k = distorted_camera();
        for p in [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.3, -0.2),
            Vector2::new(-0.5, 0.4),
        ] {
            let j = k.distortion_jacobian(p);
            let h = 1e-6;
            for (col, dp) in [Vector2::new(h, 0.0), Vector2::new(0.0, h)]
                .iter()
                .enumerate()
            {
                let fd = (k.distort_normalized(p + dp) - k.distort_normalized(p - dp)) / (2.0 * h);
                for row in 0..2 {
                    assert!(
                        (j[(row, col)] - fd[row]).abs() < 1e-8,
                        "∂d{row}/∂{col} at {p:?}: analytic {} numeric {}",
                        j[(row, col)],
                        fd[row]
                    );
                }
            }
        }
    }

    #[test]
    fn recovers_an_exact_pose_from_a_perturbed_start() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for k in [CameraIntrinsics::ideal(640, 480, 600.0), distorted_camera()] {
            for _ in 0..20 {
                let axis = Vector3::new(rng.gen_range(-0.6..0.6), rng.gen_range(-0.6..0.6), 0.3);
                let r = Rotation3::new(axis).into_inner();
                let t = Vector3::new(
                    rng.gen_range(-0.3..0.3),
                    rng.gen_range(-0.2..0.2),
                    rng.gen_range(0.8..2.5),
                );
                let object = square_corners(0.1);
                let image = project(&object, &r, &t, &k);
                let start_r = Rotation3::new(Vector3::new(0.02, -0.015, 0.01)).into_inner() * r;
                let start_t = t + Vector3::new(0.004, -0.003, 0.02);
                let (rr, tt) = refine_pose_reprojection(&object, &image, start_r, start_t, &k);
                assert!(
                    (tt - t).norm() < 1e-9,
                    "translation off by {}",
                    (tt - t).norm()
                );
                assert!(
                    (rr - r).norm() < 1e-9,
                    "rotation off by {}",
                    (rr - r).norm()
                );
                assert!((rr.transpose() * rr - Matrix3::identity()).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn noisy_corners_end_at_a_stationary_point() {
        // At a least-squares minimum no small change of the pose lowers the cost.
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let k = distorted_camera();
        let object = square_corners(0.08);
        let r = Rotation3::new(Vector3::new(0.3, -0.4, 0.1)).into_inner();
        let t = Vector3::new(0.1, -0.05, 1.6);
        let mut image = project(&object, &r, &t, &k);
        for q in image.iter_mut() {
            *q += Vector2::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.3..0.3));
        }
        let (rr, tt) = refine_pose_reprojection(&object, &image, r, t, &k);
        let best = reprojection_cost(&object, &image, &rr, &tt, &k).unwrap();
        assert!(best < reprojection_cost(&object, &image, &r, &t, &k).unwrap());
        for i in 0..6 {
            for sign in [-1.0, 1.0] {
                let mut d = Vector6::zeros();
                d[i] = sign * 1e-6;
                let pr = Rotation3::new(Vector3::new(d[0], d[1], d[2])).into_inner() * rr;
                let pt = tt + Vector3::new(d[3], d[4], d[5]);
                let c = reprojection_cost(&object, &image, &pr, &pt, &k).unwrap();
                assert!(c >= best - 1e-12, "parameter {i} {sign}: {c} < {best}");
            }
        }
    }

    #[test]
    fn a_start_behind_the_camera_is_returned_unchanged() {
        let k = CameraIntrinsics::ideal(640, 480, 600.0);
        let object = square_corners(0.1);
        let image = [Vector2::new(300.0, 200.0); 4];
        let t = Vector3::new(0.0, 0.0, -1.0);
        let (rr, tt) = refine_pose_reprojection(&object, &image, Matrix3::identity(), t, &k);
        assert_eq!((rr, tt), (Matrix3::identity(), t));
    }
}
