//! Restrict_y: the closest rotation about +Y (DESIGN §3).

use super::GeometryError;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Below this `sqrt(y² + w²)` the yaw is numerically undefined. At 1e-6 the
/// rotation is within ~2e-4° of a half turn about a horizontal axis.
const YAW_DEFINED_EPS: f64 = 1e-6;

/// The geodesic projection of `q` onto the rotations about +Y:
/// `(0, y, 0, w) / sqrt(y² + w²)`. Equals the twist of the swing–twist
/// decomposition about Y. Sign-invariant (`q` and `-q` give the same rotation).
pub fn restrict_y(q: &UnitQuaternion<f64>) -> Result<UnitQuaternion<f64>, GeometryError> {
    let (y, w) = (q.j, q.w);
    let n = (y * y + w * w).sqrt();
    if !(n > YAW_DEFINED_EPS) {
        return Err(GeometryError::YawUndefined);
    }
    // Keep w >= 0 so equal rotations give equal quaternions.
    let s = if w < 0.0 || (w == 0.0 && y < 0.0) {
        -1.0
    } else {
        1.0
    };
    Ok(UnitQuaternion::new_unchecked(Quaternion::new(
        s * w / n,
        0.0,
        s * y / n,
        0.0,
    )))
}

/// The yaw (radians, in (-π, π]) of `restrict_y(q)`: `2·atan2(y, w)`, wrapped.
pub fn yaw_of(q: &UnitQuaternion<f64>) -> Result<f64, GeometryError> {
    let r = restrict_y(q)?;
    Ok(2.0 * r.j.atan2(r.w))
}

/// A rotation of `yaw` radians about +Y.
pub fn yaw_rotation(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw)
}

/// The part of `q` the restriction throws away (the swing), as an angle in radians.
pub fn tilt_of(q: &UnitQuaternion<f64>) -> Result<f64, GeometryError> {
    Ok(restrict_y(q)?.angle_to(q))
}

/// The angle (degrees) between the +Y axes of two orientations: how far the
/// floor of `b` is tilted relative to the floor of `a`.
pub fn up_axis_tilt_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let ua = a * Vector3::y();
    let ub = b * Vector3::y();
    // atan2 of cross and dot keeps precision near zero, where acos would not.
    ua.cross(&ub).norm().atan2(ua.dot(&ub)).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Unit;
    use rand::{Rng, SeedableRng};

    fn random_q(rng: &mut impl Rng) -> UnitQuaternion<f64> {
        let q = Quaternion::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        UnitQuaternion::from_quaternion(q)
    }

    #[test]
    fn output_is_pure_yaw_idempotent_and_sign_invariant() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..1000 {
            let q = random_q(&mut rng);
            let r = restrict_y(&q).unwrap();
            assert!(r.i.abs() < 1e-15 && r.k.abs() < 1e-15);
            assert!((r.norm() - 1.0).abs() < 1e-12);
            let rr = restrict_y(&r).unwrap();
            assert!(rr.angle_to(&r) < 1e-12);
            let neg = UnitQuaternion::new_unchecked(-q.into_inner());
            assert!(restrict_y(&neg).unwrap().angle_to(&r) < 1e-12);
            // Rotating the up axis by the restriction leaves it exactly up.
            assert!(up_axis_tilt_deg(&UnitQuaternion::identity(), &r) < 1e-9);
        }
    }

    #[test]
    fn pure_yaw_unchanged() {
        for deg in [-179.0, -90.0, -1.0, 0.0, 0.5, 45.0, 120.0, 179.9] {
            let q = yaw_rotation(f64::to_radians(deg));
            let r = restrict_y(&q).unwrap();
            assert!(r.angle_to(&q) < 1e-12, "{deg}");
            assert!((yaw_of(&q).unwrap().to_degrees() - deg).abs() < 1e-9);
        }
    }

    #[test]
    fn matches_dense_search_and_frobenius_formula() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for _ in 0..50 {
            let q = random_q(&mut rng);
            let yaw = yaw_of(&q).unwrap();
            // Frobenius-optimal yaw: atan2(R02 - R20, R00 + R22).
            let m = q.to_rotation_matrix();
            let m = m.matrix();
            let frob = (m[(0, 2)] - m[(2, 0)]).atan2(m[(0, 0)] + m[(2, 2)]);
            let d = (yaw - frob + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.abs() < 1e-12);
            // Dense search over yaw for the closest rotation (largest |q_yaw · q|), then
            // bisection on the sign of a central difference, which resolves the optimum far
            // below 1e-6° where comparing the flat objective itself could not.
            let closeness = |a: f64| yaw_rotation(a).coords.dot(&q.coords).abs();
            let mut best = 0.0;
            let mut best_c = f64::MIN;
            for i in 0..36000 {
                let a = (i as f64 * 0.01 - 180.0).to_radians();
                let c = closeness(a);
                if c > best_c {
                    best_c = c;
                    best = a;
                }
            }
            let h = 1e-5;
            let rising = |a: f64| closeness(a + h) > closeness(a - h);
            let (mut lo, mut hi) = (best - 0.02f64.to_radians(), best + 0.02f64.to_radians());
            for _ in 0..100 {
                let mid = 0.5 * (lo + hi);
                if rising(mid) {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            let searched = 0.5 * (lo + hi);
            let d = (yaw - searched + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.to_degrees().abs() < 1e-6, "{} vs {}", yaw, searched);
        }
    }

    #[test]
    fn degenerate_is_error() {
        // Half turn about X and about a horizontal diagonal.
        let qx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        assert_eq!(restrict_y(&qx), Err(GeometryError::YawUndefined));
        let diag = Unit::new_normalize(Vector3::new(1.0, 0.0, 1.0));
        let qd = UnitQuaternion::from_axis_angle(&diag, std::f64::consts::PI);
        assert_eq!(yaw_of(&qd), Err(GeometryError::YawUndefined));
    }
}
