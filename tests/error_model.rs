//! The error model (issue 13) against Monte-Carlo: the covariance a marker
//! pose reports predicts the scatter of poses estimated from noisy corners,
//! and the covariance carried through the transform tree predicts the scatter
//! of the real head marker in the world.

use nalgebra::{Matrix6, Rotation3, UnitQuaternion, Vector2, Vector3, Vector6};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use vrparity::calibration::{
    calibrate, head_marker_residual, world_from_real_head_marker_covariance, CalibrationConfig,
    CornerNoise, MarkerPoseNoise, Sample,
};
use vrparity::geometry::{square_corners, unity_to_opencv, CameraIntrinsics, Pose};
use vrparity::synth::rig::{HeadStep, SimRig};
use vrparity::vision::estimate_pose;

/// `[ω; δt]` with `estimate = (exp(ω)·R, t + δt)` of `truth`.
fn perturbation(estimate: &Pose, truth: &Pose) -> Vector6<f64> {
    let w = (estimate.rotation * truth.rotation.inverse()).scaled_axis();
    let t = estimate.translation - truth.translation;
    Vector6::new(w.x, w.y, w.z, t.x, t.y, t.z)
}

fn empirical_covariance(v: &[Vector6<f64>]) -> Matrix6<f64> {
    let n = v.len() as f64;
    let mean = v.iter().sum::<Vector6<f64>>() / n;
    v.iter()
        .map(|x| (x - mean) * (x - mean).transpose())
        .sum::<Matrix6<f64>>()
        / (n - 1.0)
}

/// Every variance within 15 % and the predicted correlation structure kept:
/// `vᵀ Σ_pred⁻¹ v` of the samples averages 6 (χ² with 6 dof).
fn assert_matches(predicted: &Matrix6<f64>, samples: &[Vector6<f64>], what: &str) {
    let emp = empirical_covariance(samples);
    for k in 0..6 {
        let ratio = emp[(k, k)] / predicted[(k, k)];
        assert!(
            (0.85..1.15).contains(&ratio),
            "{what}: variance {k} empirical/predicted {ratio:.3}"
        );
    }
    let inv = predicted.try_inverse().unwrap();
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<Vector6<f64>>() / n;
    let chi2 = samples
        .iter()
        .map(|x| (x - mean).dot(&(inv * (x - mean))))
        .sum::<f64>()
        / n;
    assert!(
        (5.5..6.5).contains(&chi2),
        "{what}: mean χ² {chi2:.2}, want 6"
    );
}

/// Corners of a marker at `camera_from_marker` (Unity), OpenCV pixels.
fn corners(k: &CameraIntrinsics, camera_from_marker: &Pose, size_m: f64) -> [Vector2<f64>; 4] {
    let (r, t) = unity_to_opencv(camera_from_marker);
    square_corners(size_m).map(|p| k.project_cv(&(r * p + t)).unwrap())
}

fn noisy_pose(
    k: &CameraIntrinsics,
    truth: &[Vector2<f64>; 4],
    size_m: f64,
    sigma: f64,
    rng: &mut rand::rngs::StdRng,
) -> (Pose, MarkerPoseNoise) {
    let g = Normal::new(0.0, sigma).unwrap();
    let c = truth.map(|c| c + Vector2::new(g.sample(rng), g.sample(rng)));
    let p = estimate_pose(&c, size_m, k).unwrap();
    (p.camera_from_marker, p.noise.expect("a noise model"))
}

#[test]
fn a_marker_pose_covariance_predicts_the_scatter_of_estimates_from_noisy_corners() {
    let k = CameraIntrinsics::d435i_like(1280, 720);
    let mut rng = rand::rngs::StdRng::seed_from_u64(13);
    // A 15 cm marker at 1.8 m, turned 25° and pitched 10°: well away from the
    // two-solution ambiguity, so the estimates stay on one branch.
    let truth = Pose::new(
        UnitQuaternion::from_euler_angles(0.17, 0.44, 0.05),
        Vector3::new(0.12, -0.08, 1.8),
    );
    let size = 0.15;
    let ideal = corners(&k, &truth, size);
    let sigma = 0.3;
    let mut v = Vec::new();
    let mut predicted = None;
    let mut residual_ratio = 0.0;
    for _ in 0..4000 {
        let (pose, noise) = noisy_pose(&k, &ideal, size, sigma, &mut rng);
        predicted.get_or_insert(noise.covariance_per_px2 * sigma * sigma);
        residual_ratio += noise.residual_sum_sq_px2 / noise.residual_dof / (sigma * sigma);
        v.push(perturbation(&pose, &truth));
    }
    assert_matches(&predicted.unwrap(), &v, "camera_from_marker");
    // The residuals estimate σ² without bias.
    let ratio = residual_ratio / 4000.0;
    assert!((0.93..1.07).contains(&ratio), "residual σ² / σ² {ratio:.3}");
}

#[test]
fn the_real_head_markers_covariance_follows_the_transform_tree() {
    let k = CameraIntrinsics::d435i_like(1280, 720);
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    let config = CalibrationConfig {
        world_from_table_marker: Pose::new(
            UnitQuaternion::from_euler_angles(0.0, 0.3, 0.0),
            Vector3::new(0.2, 0.9, 0.1),
        ),
        ..CalibrationConfig::default()
    };
    let camera_from_table = Pose::new(
        UnitQuaternion::from_euler_angles(-0.35, 0.2, 0.02),
        Vector3::new(-0.1, -0.3, 1.7),
    );
    let camera_from_head = Pose::new(
        UnitQuaternion::from_euler_angles(0.1, -0.5, 0.0),
        Vector3::new(0.15, 0.2, 2.4),
    );
    let (table_size, head_size) = (0.15, 0.08);
    let (ct, ch) = (
        corners(&k, &camera_from_table, table_size),
        corners(&k, &camera_from_head, head_size),
    );
    let sigma = 0.05;
    let sample = |table: Pose, head: Pose, tn, hn| Sample {
        timestamp_us: 0,
        camera_from_table_marker: table,
        camera_from_head_marker: head,
        camera_from_table_marker_alt: None,
        camera_from_head_marker_alt: None,
        world_from_rig: Pose::IDENTITY,
        rig_from_center_eye: Pose::new(
            Rotation3::from_euler_angles(0.0, 2.9, 0.0).into(),
            Vector3::new(0.0, 1.6, 0.4),
        ),
        table_noise: Some(tn),
        head_noise: Some(hn),
        table_noise_alt: None,
        head_noise_alt: None,
        detection: Default::default(),
    };
    let truth = sample(
        camera_from_table,
        camera_from_head,
        noisy_pose(&k, &ct, table_size, sigma, &mut rng).1,
        noisy_pose(&k, &ch, head_size, sigma, &mut rng).1,
    );
    let noise = CornerNoise {
        table_sigma_px: sigma,
        head_sigma_px: sigma,
        dof: f64::INFINITY,
        table_split_px: None,
        head_split_px: None,
    };
    let predicted = world_from_real_head_marker_covariance(&config, &truth, &noise).unwrap();
    let world_truth = truth.world_from_real_head_marker(&config);
    let mut v = Vec::new();
    for _ in 0..4000 {
        let (t, tn) = noisy_pose(&k, &ct, table_size, sigma, &mut rng);
        let (h, hn) = noisy_pose(&k, &ch, head_size, sigma, &mut rng);
        let s = sample(t, h, tn, hn);
        v.push(perturbation(
            &s.world_from_real_head_marker(&config),
            &world_truth,
        ));
    }
    assert_matches(&predicted, &v, "world_from_real_head_marker");
    // Depth is far noisier than lateral for the small head marker: the
    // position covariance is strongly anisotropic (what the watch of issue 17
    // needs), even with the table marker's rotation error added laterally.
    let pos: nalgebra::Matrix3<f64> = predicted.fixed_view::<3, 3>(3, 3).into();
    let eig = pos.symmetric_eigenvalues();
    assert!(
        eig.max() / eig.min() > 10.0,
        "variance ratio {}",
        eig.max() / eig.min()
    );

    // The residual under the true rig has that covariance and a χ²₆ Mahalanobis norm.
    let mut chi2 = 0.0;
    for _ in 0..500 {
        let (t, tn) = noisy_pose(&k, &ct, table_size, sigma, &mut rng);
        let (h, hn) = noisy_pose(&k, &ch, head_size, sigma, &mut rng);
        let s = sample(t, h, tn, hn);
        // The rig that puts the virtual head marker exactly on the true real one.
        let world_from_rig = world_truth
            * config.center_eye_from_head_marker.inverse()
            * s.rig_from_center_eye.inverse();
        let r = head_marker_residual(&config, &s, &world_from_rig, &noise).unwrap();
        chi2 += r.mahalanobis_sq().unwrap();
    }
    let mean = chi2 / 500.0;
    assert!((5.0..7.0).contains(&mean), "mean χ² {mean:.2}, want 6");
}

/// Samples of a head stepping 30 cm sideways past the camera, the marker
/// poses estimated from corners with 0.05 px noise (so each carries its noise
/// model); `head_rotation_error` turns every head-marker rotation about the
/// camera's vertical, as a consistent out-of-plane error or a planar flip of a
/// small marker would, leaving its position as it is.
fn step_samples(head_rotation_error_deg: f64) -> (SimRig, Vec<Sample>) {
    let mut rig = SimRig::lab(8);
    rig.head.step = Some(HeadStep {
        start_s: 0.1,
        duration_s: 0.8,
        displacement: Vector3::new(0.3, 0.0, 0.0),
    });
    let k = CameraIntrinsics::d435i_like(1280, 720);
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    let turn = Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), head_rotation_error_deg.to_radians()),
        Vector3::zeros(),
    );
    let (table_m, head_m) = (
        rig.config.table_marker.size_m,
        rig.config.head_marker.size_m,
    );
    let samples = (0..30)
        .map(|i| {
            let f = rig.frame(i, 1_000_000);
            let observe = |truth: &Pose, size: f64, rng: &mut rand::rngs::StdRng| {
                noisy_pose(&k, &corners(&k, truth, size), size, 0.05, rng)
            };
            let (table, table_noise) = observe(&f.camera_from_table_marker, table_m, &mut rng);
            let (head, head_noise) = observe(&f.camera_from_head_marker, head_m, &mut rng);
            let head = Pose::new(turn.rotation * head.rotation, head.translation);
            Sample {
                timestamp_us: f.timestamp_us,
                camera_from_table_marker: table,
                camera_from_head_marker: head,
                camera_from_table_marker_alt: None,
                camera_from_head_marker_alt: None,
                world_from_rig: f.world_from_rig,
                rig_from_center_eye: f.rig_from_center_eye,
                table_noise: Some(table_noise),
                head_noise: Some(head_noise),
                table_noise_alt: None,
                head_noise_alt: None,
                detection: Default::default(),
            }
        })
        .collect();
    (rig, samples)
}

#[test]
fn a_rotation_yaw_far_from_the_trajectorys_is_left_out_and_said() {
    for (error_deg, discarded) in [(0.0, false), (12.0, true)] {
        let (rig, samples) = step_samples(error_deg);
        let r = calibrate(&rig.config, &samples).unwrap();
        let q = r.quality;
        assert!(
            q.yaw_from_positions_deg.is_some(),
            "the step gives a trajectory yaw"
        );
        assert_eq!(
            q.warnings.rotation_yaw_discarded, discarded,
            "rotation error {error_deg}°: rotation {:.3}°, trajectory {:?}",
            q.yaw_from_rotation_deg, q.yaw_from_positions_deg
        );
        let (_, yaw_error, _) = rig.errors(&r.world_from_rig, 0.0);
        let se = q.yaw_std_error_deg.expect("a standard error");
        println!(
            "rotation error {error_deg}°: yaw error {:.4}° ± {se:.4}°",
            yaw_error.to_degrees()
        );
        // Within its standard error, and far from the 12° a fused rotation would pull.
        assert!(
            yaw_error.to_degrees() < (3.5 * se).max(0.05) && yaw_error.to_degrees() < 0.5,
            "rotation error {error_deg}°: yaw error {:.4}° vs SE {se:.4}°",
            yaw_error.to_degrees()
        );
    }
}
