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
