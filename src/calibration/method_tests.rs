//! Unit tests of the methods' private estimators.

use super::*;

/// Six head positions on a path, seen through a rig of yaw `yaw` with a
/// little noise, and per-sample covariances that differ (depth noisier).
fn trajectory(yaw: f64) -> Work {
    let mut w = Work::default();
    let offset = Vector3::new(0.3, 0.0, -0.2);
    for i in 0..6 {
        let f = i as f64;
        let virt = Vector3::new(0.1 * f - 0.25, 1.6, 0.05 * (f * 1.3).sin());
        let noise = Vector3::new(1e-4 * (f * 2.1).cos(), 0.0, 3e-4 * (f * 0.7).sin());
        w.kept_virt.push(virt);
        w.kept_real.push(yaw_rotation(yaw) * virt + offset + noise);
        let mut c = Matrix6::identity() * 1e-6;
        c[(3, 3)] = 1e-6 * (1.0 + 0.3 * f);
        c[(5, 5)] = 2e-5 * (1.0 + 0.1 * f);
        c[(3, 5)] = 2e-6;
        c[(5, 3)] = 2e-6;
        w.covariances.push(c);
    }
    w
}

#[test]
fn trajectory_yaw_sensitivity_matches_finite_differences() {
    // The fusion's rotation–trajectory covariance is built from this
    // derivative; its sign decides whether a shared table-marker error is
    // seen to add up or to cancel (it was once the wrong way round).
    let w = trajectory(0.4);
    let fit = yaw_from_positions_gls(&w, 0.0).expect("trajectory yaw");
    assert!((fit.yaw - 0.4).abs() < 0.01, "yaw {}", fit.yaw);
    let eps = 1e-7;
    for i in 0..w.kept_real.len() {
        let analytic = fit.sensitivity(&w, i);
        for axis in [0, 2] {
            let mut moved = w.clone();
            moved.kept_real[i][axis] += eps;
            let again = yaw_from_positions_gls(&moved, fit.yaw).expect("trajectory yaw");
            let numeric = wrap(again.yaw - fit.yaw) / eps;
            // Gauss–Newton's derivative leaves out terms of the order of the
            // residuals (here 1e-3 of it); a wrong sign is off by 200 %.
            assert!(
                (numeric - analytic[axis]).abs() <= 1e-2 * (1e-3 + numeric.abs()),
                "sample {i} axis {axis}: numeric {numeric}, analytic {}",
                analytic[axis]
            );
        }
        assert_eq!(analytic.y, 0.0);
    }
}

#[test]
fn spread_scales_only_the_part_it_sees() {
    // A shared variance stays whatever the spread says.
    assert_eq!(scale_variance(0.25, 4.0, 10.0), 0.25 * 4.0 + 6.0);
    assert_eq!(scale_variance(2.0, 0.0, 3.0), 3.0);
    // Only the estimated part carries the spread's degrees of freedom.
    assert_eq!(scaled_dof(1.0, 1.0, 1.0, 5.0), 5.0);
    assert!((scaled_dof(1.0, 1.0, 2.0, 5.0) - 20.0).abs() < 1e-12);
    assert_eq!(scaled_dof(1.0, 1e-9, 1.0, 5.0), MAX_SCALED_DOF);
    assert_eq!(scaled_dof(f64::NAN, 1.0, 1.0, 5.0), 5.0);
}

/// Head positions with a depth-dominated error: σ 1 mm along `depth`,
/// 0.05 mm across it (the small head marker's shape), `n` samples.
fn depth_noisy_positions(n: usize, seed: u64) -> (Work, Vector3<f64>) {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let depth = Vector3::new(0.6, 0.0, 0.8);
    let (across_a, across_b) = (Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.8, 0.0, -0.6));
    let mut w = Work::default();
    for i in 0..n {
        let virt = Vector3::new(0.01 * i as f64, 1.6, 0.3);
        let error = depth * 1e-3 * unit.sample(&mut rng)
            + (across_a * unit.sample(&mut rng) + across_b * unit.sample(&mut rng)) * 5e-5;
        w.p_virt.push(virt);
        w.p_real.push(virt + Vector3::new(0.2, 0.0, -0.1) + error);
        w.inliers.push(true);
    }
    (w, depth)
}

#[test]
fn the_position_gate_keeps_honest_samples_of_a_depth_dominated_error() {
    let (mut rejected, mut total) = (0, 0);
    for seed in 0..200 {
        for model in [false, true] {
            let (mut w, depth) = depth_noisy_positions(30, seed);
            // The model's information: the true covariance, up to a scale the
            // gate must not need.
            let covariance = depth * depth.transpose() * 1e-6
                + (Matrix3::identity() - depth * depth.transpose()) * 2.5e-9;
            let info = covariance.try_inverse().unwrap() * 7.0;
            fill(&mut w.gate_information, w.p_real.iter().map(|_| info));
            position_inliers(&UnitQuaternion::identity(), model, &mut w).unwrap();
            rejected += w.inliers.iter().filter(|&&ok| !ok).count();
            total += w.inliers.len();
        }
    }
    // χ² with 3 dof beyond its 1 − 10⁻³ quantile: 0.1 %, plus the median
    // scale's spread over 30 samples. The gate on lengths (k·MAD of |r|)
    // rejects 2.4 % of such samples (simulated, 90 000 samples).
    let rate = rejected as f64 / total as f64;
    assert!(
        rate < 0.005,
        "{rejected} of {total} honest samples rejected"
    );
}

#[test]
fn the_position_gate_rejects_a_small_sideways_outlier_a_length_gate_would_keep() {
    for model in [false, true] {
        let (mut w, depth) = depth_noisy_positions(30, 7);
        // 0.6 mm sideways: shorter than the depth error of a third of the
        // samples, but 12 σ across it.
        w.p_real[4] += Vector3::new(0.0, 6e-4, 0.0);
        // 2 cm along the depth: a gross outlier.
        w.p_real[9] += depth * 0.02;
        let covariance = depth * depth.transpose() * 1e-6
            + (Matrix3::identity() - depth * depth.transpose()) * 2.5e-9;
        let info = covariance.try_inverse().unwrap();
        fill(&mut w.gate_information, w.p_real.iter().map(|_| info));
        position_inliers(&UnitQuaternion::identity(), model, &mut w).unwrap();
        let out: Vec<usize> = (0..30).filter(|&i| !w.inliers[i]).collect();
        assert!(
            out.contains(&4) && out.contains(&9) && out.len() <= 3,
            "model {model}: rejected {out:?}"
        );
    }
}
