//! Robust means of 6-vector observations with their covariances, and the
//! cap on what one observation may weigh: what the drift watch's baselines
//! ([`super::watch`]) and its sequential test ([`super::change`]) share.

use nalgebra::{Matrix6, Vector6};

/// Median of χ² with 6 degrees of freedom (for the robust noise scale).
pub const CHI2_6_MEDIAN: f64 = 5.348_120_627;

/// `information` with its eigenvalues relative to `typical` (the
/// generalised ones, `typical⁻¹·information`) capped at `ratio`: a frame then
/// weighs at most `ratio` typical frames in every direction, and keeps its
/// own weight where it claims less. `None` when `typical` is not positive
/// definite.
pub fn cap_information(
    information: &Matrix6<f64>,
    typical: &Matrix6<f64>,
    ratio: f64,
) -> Option<Matrix6<f64>> {
    let l = typical.cholesky()?.l();
    let l_inv = l.try_inverse()?;
    let relative = l_inv * information * l_inv.transpose();
    let eig = nalgebra::SymmetricEigen::new((relative + relative.transpose()) / 2.0);
    if eig.eigenvalues.iter().all(|&e| e <= ratio) {
        return Some(*information);
    }
    let capped = eig.eigenvalues.map(|e| e.min(ratio));
    let v = eig.eigenvectors;
    Some(l * v * Matrix6::from_diagonal(&capped) * v.transpose() * l.transpose())
}

/// A robust information-weighted mean: see [`robust_mean`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustMean {
    pub mean: Vector6<f64>,
    /// The covariance of the mean, widened by `kappa`.
    pub covariance: Matrix6<f64>,
    /// The noise scale `κ ≥ 1`.
    pub kappa: f64,
    /// A typical value's information, widened by `kappa` as the covariance
    /// is: the (Huber-weighted) mean of the values' information over κ.
    pub frame_information: Matrix6<f64>,
}

/// A robust information-weighted mean of deviations with their covariances
/// (Huber weights at `clip_sigma`), the covariance of that mean, and the
/// noise scale `κ ≥ 1`: the median squared Mahalanobis distance over χ²₆'s
/// median. κ > 1 says the observations scatter more than their covariances
/// claim; the watch then widens them by κ.
pub fn robust_mean(values: &[(Vector6<f64>, Matrix6<f64>)], clip_sigma: f64) -> Option<RobustMean> {
    let infos: Vec<Matrix6<f64>> = values
        .iter()
        .map(|(_, c)| c.cholesky().map(|ch| ch.inverse()))
        .collect::<Option<_>>()?;
    let mut mean = values.first()?.0;
    let mut total = Matrix6::zeros();
    let mut weight = 0.0;
    for _ in 0..10 {
        let mut wi = Matrix6::zeros();
        let mut we = Vector6::zeros();
        weight = 0.0;
        for ((v, _), info) in values.iter().zip(&infos) {
            let d = v - mean;
            let m = d.dot(&(info * d)).sqrt();
            let w = if m > clip_sigma { clip_sigma / m } else { 1.0 };
            wi += info * w;
            we += info * v * w;
            weight += w;
        }
        let ch = wi.cholesky()?;
        mean = ch.solve(&we);
        total = wi;
    }
    let mut m2: Vec<f64> = values
        .iter()
        .zip(&infos)
        .map(|((v, _), info)| (v - mean).dot(&(info * (v - mean))))
        .collect();
    m2.sort_by(f64::total_cmp);
    let median = m2[m2.len() / 2];
    let kappa = (median / CHI2_6_MEDIAN).max(1.0);
    Some(RobustMean {
        mean,
        covariance: total.cholesky()?.inverse() * kappa,
        kappa,
        frame_information: total / (weight * kappa),
    })
}

/// Gaussian noise of standard deviation `sigma` per component (the tests of
/// this module and of [`super::change`]).
#[cfg(test)]
pub(crate) fn gaussian_noise(rng: &mut rand::rngs::StdRng, sigma: &Vector6<f64>) -> Vector6<f64> {
    use rand_distr::{Distribution, Normal};
    let g = Normal::new(0.0, 1.0).expect("unit normal");
    Vector6::from_fn(|k, _| g.sample(rng) * sigma[k])
}

#[cfg(test)]
mod tests {
    use super::gaussian_noise as noise;
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn information_is_capped_relative_to_a_typical_frame_only_where_it_claims_more() {
        let typical = Matrix6::from_diagonal(&Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0));
        let mut info = typical * 0.5;
        info[(0, 0)] = 10.0; // 10× the typical in the first direction
        let capped = cap_information(&info, &typical, 1.5).unwrap();
        assert!((capped[(0, 0)] - 1.5).abs() < 1e-9, "{capped}");
        for k in 1..6 {
            assert!((capped[(k, k)] - info[(k, k)]).abs() < 1e-9, "{capped}");
        }
        assert_eq!(
            cap_information(&(typical * 0.9), &typical, 1.5),
            Some(typical * 0.9)
        );
    }

    #[test]
    fn the_robust_mean_ignores_an_outlier_and_measures_the_noise_scale() {
        let sigma = Vector6::repeat(0.01);
        let cov = Matrix6::from_diagonal(&sigma.component_mul(&sigma));
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let mut v: Vec<_> = (0..200)
            .map(|_| (Vector6::repeat(0.5) + noise(&mut rng, &(sigma * 2.0)), cov))
            .collect();
        v[7].0 += Vector6::repeat(10.0);
        let RobustMean { mean, kappa, .. } = robust_mean(&v, 4.0).unwrap();
        assert!((mean - Vector6::repeat(0.5)).amax() < 0.005, "{mean}");
        assert!(
            (3.0..5.5).contains(&kappa),
            "κ {kappa} for a noise 2× the model"
        );
    }

    #[test]
    fn the_cap_holds_in_every_direction_of_a_correlated_typical_frame() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let g = Normal::new(0.0, 1.0).unwrap();
        let a = Matrix6::from_fn(|_, _| g.sample(&mut rng));
        let typical = a * a.transpose() + Matrix6::identity();
        let u = Vector6::from_fn(|_, _| g.sample(&mut rng));
        let info = typical * 0.5 + u * u.transpose() * 10.0;
        let capped = cap_information(&info, &typical, 1.5).unwrap();
        let l_inv = typical.cholesky().unwrap().l().try_inverse().unwrap();
        let relative = |m: &Matrix6<f64>| {
            let r = l_inv * m * l_inv.transpose();
            nalgebra::SymmetricEigen::new((r + r.transpose()) / 2.0).eigenvalues
        };
        assert!(
            relative(&info).max() > 1.5,
            "the test needs a frame above the cap"
        );
        assert!(
            relative(&capped).max() < 1.5 + 1e-9,
            "{}",
            relative(&capped)
        );
        // Only the direction above the cap lost weight: the rest is kept.
        let kept = relative(&(info - capped));
        assert!(kept.min() > -1e-9, "capping only removes weight: {kept}");
        let removed = kept.iter().filter(|&&e| e > 1e-9).count();
        assert_eq!(removed, 1, "one direction was above the cap: {kept}");
    }
}
