use nalgebra::{Matrix3, Point3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// A rigid transform `a_from_b`: maps points given in frame b into frame a,
/// `p_a = a_from_b * p_b`, and composes as `a_from_c = a_from_b * b_from_c`.
///
/// Unity convention (left-handed, +X right, +Y up, +Z forward), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
}

/// The JSON shape used by sessions and reports: `{"position": [x,y,z], "rotation": [x,y,z,w]}`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct PoseJson {
    position: [f64; 3],
    rotation: [f64; 4],
}

impl Serialize for Pose {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        PoseJson {
            position: self.position_array(),
            rotation: self.rotation_xyzw(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Pose {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let j = PoseJson::deserialize(d)?;
        Pose::from_unity(j.position, j.rotation).map_err(serde::de::Error::custom)
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        rotation: UnitQuaternion::new_unchecked(Quaternion::new(1.0, 0.0, 0.0, 0.0)),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    pub fn new(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Pose {
            rotation,
            translation,
        }
    }

    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Pose::new(UnitQuaternion::identity(), translation)
    }

    pub fn from_rotation(rotation: UnitQuaternion<f64>) -> Self {
        Pose::new(rotation, Vector3::zeros())
    }

    /// Builds a pose from a rotation matrix with det +1. An orthonormal matrix is
    /// converted directly (exact to rounding); a slightly non-orthonormal one is first
    /// projected onto the nearest rotation.
    pub fn from_matrix(rotation: &Matrix3<f64>, translation: Vector3<f64>) -> Self {
        let orthonormal = (rotation.transpose() * rotation - Matrix3::identity()).norm() < 1e-9;
        let r = if orthonormal {
            Rotation3::from_matrix_unchecked(*rotation)
        } else {
            Rotation3::from_matrix_eps(rotation, 1e-15, 200, Rotation3::identity())
        };
        let q = UnitQuaternion::from_rotation_matrix(&r);
        Pose::new(UnitQuaternion::new_normalize(q.into_inner()), translation)
    }

    /// From Unity's position and (x, y, z, w) quaternion. Rejects non-finite values
    /// and quaternions whose norm is not within 1e-3 of 1; a nearly unit quaternion
    /// is renormalised.
    pub fn from_unity(position: [f64; 3], rotation_xyzw: [f64; 4]) -> Result<Self, String> {
        if position
            .iter()
            .chain(rotation_xyzw.iter())
            .any(|v| !v.is_finite())
        {
            return Err("pose contains NaN or infinity".into());
        }
        let [x, y, z, w] = rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if (n - 1.0).abs() > 1e-3 {
            return Err(format!(
                "rotation quaternion has norm {n:.6}, expected 1 (within 1e-3)"
            ));
        }
        // A quaternion that is unit to rounding is kept bit for bit, so saved
        // poses load back identical; others are renormalised.
        let rotation = if (n - 1.0).abs() <= 4.0 * f64::EPSILON {
            UnitQuaternion::new_unchecked(q)
        } else {
            UnitQuaternion::from_quaternion(q)
        };
        Ok(Pose::new(
            rotation,
            Vector3::new(position[0], position[1], position[2]),
        ))
    }

    pub fn position_array(&self) -> [f64; 3] {
        [self.translation.x, self.translation.y, self.translation.z]
    }

    /// Unity order (x, y, z, w).
    pub fn rotation_xyzw(&self) -> [f64; 4] {
        let q = self.rotation.quaternion();
        [q.i, q.j, q.k, q.w]
    }

    pub fn inverse(&self) -> Pose {
        let inv = self.rotation.inverse();
        Pose::new(inv, -(inv * self.translation))
    }

    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        *self.rotation.to_rotation_matrix().matrix()
    }

    pub fn point(&self) -> Point3<f64> {
        Point3::from(self.translation)
    }

    /// Rotation angle between two poses' orientations, in radians.
    pub fn angle_to(&self, other: &Pose) -> f64 {
        self.rotation.angle_to(&other.rotation)
    }

    pub fn is_finite(&self) -> bool {
        self.translation.iter().all(|v| v.is_finite())
            && self.rotation.coords.iter().all(|v| v.is_finite())
    }
}

impl Mul for Pose {
    type Output = Pose;
    fn mul(self, rhs: Pose) -> Pose {
        Pose::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation + self.translation,
        )
    }
}

impl Mul<&Pose> for &Pose {
    type Output = Pose;
    fn mul(self, rhs: &Pose) -> Pose {
        *self * *rhs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compose_and_inverse() {
        let a_from_b = Pose::new(
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
            Vector3::new(1.0, 2.0, -0.5),
        );
        let b_from_c = Pose::new(
            UnitQuaternion::from_euler_angles(-0.7, 0.4, 0.1),
            Vector3::new(-0.3, 0.2, 0.9),
        );
        let p_c = Vector3::new(0.1, -0.4, 2.0);
        let a_from_c = a_from_b * b_from_c;
        let direct = a_from_b.transform_point(&b_from_c.transform_point(&p_c));
        assert!((a_from_c.transform_point(&p_c) - direct).norm() < 1e-12);
        let id = a_from_c * a_from_c.inverse();
        assert!(id.translation.norm() < 1e-12 && id.rotation.angle() < 1e-12);
    }

    #[test]
    fn unity_roundtrip_and_rejections() {
        let p = Pose::from_unity([1.0, 2.0, 3.0], [0.0, 1.0, 0.0, 0.0]).unwrap();
        assert_eq!(p.position_array(), [1.0, 2.0, 3.0]);
        assert_eq!(p.rotation_xyzw(), [0.0, 1.0, 0.0, 0.0]);
        assert!(Pose::from_unity([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).is_err());
        assert!(Pose::from_unity([0.0; 3], [0.0, 0.0, 0.0, 2.0]).is_err());
        let json = serde_json::to_string(&p).unwrap();
        let back: Pose = serde_json::from_str(&json).unwrap();
        assert_eq!(back, p);
    }
}
