//! Calibration from exact and noisy marker poses (DESIGN §5).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use vrparity::calibration::level::level_samples;
use vrparity::calibration::{
    calibrate, resolve_ambiguities, CalibrationConfig, CalibrationScratch, Method, Sample,
};
use vrparity::geometry::{opencv_to_unity, up_axis_tilt_deg, yaw_rotation, Pose};
use vrparity::synth::rig::{head_rotation, look_at, PoseNoise, SimRig};

fn samples(rig: &mut SimRig, n: usize) -> Vec<Sample> {
    (0..n)
        .map(|i| {
            let f = rig.frame(i, 1_000_000);
            Sample {
                timestamp_us: f.timestamp_us,
                camera_from_table_marker: f.camera_from_table_marker,
                camera_from_head_marker: f.camera_from_head_marker,
                camera_from_table_marker_alt: None,
                camera_from_head_marker_alt: None,
                world_from_rig: f.world_from_rig,
                rig_from_center_eye: f.rig_from_center_eye,
                table_noise: None,
                head_noise: None,
                table_noise_alt: None,
                head_noise_alt: None,
                detection: Default::default(),
            }
        })
        .collect()
}

fn angle_deg(a: &Pose, b: &Pose) -> f64 {
    a.angle_to(b).to_degrees()
}

#[test]
fn world_yaw_is_exact_for_any_rig_and_head_pose() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for seed in 0..1000 {
        let mut rig = SimRig::lab(seed);
        rig.head.pitch = rng.gen_range(-45f64..45.0).to_radians();
        rig.head.roll = rng.gen_range(-45f64..45.0).to_radians();
        rig.head.yaw = rng.gen_range(-180f64..180.0).to_radians();
        rig.head.sway_m = 0.02;
        rig.head.sway_rad = 3f64.to_radians();
        let s = samples(&mut rig, 6);
        let result = calibrate(&rig.config, &s).unwrap();
        let pos = (result.world_from_rig.translation - rig.world_from_rig_true.translation).norm();
        let ang = angle_deg(&result.world_from_rig, &rig.world_from_rig_true);
        let tilt = up_axis_tilt_deg(
            &rig.world_from_rig_current.rotation,
            &result.world_from_rig.rotation,
        );
        worst = (worst.0.max(pos), worst.1.max(ang), worst.2.max(tilt));
        assert_eq!(result.quality.samples_rejected, 0, "seed {seed}");
    }
    assert!(worst.0 < 1e-9, "position error {} m", worst.0);
    assert!(worst.1 < 1e-9, "rotation error {}°", worst.1);
    assert!(worst.2 < 1e-9, "floor tilt {}°", worst.2);
}

/// A rig whose tracking space must be turned by exactly `correction_deg` about +Y,
/// with the head pitched by `pitch_deg`.
fn paper_case(correction_deg: f64, pitch_deg: f64) -> SimRig {
    let mut rig = SimRig::lab(7);
    rig.world_from_rig_true = Pose::IDENTITY;
    rig.world_from_rig_current = Pose::new(
        yaw_rotation(correction_deg.to_radians()).inverse(),
        Vector3::new(0.3, 0.0, -0.2),
    );
    rig.head.yaw = std::f64::consts::PI;
    rig.head.position = Vector3::new(0.0, 1.6, 0.5);
    rig.head.pitch = pitch_deg.to_radians();
    rig.head.sway_m = 0.0;
    rig.head.sway_rad = 0.0;
    rig
}

#[test]
fn paper_is_exact_with_a_level_head() {
    let mut rig = paper_case(60.0, 0.0);
    rig.config.method = Method::Paper;
    let s = samples(&mut rig, 10);
    let r = calibrate(&rig.config, &s).unwrap();
    assert!((r.world_from_rig.translation - rig.world_from_rig_true.translation).norm() < 1e-9);
    assert!(angle_deg(&r.world_from_rig, &rig.world_from_rig_true) < 1e-9);
    assert!(r.quality.floor_tilt_deg < 1e-9);
}

#[test]
fn paper_tilts_the_floor_with_a_pitched_head_and_world_yaw_does_not() {
    let mut rig = paper_case(60.0, 10.0);
    let s = samples(&mut rig, 10);
    let mut config = rig.config.clone();
    config.method = Method::Paper;
    let paper = calibrate(&config, &s).unwrap();
    let tilt = up_axis_tilt_deg(
        &rig.world_from_rig_true.rotation,
        &paper.world_from_rig.rotation,
    );
    println!("paper method: 60° correction, head pitched 10° → floor tilt {tilt:.3}°");
    // The literal formula restricts about the head marker's own (pitched) Y axis.
    assert!((8.0..12.0).contains(&tilt), "tilt {tilt}°");
    config.method = Method::WorldYaw;
    let ours = calibrate(&config, &s).unwrap();
    assert!(
        up_axis_tilt_deg(
            &rig.world_from_rig_true.rotation,
            &ours.world_from_rig.rotation
        ) < 1e-9
    );
    assert!(angle_deg(&ours.world_from_rig, &rig.world_from_rig_true) < 1e-9);
}

#[test]
fn full_method_recovers_a_tilted_correction() {
    // Full (diagnostics) also recovers a correction with pitch, which world-yaw must not.
    let mut rig = SimRig::lab(3);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2f64.to_radians());
    rig.world_from_rig_true = Pose::new(tilt, Vector3::zeros()) * rig.world_from_rig_true;
    let s = samples(&mut rig, 8);
    let mut config = rig.config.clone();
    config.method = Method::Full;
    let full = calibrate(&config, &s).unwrap();
    assert!(angle_deg(&full.world_from_rig, &rig.world_from_rig_true) < 1e-9);
    config.method = Method::WorldYaw;
    let ours = calibrate(&config, &s).unwrap();
    assert!(ours.quality.floor_tilt_deg < 1e-9);
    assert!(
        (ours.quality.discarded_tilt_deg - 2.0).abs() < 0.05,
        "{}",
        ours.quality.discarded_tilt_deg
    );
}

#[test]
fn noisy_poses_with_flips_stay_accurate() {
    let mut rig = SimRig::lab(11);
    rig.noise = PoseNoise::typical();
    let s = samples(&mut rig, 300);
    let r = calibrate(&rig.config, &s).unwrap();
    let (pos, yaw, tilt) = rig.errors(&r.world_from_rig, 0.0);
    assert!(r.quality.samples_rejected > 0, "flips must be rejected");
    assert!(tilt < 1e-9);
    assert!(pos < 0.01, "head position error {} mm", pos * 1e3);
    assert!(yaw.to_degrees() < 0.5, "yaw error {}°", yaw.to_degrees());
}

#[test]
fn bad_input_is_reported() {
    let config = CalibrationConfig::default();
    assert!(calibrate(&config, &[]).is_err());
    let mut bad = config.clone();
    bad.head_marker.id = bad.table_marker.id;
    let e = calibrate(&bad, &[]).unwrap_err().to_string();
    assert!(e.contains("id"), "{e}");
    let mut bad = config.clone();
    bad.table_marker.size_m = f64::NAN;
    assert!(calibrate(&bad, &[])
        .unwrap_err()
        .to_string()
        .contains("table_marker.size_m"));
}

#[test]
fn conversion_gives_the_placement_back() {
    // A marker placed in Unity world, seen from a camera placed in Unity world. Build
    // the OpenCV camera_from_marker independently from the corner points in OpenCV's
    // frames, convert, and compose back to the world.
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    for _ in 0..200 {
        let eye = Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(0.5..2.0), -2.0);
        let world_from_camera = look_at(eye, Vector3::new(0.0, 1.0, 0.0));
        let world_from_marker = Pose::new(
            head_rotation(
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            ),
            Vector3::new(
                rng.gen_range(-0.5..0.5),
                rng.gen_range(0.5..1.5),
                rng.gen_range(-0.5..0.5),
            ),
        );
        let s = 0.15;
        // Object points shared by both marker conventions (z = 0): TL, TR, BL.
        let corner = |x: f64, y: f64| {
            let p_unity_cam = world_from_camera
                .inverse()
                .transform_point(&world_from_marker.transform_point(&Vector3::new(x, y, 0.0)));
            Vector3::new(p_unity_cam.x, -p_unity_cam.y, p_unity_cam.z) // OpenCV camera: +Y down
        };
        let (tl, tr, bl) = (
            corner(-s / 2.0, s / 2.0),
            corner(s / 2.0, s / 2.0),
            corner(-s / 2.0, -s / 2.0),
        );
        let x_cv = (tr - tl) / s;
        let y_cv = (tl - bl) / s; // OpenCV marker +Y up
        let z_cv = x_cv.cross(&y_cv); // right-handed: +Z out of the face
        let r_cv = Matrix3::from_columns(&[x_cv, y_cv, z_cv]);
        let t_cv = (tr + bl) / 2.0;
        let camera_from_marker = opencv_to_unity(&r_cv, &t_cv);
        let back = world_from_camera * camera_from_marker;
        assert!((back.translation - world_from_marker.translation).norm() < 1e-12);
        let a = back.angle_to(&world_from_marker);
        assert!(a < 1e-12, "angle {a}");
    }
}

#[test]
fn a_reused_scratch_gives_the_one_shot_results_bit_for_bit() {
    // One scratch for calibrations of every method, larger and smaller sample
    // sets, ambiguous and flipped poses, position outliers, errors in between.
    let mut scratch = CalibrationScratch::with_capacity(4);
    let flip = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.5);
    let mut rejected = 0;
    for (k, n) in [25, 3, 120, 1, 0, 60, 7, 40].into_iter().enumerate() {
        let mut rig = SimRig::lab(60 + k as u64);
        rig.noise = PoseNoise::typical();
        rig.head.pitch = (5.0 * k as f64).to_radians();
        let mut s = samples(&mut rig, n);
        for (i, x) in s.iter_mut().enumerate() {
            if k % 2 == 1 {
                let other = |p: Pose| Pose::new(p.rotation * flip, p.translation);
                x.camera_from_table_marker_alt = Some(other(x.camera_from_table_marker));
                x.camera_from_head_marker_alt = Some(other(x.camera_from_head_marker));
                if i % 3 == 0 {
                    let best = x.camera_from_head_marker;
                    x.camera_from_head_marker = other(best);
                    x.camera_from_head_marker_alt = Some(best);
                }
            }
            if i % 6 == 5 {
                x.camera_from_head_marker.translation.z += 0.08;
            }
        }
        for method in [Method::WorldYaw, Method::Paper, Method::Full] {
            let config = CalibrationConfig {
                method,
                ..rig.config.clone()
            };
            let one_shot = calibrate(&config, &s);
            let reused = scratch.calibrate(&config, &s);
            // Debug prints every f64 exactly (and -0 apart from 0).
            assert_eq!(
                format!("{reused:?}"),
                format!("{one_shot:?}"),
                "{n} samples, {method:?}"
            );
            assert_eq!(one_shot.is_ok(), n > 0);
            if n > 0 {
                // The samples it calibrated: the public ambiguity resolution's.
                let resolved = resolve_ambiguities(&config, &s).unwrap();
                assert_eq!(format!("{:?}", scratch.samples()), format!("{resolved:?}"));
            }
            if let Ok(r) = one_shot {
                rejected += r.quality.samples_rejected;
            }
            // Levelled in the scratch = calibrated after `level_samples`.
            let levelling = UnitQuaternion::from_euler_angles(0.01, -0.02, 0.015);
            let one_shot = calibrate(&config, &level_samples(&s, &levelling));
            let reused = scratch.calibrate_levelled(&config, &s, &levelling);
            assert_eq!(
                format!("{reused:?}"),
                format!("{one_shot:?}"),
                "{n} levelled"
            );
        }
    }
    assert!(rejected > 10, "outliers were rejected: {rejected}");
    // Bad input after good: the same errors.
    let mut s = samples(&mut SimRig::lab(1), 5);
    s[3].rig_from_center_eye.translation.x = f64::NAN;
    let config = CalibrationConfig::default();
    assert_eq!(scratch.calibrate(&config, &s), calibrate(&config, &s));
    assert!(scratch
        .calibrate(&config, &s)
        .unwrap_err()
        .to_string()
        .contains("sample 3: rig_from_center_eye"));
}
