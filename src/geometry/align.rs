//! Yaw-only least-squares alignment of two point sets ("posyaw",
//! Zhang & Scaramuzza 2018): find a rotation ψ about +Y and a translation t
//! minimising `Σ w_i |real_i − (R_ψ · virtual_i + t)|²`.

use super::{yaw_rotation, GeometryError};
use nalgebra::{Matrix2, UnitQuaternion, Vector2, Vector3};

#[derive(Debug, Clone, Copy)]
pub struct YawAlignment {
    /// ψ in radians, (-π, π].
    pub yaw: f64,
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
    /// RMS of the 3-D residuals (m).
    pub residual_rms: f64,
    /// Standard error of ψ (radians) from the horizontal residual scatter and the
    /// horizontal spread of the points; infinite with fewer than 3 points.
    pub yaw_std_error: f64,
    /// RMS horizontal distance of the virtual points from their centroid (m):
    /// how much the head moved, which is what makes ψ observable.
    pub horizontal_spread: f64,
}

/// Closed form: with centred points a (virtual) and b (real), the optimum is
/// `ψ = atan2(Σ w(a_z b_x − a_x b_z), Σ w(a_x b_x + a_z b_z))`, `t = b̄ − R_ψ ā`.
pub fn align_yaw(
    virtual_points: &[Vector3<f64>],
    real_points: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Result<YawAlignment, GeometryError> {
    let n = virtual_points.len();
    if n == 0 || real_points.len() != n {
        return Err(GeometryError::Empty);
    }
    let a_mean = super::mean_position(virtual_points, weights)?;
    let b_mean = super::mean_position(real_points, weights)?;
    let w = |i: usize| weights.map_or(1.0, |w| w[i]);
    let (mut s, mut c, mut spread, mut wsum) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let a = virtual_points[i] - a_mean;
        let b = real_points[i] - b_mean;
        s += w(i) * (a.z * b.x - a.x * b.z);
        c += w(i) * (a.x * b.x + a.z * b.z);
        spread += w(i) * (a.x * a.x + a.z * a.z);
        wsum += w(i);
    }
    if !((s * s + c * c).sqrt() > 1e-15) {
        return Err(GeometryError::Degenerate(
            "the head-marker positions do not spread horizontally, so they do not constrain a yaw",
        ));
    }
    // The closed form weighs every direction alike. A camera measures a marker's
    // lateral position far better than its depth, so the residuals are strongly
    // anisotropic: refine ψ by Gauss–Newton on the Mahalanobis cost with the
    // horizontal residual covariance, re-estimated each round.
    let mut yaw = s.atan2(c);
    // Centred points and residuals are recomputed where needed rather than
    // collected: a calibration runs this after every sample, allocation-free.
    let centred = |i: usize| (virtual_points[i] - a_mean, real_points[i] - b_mean);
    let horizontal_residual = |rotation: &UnitQuaternion<f64>, i: usize| {
        let (a, b) = centred(i);
        let d = b - rotation * a;
        Vector2::new(d.x, d.z)
    };
    let mut information = 0.0;
    for _ in 0..8 {
        let rot = yaw_rotation(yaw);
        let mut cov = Matrix2::zeros();
        for i in 0..n {
            let r = horizontal_residual(&rot, i);
            cov += r * r.transpose() * w(i);
        }
        cov /= wsum;
        // A floor keeps exact data (zero residuals) well conditioned: (1 µm)².
        cov += Matrix2::identity() * 1e-12;
        let Some(inv) = cov.try_inverse() else { break };
        let (mut g, mut h) = (0.0, 0.0);
        for i in 0..n {
            let (a, _) = centred(i);
            let r = horizontal_residual(&rot, i);
            let ra = rot * a;
            // d(residual)/dψ = −d(R_ψ a)/dψ = −(z', −x') in the (x, z) plane.
            let j = Vector2::new(-ra.z, ra.x);
            g += w(i) * j.dot(&(inv * r));
            h += w(i) * j.dot(&(inv * j));
        }
        if !(h > 0.0) {
            break;
        }
        let step = -g / h;
        yaw = (yaw + step + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        information = h;
        if step.abs() < 1e-12 {
            break;
        }
    }
    let rotation = yaw_rotation(yaw);
    let translation = b_mean - rotation * a_mean;
    let mut sq = 0.0;
    for i in 0..n {
        let r = real_points[i] - (rotation * virtual_points[i] + translation);
        sq += w(i) * r.norm_squared();
    }
    let residual_rms = (sq / wsum).sqrt();
    // 2n horizontal residual components, 3 parameters (ψ, t_x, t_z); the
    // information above assumed the weights sum to n samples.
    let dof = 2.0 * n as f64 - 3.0;
    let yaw_std_error = if dof > 0.0 && information > 0.0 {
        let scale = (2.0 * n as f64) / dof * (wsum / n as f64);
        (scale / information).sqrt()
    } else {
        f64::INFINITY
    };
    Ok(YawAlignment {
        yaw,
        rotation,
        translation,
        residual_rms,
        yaw_std_error,
        horizontal_spread: (spread / wsum).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_exact_yaw_and_translation() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for _ in 0..100 {
            let yaw = rng.gen_range(-3.1..3.1);
            let t = Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-2.0..2.0),
            );
            let a: Vec<_> = (0..10)
                .map(|_| {
                    Vector3::new(
                        rng.gen_range(-0.3..0.3),
                        rng.gen_range(1.4..1.8),
                        rng.gen_range(-0.3..0.3),
                    )
                })
                .collect();
            let b: Vec<_> = a.iter().map(|p| yaw_rotation(yaw) * p + t).collect();
            let fit = align_yaw(&a, &b, None).unwrap();
            assert!((fit.yaw - yaw).abs() < 1e-12);
            assert!((fit.translation - t).norm() < 1e-12);
            assert!(fit.residual_rms < 1e-12);
        }
    }

    #[test]
    fn vertical_only_motion_is_degenerate() {
        let a = vec![Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.0, 1.5, 0.0)];
        assert!(matches!(
            align_yaw(&a, &a, None),
            Err(GeometryError::Degenerate(_))
        ));
    }
}
