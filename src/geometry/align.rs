//! Yaw-only least-squares alignment of two point sets ("posyaw",
//! Zhang & Scaramuzza 2018): find a rotation ψ about +Y and a translation t
//! minimising `Σ w_i |real_i − (R_ψ · virtual_i + t)|²`.

use super::{yaw_rotation, GeometryError};
use nalgebra::{UnitQuaternion, Vector3};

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
    let yaw = s.atan2(c);
    let rotation = yaw_rotation(yaw);
    let translation = b_mean - rotation * a_mean;
    let (mut sq, mut sq_h) = (0.0, 0.0);
    for i in 0..n {
        let r = real_points[i] - (rotation * virtual_points[i] + translation);
        sq += w(i) * r.norm_squared();
        sq_h += w(i) * (r.x * r.x + r.z * r.z);
    }
    let residual_rms = (sq / wsum).sqrt();
    // 2n horizontal residual components, 3 parameters (ψ, t_x, t_z).
    let dof = 2.0 * n as f64 - 3.0;
    let yaw_std_error = if dof > 0.0 && spread > 0.0 {
        let sigma2 = sq_h / wsum * (2.0 * n as f64) / dof / 2.0;
        (sigma2 / spread).sqrt()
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
