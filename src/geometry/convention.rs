//! The one place where OpenCV's convention meets Unity's (DESIGN §1).
//!
//! OpenCV: camera +X right, +Y down, +Z forward; marker +Z out of the printed face.
//! Unity:  camera +X right, +Y up,   +Z forward; marker +Z into the printed face.
//! With `S_y = diag(1,-1,1)` and `S_z = diag(1,1,-1)`:
//! `R_unity = S_y · R_cv · S_z`, `t_unity = S_y · t_cv`.

use super::Pose;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

fn s_y() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0))
}

fn s_z() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0))
}

/// `camera_from_marker` as OpenCV gives it (rotation matrix and translation,
/// e.g. from `solvePnP` + `Rodrigues`) → the same pose in Unity convention.
pub fn opencv_to_unity(rotation_cv: &Matrix3<f64>, translation_cv: &Vector3<f64>) -> Pose {
    let r = s_y() * rotation_cv * s_z();
    Pose::from_matrix(&r, s_y() * translation_cv)
}

/// A point or direction in the OpenCV camera frame (+Y down) → the Unity
/// camera frame (+Y up): `S_y · v`.
pub fn cv_to_unity_vector(v_cv: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_cv.x, -v_cv.y, v_cv.z)
}

/// Inverse of [`cv_to_unity_vector`] (the flip is its own inverse; the name says the direction).
pub fn unity_to_cv_vector(v_unity: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_unity.x, -v_unity.y, v_unity.z)
}

/// The covariance of a `camera_from_marker` pose perturbation `[ω; δt]`
/// (`R ← exp([ω]×)·R`, `t ← t + δt`, both in the camera frame) from OpenCV's
/// convention to Unity's. With `R_unity = S_y·R_cv·S_z`, a left increment ω
/// becomes `S_y·exp([ω]×)·S_y = exp(−[S_y·ω]×)` (conjugation by a
/// reflection flips the axis): `ω_unity = −S_y·ω = (−ωx, ωy, −ωz)`; a
/// translation step becomes `S_y·δt`. The right factor `S_z` does not enter:
/// the perturbation acts on the left.
pub fn opencv_to_unity_pose_covariance(covariance_cv: &Matrix6<f64>) -> Matrix6<f64> {
    let m = Matrix6::from_diagonal(&Vector6::new(-1.0, 1.0, -1.0, 1.0, -1.0, 1.0));
    m * covariance_cv * m
}

/// Inverse of [`opencv_to_unity`]: `(R_cv, t_cv)` of a Unity-convention `camera_from_marker`.
pub fn unity_to_opencv(camera_from_marker: &Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let r = s_y() * camera_from_marker.rotation_matrix() * s_z();
    (r, s_y() * camera_from_marker.translation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn facing_marker_is_identity() {
        let r_cv = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        let p = opencv_to_unity(&r_cv, &Vector3::new(0.1, 0.2, 2.0));
        assert!(p.rotation.angle() < 1e-12);
        assert!((p.translation - Vector3::new(0.1, -0.2, 2.0)).norm() < 1e-12);
    }

    #[test]
    fn covariance_follows_the_pose_conversion() {
        // A perturbed OpenCV pose converted must equal the converted pose
        // perturbed by the converted increment: checks the sign pattern.
        let (r_cv, t_cv) = unity_to_opencv(&Pose::new(
            UnitQuaternion::from_euler_angles(0.3, -0.4, 0.2),
            Vector3::new(0.1, 0.2, 2.0),
        ));
        let omega = Vector3::new(1e-3, -2e-3, 3e-3);
        let dt = Vector3::new(4e-3, 5e-3, -6e-3);
        let r_pert = nalgebra::Rotation3::new(omega).matrix() * r_cv;
        let moved = opencv_to_unity(&r_pert, &(t_cv + dt));
        let base = opencv_to_unity(&r_cv, &t_cv);
        let omega_unity = (moved.rotation * base.rotation.inverse()).scaled_axis();
        let dt_unity = moved.translation - base.translation;
        // The covariance of a single increment v is v·vᵀ: convert that.
        let v = Vector6::new(omega.x, omega.y, omega.z, dt.x, dt.y, dt.z);
        let c = opencv_to_unity_pose_covariance(&(v * v.transpose()));
        let u = Vector6::new(
            omega_unity.x,
            omega_unity.y,
            omega_unity.z,
            dt_unity.x,
            dt_unity.y,
            dt_unity.z,
        );
        assert!(
            (c - u * u.transpose()).norm() < 1e-9,
            "{c} vs {}",
            u * u.transpose()
        );
    }

    #[test]
    fn roundtrip() {
        let p = Pose::new(
            UnitQuaternion::from_euler_angles(0.2, 0.5, -0.3),
            Vector3::new(0.3, -0.1, 1.7),
        );
        let (r, t) = unity_to_opencv(&p);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let back = opencv_to_unity(&r, &t);
        assert!(back.angle_to(&p) < 1e-12 && (back.translation - p.translation).norm() < 1e-12);
    }
}
