//! The one place where OpenCV's convention meets Unity's (DESIGN §1).
//!
//! OpenCV: camera +X right, +Y down, +Z forward; marker +Z out of the printed face.
//! Unity:  camera +X right, +Y up,   +Z forward; marker +Z into the printed face.
//! With `S_y = diag(1,-1,1)` and `S_z = diag(1,1,-1)`:
//! `R_unity = S_y · R_cv · S_z`, `t_unity = S_y · t_cv`.

use super::Pose;
use nalgebra::{Matrix3, Vector3};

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
