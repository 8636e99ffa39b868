//! Rotation and position averages (DESIGN §4).

use super::GeometryError;
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

fn check_weights(n: usize, weights: Option<&[f64]>) -> Result<(), GeometryError> {
    if n == 0 {
        return Err(GeometryError::Empty);
    }
    if let Some(w) = weights {
        if w.len() != n || w.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(GeometryError::BadWeights);
        }
        if w.iter().sum::<f64>() <= 0.0 {
            return Err(GeometryError::BadWeights);
        }
    }
    Ok(())
}

fn weight(weights: Option<&[f64]>, i: usize) -> f64 {
    weights.map_or(1.0, |w| w[i])
}

/// Angle (radians) between two rotations; `q` and `-q` are the same rotation.
pub fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// The seed paper's mean (eq. 3–4): flip each `q_i` to the hemisphere of the
/// first, take the (weighted) sum, normalise.
pub fn mean_sign_aligned(
    rotations: &[UnitQuaternion<f64>],
    weights: Option<&[f64]>,
) -> Result<UnitQuaternion<f64>, GeometryError> {
    check_weights(rotations.len(), weights)?;
    let q0 = rotations[0].coords;
    let mut sum = Vector4::zeros();
    for (i, q) in rotations.iter().enumerate() {
        let c = q.coords;
        let s = if c.dot(&q0) < 0.0 { -1.0 } else { 1.0 };
        sum += c * (s * weight(weights, i));
    }
    let n = sum.norm();
    if !(n > 1e-12) {
        return Err(GeometryError::Degenerate("the rotations cancel out"));
    }
    Ok(UnitQuaternion::new_unchecked(Quaternion::from(sum / n)))
}

/// Markley et al. (2007): the eigenvector of `Σ w_i q_i q_iᵀ` with the largest
/// eigenvalue — the chordal L2 mean, invariant to the sign of every input.
pub fn mean_markley(
    rotations: &[UnitQuaternion<f64>],
    weights: Option<&[f64]>,
) -> Result<UnitQuaternion<f64>, GeometryError> {
    check_weights(rotations.len(), weights)?;
    let mut m = Matrix4::zeros();
    for (i, q) in rotations.iter().enumerate() {
        let c = q.coords;
        m += c * c.transpose() * weight(weights, i);
    }
    let eig = m.symmetric_eigen();
    let (imax, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::MIN),
            |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
        );
    let v: Vector4<f64> = eig.eigenvectors.column(imax).into_owned();
    let v = if v.w < 0.0 { -v } else { v };
    Ok(UnitQuaternion::from_quaternion(Quaternion::from(v)))
}

/// Arithmetic (weighted) mean of points.
pub fn mean_position(
    points: &[Vector3<f64>],
    weights: Option<&[f64]>,
) -> Result<Vector3<f64>, GeometryError> {
    check_weights(points.len(), weights)?;
    let mut sum = Vector3::zeros();
    let mut wsum = 0.0;
    for (i, p) in points.iter().enumerate() {
        let w = weight(weights, i);
        sum += p * w;
        wsum += w;
    }
    Ok(sum / wsum)
}

/// Result of [`mean_robust`].
#[derive(Debug, Clone)]
pub struct RobustMean {
    /// Markley mean of the inliers.
    pub mean: UnitQuaternion<f64>,
    /// Geodesic L1 median of all inputs (the robust centre).
    pub median: UnitQuaternion<f64>,
    /// `inliers[i]` is false for rejected inputs.
    pub inliers: Vec<bool>,
    /// Angle (radians) of each input from the median.
    pub residuals: Vec<f64>,
    /// Rejection threshold used (radians).
    pub threshold: f64,
}

impl RobustMean {
    pub fn rejected(&self) -> usize {
        self.inliers.iter().filter(|&&b| !b).count()
    }
}

/// The scalars of a [`mean_robust_in`]; the per-input figures stay in the
/// [`AverageScratch`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustCentre {
    /// Markley mean of the inliers.
    pub mean: UnitQuaternion<f64>,
    /// Geodesic L1 median of all inputs (the robust centre).
    pub median: UnitQuaternion<f64>,
    /// Rejection threshold used (radians).
    pub threshold: f64,
}

/// Buffers of the robust averages, for a caller that averages again and
/// again (a calibration's convergence check after every sample): once they
/// have grown to the largest input, [`mean_robust_in`] and [`median_in`]
/// allocate nothing.
#[derive(Debug, Clone, Default)]
pub struct AverageScratch {
    inliers: Vec<bool>,
    residuals: Vec<f64>,
    kept: Vec<UnitQuaternion<f64>>,
    sorted: Vec<f64>,
}

impl AverageScratch {
    /// Room for `n` inputs.
    pub fn with_capacity(n: usize) -> Self {
        let mut s = Self::default();
        s.reserve(n);
        s
    }

    /// Grows the buffers to hold `n` inputs (never shrinks them).
    pub fn reserve(&mut self, n: usize) {
        reserve_total(&mut self.inliers, n);
        reserve_total(&mut self.residuals, n);
        reserve_total(&mut self.kept, n);
        reserve_total(&mut self.sorted, n);
    }

    /// Of the last [`mean_robust_in`]: `inliers()[i]` is false for rejected inputs.
    pub fn inliers(&self) -> &[bool] {
        &self.inliers
    }

    /// Of the last [`mean_robust_in`]: the angle (radians) of each input from the median.
    pub fn residuals(&self) -> &[f64] {
        &self.residuals
    }
}

/// Makes room for `n` elements in all (not `n` more).
pub(crate) fn reserve_total<T>(v: &mut Vec<T>, n: usize) {
    v.reserve_exact(n.saturating_sub(v.len()));
}

/// Scale of the MAD to a Gaussian standard deviation.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Robust rotation mean: the geodesic L1 median by Weiszfeld iteration on SO(3)
/// (Hartley et al. 2013) as a centre, rejection of inputs further from it than
/// `k · 1.4826 · MAD` (but never below `floor_rad`), then Markley's mean of the rest.
/// A single flipped pose cannot move the median, so it cannot move the result.
pub fn mean_robust(
    rotations: &[UnitQuaternion<f64>],
    k: f64,
    floor_rad: f64,
) -> Result<RobustMean, GeometryError> {
    let mut scratch = AverageScratch::default();
    let centre = mean_robust_in(rotations, k, floor_rad, &mut scratch)?;
    Ok(RobustMean {
        mean: centre.mean,
        median: centre.median,
        inliers: scratch.inliers,
        residuals: scratch.residuals,
        threshold: centre.threshold,
    })
}

/// [`mean_robust`] in the caller's buffers: the inliers and residuals are
/// left in `scratch` ([`AverageScratch::inliers`], [`AverageScratch::residuals`]).
pub fn mean_robust_in(
    rotations: &[UnitQuaternion<f64>],
    k: f64,
    floor_rad: f64,
    scratch: &mut AverageScratch,
) -> Result<RobustCentre, GeometryError> {
    check_weights(rotations.len(), None)?;
    let median = geodesic_median(rotations);
    let s = scratch;
    s.residuals.clear();
    s.residuals
        .extend(rotations.iter().map(|q| q.angle_to(&median)));
    let mad = median_in(&s.residuals, &mut s.sorted);
    let threshold = (k * MAD_TO_SIGMA * mad).max(floor_rad);
    s.inliers.clear();
    s.inliers
        .extend(s.residuals.iter().map(|&r| r <= threshold));
    s.kept.clear();
    s.kept.extend(
        rotations
            .iter()
            .zip(&s.inliers)
            .filter(|(_, &ok)| ok)
            .map(|(q, _)| *q),
    );
    // The median itself is always within the threshold of at least half the inputs.
    let mean = mean_markley(&s.kept, None)?;
    Ok(RobustCentre {
        mean,
        median,
        threshold,
    })
}

/// Median of a slice (average of the two middle values for even length).
pub fn median_of(values: &[f64]) -> f64 {
    median_in(values, &mut Vec::new())
}

/// [`median_of`], sorting a copy in `sorted` (a buffer kept by the caller).
pub fn median_in(values: &[f64], sorted: &mut Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    sorted.clear();
    sorted.extend_from_slice(values);
    // Unstable: the stable sort takes a heap buffer above 512 values. Under
    // `total_cmp` equal values are the same bits, so the order is the same.
    sorted.sort_unstable_by(|a, b| a.total_cmp(b));
    let v = &sorted[..];
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Weiszfeld's algorithm on SO(3), started from the medoid (the input with the
/// smallest summed distance to the others), which is itself robust.
fn geodesic_median(rotations: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let n = rotations.len();
    // The medoid costs O(n²); above a few hundred inputs a strided subset is enough.
    let stride = (n / 200).max(1);
    let candidates = || rotations.iter().step_by(stride);
    let mut current = *candidates()
        .map(|c| {
            let cost: f64 = candidates().map(|o| c.angle_to(o)).sum();
            (c, cost)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| c)
        .expect("non-empty");
    for _ in 0..100 {
        let mut num = Vector3::zeros();
        let mut den = 0.0;
        for q in rotations {
            let v = (current.inverse() * q).scaled_axis();
            let d = v.norm();
            if d < 1e-12 {
                continue;
            }
            num += v / d;
            den += 1.0 / d;
        }
        if den == 0.0 {
            break;
        }
        let step = num / den;
        current *= UnitQuaternion::from_scaled_axis(step);
        if step.norm() < 1e-13 {
            break;
        }
    }
    current
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn noisy_set(
        rng: &mut impl Rng,
        center: UnitQuaternion<f64>,
        sigma: f64,
        n: usize,
    ) -> Vec<UnitQuaternion<f64>> {
        let nd = Normal::new(0.0, sigma).unwrap();
        (0..n)
            .map(|_| {
                let v = Vector3::new(nd.sample(rng), nd.sample(rng), nd.sample(rng));
                center * UnitQuaternion::from_scaled_axis(v)
            })
            .collect()
    }

    fn flip_signs(rng: &mut impl Rng, qs: &[UnitQuaternion<f64>]) -> Vec<UnitQuaternion<f64>> {
        qs.iter()
            .map(|q| {
                if rng.gen_bool(0.5) {
                    UnitQuaternion::new_unchecked(-q.into_inner())
                } else {
                    *q
                }
            })
            .collect()
    }

    #[test]
    fn invariant_to_sign_flips() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let c = UnitQuaternion::from_euler_angles(0.3, 1.0, -0.4);
        let qs = noisy_set(&mut rng, c, 0.05, 40);
        let flipped = flip_signs(&mut rng, &qs);
        let a = mean_sign_aligned(&qs, None).unwrap();
        let b = mean_sign_aligned(&flipped, None).unwrap();
        assert!(a.angle_to(&b) < 1e-12);
        let a = mean_markley(&qs, None).unwrap();
        let b = mean_markley(&flipped, None).unwrap();
        assert!(a.angle_to(&b) < 1e-12);
        let a = mean_robust(&qs, 3.0, 1e-6).unwrap().mean;
        let b = mean_robust(&flipped, 3.0, 1e-6).unwrap().mean;
        assert!(a.angle_to(&b) < 1e-12);
    }

    #[test]
    fn exact_for_identical_inputs() {
        let c = UnitQuaternion::from_euler_angles(-1.2, 0.4, 2.5);
        let qs = vec![c; 17];
        assert!(mean_sign_aligned(&qs, None).unwrap().angle_to(&c) < 1e-12);
        assert!(mean_markley(&qs, None).unwrap().angle_to(&c) < 1e-12);
        let r = mean_robust(&qs, 3.0, 1e-6).unwrap();
        assert!(r.mean.angle_to(&c) < 1e-12 && r.rejected() == 0);
    }

    #[test]
    fn paper_and_markley_agree_to_third_order() {
        // The difference must shrink like σ³: halving σ divides it by ~8.
        let c = UnitQuaternion::from_euler_angles(0.1, -0.7, 0.2);
        let mut diffs = Vec::new();
        for &sigma in &[0.2, 0.1, 0.05] {
            let mut total = 0.0;
            for seed in 0..20 {
                let mut rng = rand::rngs::StdRng::seed_from_u64(100 + seed);
                // Anisotropic, skewed spread so the second-order terms do not cancel by symmetry.
                let qs: Vec<_> = noisy_set(&mut rng, c, sigma, 50)
                    .into_iter()
                    .enumerate()
                    .map(|(i, q)| {
                        if i % 3 == 0 {
                            q * UnitQuaternion::from_scaled_axis(Vector3::new(sigma, 0.0, 0.0))
                        } else {
                            q
                        }
                    })
                    .collect();
                let a = mean_sign_aligned(&qs, None).unwrap();
                let b = mean_markley(&qs, None).unwrap();
                total += a.angle_to(&b);
            }
            diffs.push(total / 20.0);
        }
        assert!(diffs[0] / sigma3(0.2) < 0.5, "{diffs:?}");
        let r1 = diffs[0] / diffs[1];
        let r2 = diffs[1] / diffs[2];
        assert!(r1 > 5.0 && r2 > 5.0, "ratios {r1} {r2} ({diffs:?})");
    }

    fn sigma3(s: f64) -> f64 {
        s * s * s
    }

    #[test]
    fn robust_ignores_a_flipped_outlier() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let c = UnitQuaternion::from_euler_angles(0.2, 0.9, -0.1);
        let qs = noisy_set(&mut rng, c, 0.1f64.to_radians(), 30);
        let clean = mean_robust(&qs, 3.0, 1e-6).unwrap();
        let mut bad = qs.clone();
        // A 180° flip about the marker's X axis: what an IPPE ambiguity can produce.
        bad[11] *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let robust = mean_robust(&bad, 3.0, 1e-6).unwrap();
        let moved = clean.mean.angle_to(&robust.mean).to_degrees();
        assert!(moved < 0.01, "moved {moved}°");
        assert!(!robust.inliers[11]);
        // The paper's plain mean is dragged far off by the same outlier.
        let plain = mean_sign_aligned(&bad, None).unwrap();
        assert!(plain.angle_to(&clean.mean).to_degrees() > 1.0);
    }

    #[test]
    fn robust_mean_and_median_in_reused_buffers_are_the_one_shot_ones() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let c = UnitQuaternion::from_euler_angles(0.2, -2.0, 0.3);
        let mut scratch = AverageScratch::with_capacity(8);
        let mut sorted = Vec::new();
        // Sizes up and down, past the 512 values where a stable sort would allocate.
        for n in [40, 3, 700, 1, 129, 2, 1000, 17] {
            let mut qs = noisy_set(&mut rng, c, 0.02, n);
            if n > 2 {
                qs[n / 2] *= UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 3.0);
            }
            let one_shot = mean_robust(&qs, 3.0, 1e-6).unwrap();
            let centre = mean_robust_in(&qs, 3.0, 1e-6, &mut scratch).unwrap();
            assert_eq!(centre.mean.coords, one_shot.mean.coords, "{n}");
            assert_eq!(centre.median.coords, one_shot.median.coords, "{n}");
            assert_eq!(centre.threshold.to_bits(), one_shot.threshold.to_bits());
            assert_eq!(scratch.inliers(), &one_shot.inliers[..]);
            assert_eq!(scratch.residuals(), &one_shot.residuals[..]);
            if n > 2 {
                assert!(
                    !one_shot.inliers[n / 2],
                    "{n}: the flipped input is rejected"
                );
            }
            let values = &one_shot.residuals;
            let mut stable = values.clone();
            stable.sort_by(|a, b| a.total_cmp(b));
            let expected = if n % 2 == 1 {
                stable[n / 2]
            } else {
                0.5 * (stable[n / 2 - 1] + stable[n / 2])
            };
            assert_eq!(median_in(values, &mut sorted).to_bits(), expected.to_bits());
            assert_eq!(median_of(values).to_bits(), expected.to_bits());
        }
    }

    #[test]
    fn empty_and_bad_weights() {
        assert_eq!(mean_markley(&[], None), Err(GeometryError::Empty));
        let q = [UnitQuaternion::identity(); 2];
        assert_eq!(
            mean_sign_aligned(&q, Some(&[1.0, -1.0])),
            Err(GeometryError::BadWeights)
        );
        assert_eq!(
            mean_position(&[Vector3::zeros()], Some(&[0.0])),
            Err(GeometryError::BadWeights)
        );
    }
}
