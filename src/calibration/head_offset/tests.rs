//! The estimator on exact and noisy corners of a simulated head (no rendering:
//! the rendered sessions are in tests/head_offset.rs).

use super::*;
use crate::geometry::{square_corners, yaw_rotation, CameraIntrinsics, Pose};
use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

struct Case {
    mounting: Pose,
    latency_us: i64,
    turn_deg: f64,
    nod_deg: f64,
    seconds: f64,
    sigma_px: f64,
    seed: u64,
}

impl Case {
    fn new(mounting: Pose, latency_us: i64) -> Case {
        Case {
            mounting,
            latency_us,
            turn_deg: 30.0,
            nod_deg: 18.0,
            seconds: 4.0,
            sigma_px: 0.1,
            seed: 1,
        }
    }
}

fn nominal() -> Pose {
    Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        Vector3::new(0.0, 0.03, 0.07),
    )
}

fn camera_from_rig() -> Pose {
    // A camera 1.5 m in front of the user, 10 cm lower, looking at the head.
    let eye = Vector3::new(0.1, 1.5, -1.5);
    let forward = (Vector3::new(0.0, 1.6, 0.0) - eye).normalize();
    let right = Vector3::y().cross(&forward).normalize();
    let up = forward.cross(&right);
    Pose::from_matrix(&Matrix3::from_columns(&[right, up, forward]), eye).inverse()
}

fn head(case: &Case, t: f64) -> Pose {
    let tau = std::f64::consts::TAU;
    let yaw = std::f64::consts::PI + case.turn_deg.to_radians() * (tau * t / 2.0).sin();
    let pitch = case.nod_deg.to_radians() * (tau * t / 1.6 + 0.5).sin();
    Pose::new(
        yaw_rotation(yaw) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch),
        Vector3::new(0.02 * (tau * t / 3.0).sin(), 1.6, 0.0),
    )
}

fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics::d435i_like(1280, 720)
}

const SIZE_M: f64 = 0.08;

fn simulate(case: &Case) -> (Vec<HeadMarkerView>, Vec<HeadPose>, Pose) {
    let truth = nominal() * case.mounting;
    let k = intrinsics();
    let mut rng = rand::rngs::StdRng::seed_from_u64(case.seed);
    let noise = Normal::new(0.0, case.sigma_px.max(1e-300)).unwrap();
    let mut poses = Vec::new();
    let mut t_us = 0i64;
    let end_us = (case.seconds * 1e6) as i64 + case.latency_us + 50_000;
    while t_us <= end_us {
        poses.push(HeadPose {
            timestamp_us: t_us,
            rig_from_center_eye: head(case, t_us as f64 * 1e-6),
        });
        t_us += 11_111;
    }
    let mut views = Vec::new();
    let frames = (case.seconds * 30.0) as usize;
    for i in 0..frames {
        let captured_us = 20_000 + i as i64 * 33_333;
        let camera_from_marker = camera_from_rig() * head(case, captured_us as f64 * 1e-6) * truth;
        let corners = square_corners(SIZE_M).map(|p| {
            let px = k
                .project_unity(&camera_from_marker.transform_point(&p))
                .unwrap();
            if case.sigma_px > 0.0 {
                px + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
            } else {
                px
            }
        });
        views.push(HeadMarkerView {
            timestamp_us: captured_us + case.latency_us,
            corners_px: corners,
            // A planar pose a little off, as a detector's would be.
            camera_from_head_marker: Pose::new(
                UnitQuaternion::from_scaled_axis(Vector3::new(0.01, -0.01, 0.005))
                    * camera_from_marker.rotation,
                camera_from_marker.translation + Vector3::new(0.0, 0.0, 0.004),
            ),
            alternative: None,
        });
    }
    (views, poses, truth)
}

fn options() -> HeadOffsetOptions {
    HeadOffsetOptions::new(intrinsics(), SIZE_M)
}

fn errors(r: &HeadOffsetResult, truth: &Pose) -> (f64, f64) {
    (
        (r.center_eye_from_head_marker.translation - truth.translation).norm() * 1e3,
        r.center_eye_from_head_marker.angle_to(truth).to_degrees(),
    )
}

fn mounting(dx_mm: f64, dy_mm: f64, dz_mm: f64, axis: Vector3<f64>, deg: f64) -> Pose {
    Pose::new(
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()),
        Vector3::new(dx_mm, dy_mm, dz_mm) * 1e-3,
    )
}

#[test]
fn exact_corners_give_the_mounting_and_the_latency() {
    let mut case = Case::new(
        mounting(12.0, -8.0, 10.0, Vector3::new(1.0, 2.0, -1.0), 4.0),
        60_000,
    );
    case.sigma_px = 0.0;
    let (views, poses, truth) = simulate(&case);
    let r = estimate_head_offset(&views, &poses, &options()).expect("estimate");
    let (dp, da) = errors(&r, &truth);
    // Only the VR track's linear interpolation (90 Hz) separates model and truth.
    assert!(dp < 0.02 && da < 0.005, "{dp} mm, {da}°");
    assert!(
        (r.camera_latency_us - 60_000).abs() < 200,
        "{}",
        r.camera_latency_us
    );
    assert_eq!(r.samples_used, views.len());
    assert!(r.residual_rms_px < 0.01, "{}", r.residual_rms_px);
    let z = r.camera_from_rig;
    assert!((z.translation - camera_from_rig().translation).norm() < 1e-4);
}

#[test]
fn noisy_corners_recover_mountings_and_latencies_within_the_targets() {
    for (m, latency_us, seed) in [
        (mounting(20.0, 0.0, 0.0, Vector3::y(), 5.0), 0, 2),
        (
            mounting(-11.0, 9.0, 8.0, Vector3::new(1.0, 0.0, 1.0), -5.0),
            45_000,
            3,
        ),
        (
            mounting(5.0, -14.0, -12.0, Vector3::new(0.3, -1.0, 0.2), 3.0),
            150_000,
            4,
        ),
        (Pose::IDENTITY, 100_000, 5),
    ] {
        let mut case = Case::new(m, latency_us);
        case.seed = seed;
        let (views, poses, truth) = simulate(&case);
        let r = estimate_head_offset(&views, &poses, &options()).expect("estimate");
        let (dp, da) = errors(&r, &truth);
        assert!(dp < 0.5 && da < 0.1, "latency {latency_us}: {dp} mm, {da}°");
        assert!(
            (r.camera_latency_us - latency_us).abs() < 2_000,
            "latency {latency_us}: got {}",
            r.camera_latency_us
        );
        assert!(
            (r.corner_sigma_px - 0.1).abs() < 0.02,
            "σ {}",
            r.corner_sigma_px
        );
    }
}

#[test]
fn standard_errors_cover_the_errors() {
    // Over independent noise draws, |error| ≤ 1.96 SE about 95 % of the time.
    let (mut inside, mut total) = (0, 0);
    for seed in 0..20 {
        let mut case = Case::new(
            mounting(7.0, 3.0, -9.0, Vector3::new(1.0, 1.0, 0.0), 2.0),
            70_000,
        );
        case.seed = 100 + seed;
        case.sigma_px = 0.3;
        let (views, poses, truth) = simulate(&case);
        let r = estimate_head_offset(&views, &poses, &options()).expect("estimate");
        let d = (r.center_eye_from_head_marker.translation - truth.translation) * 1e3;
        for k in 0..3 {
            total += 1;
            inside += usize::from(d[k].abs() <= 1.96 * r.position_std_error_mm[k]);
        }
        total += 1;
        inside += usize::from(
            ((r.camera_latency_us - 70_000) as f64).abs() <= 1.96 * r.latency_std_error_us + 1.0,
        );
    }
    let rate = inside as f64 / total as f64;
    assert!(
        (0.85..=1.0).contains(&rate),
        "coverage {rate} ({inside} of {total})"
    );
}

#[test]
fn pure_yaw_is_refused_naming_the_nod() {
    let mut case = Case::new(mounting(10.0, 0.0, 0.0, Vector3::x(), 2.0), 0);
    case.nod_deg = 0.0;
    let (views, poses, _) = simulate(&case);
    let e = estimate_head_offset(&views, &poses, &options()).unwrap_err();
    assert!(matches!(e, HeadOffsetError::MissingMotion(_)), "{e}");
    assert!(e.to_string().contains("nod as well as turn"), "{e}");
    let mut still = Case::new(Pose::IDENTITY, 0);
    still.nod_deg = 0.0;
    still.turn_deg = 0.5;
    let (views, poses, _) = simulate(&still);
    let e = estimate_head_offset(&views, &poses, &options()).unwrap_err();
    assert!(e.to_string().contains("hardly rotated"), "{e}");
}

#[test]
fn flipped_poses_and_bad_corners_are_resolved_and_counted() {
    let case = Case::new(
        mounting(-6.0, 12.0, 4.0, Vector3::new(0.0, 1.0, 1.0), 3.0),
        30_000,
    );
    let (mut views, poses, truth) = simulate(&case);
    for (i, v) in views.iter_mut().enumerate() {
        if i % 7 == 3 {
            // The detector's best is the mirror; the true one is the alternative.
            let flipped = Pose::new(
                UnitQuaternion::from_scaled_axis(Vector3::new(0.5, 0.2, 0.0))
                    * v.camera_from_head_marker.rotation,
                v.camera_from_head_marker.translation,
            );
            v.alternative = Some(v.camera_from_head_marker);
            v.camera_from_head_marker = flipped;
        }
        if i % 29 == 5 {
            v.corners_px[2].x += 6.0;
        }
    }
    let r = estimate_head_offset(&views, &poses, &options()).expect("estimate");
    let (dp, da) = errors(&r, &truth);
    assert!(dp < 0.5 && da < 0.1, "{dp} mm, {da}°");
    assert_eq!(
        r.alternatives_chosen,
        views.iter().filter(|v| v.alternative.is_some()).count()
    );
    assert_eq!(
        r.rejected.outlier,
        (0..views.len()).filter(|i| i % 29 == 5).count()
    );
    assert_eq!(r.samples_used + r.samples_rejected, views.len());
}

#[test]
fn bad_input_is_named() {
    let case = Case::new(Pose::IDENTITY, 0);
    let (mut views, poses, _) = simulate(&case);
    views[4].corners_px[1].y = f64::NAN;
    let e = estimate_head_offset(&views, &poses, &options()).unwrap_err();
    assert!(e.to_string().contains("view 4"), "{e}");
    let e = estimate_head_offset(&views[..3], &poses, &options()).unwrap_err();
    assert!(matches!(e, HeadOffsetError::NotEnoughViews { .. }), "{e}");
}

#[test]
fn the_procedure_reports_coverage_and_solves_when_ready() {
    let case = Case::new(
        mounting(8.0, -5.0, 6.0, Vector3::new(1.0, 0.0, 0.0), 2.5),
        40_000,
    );
    let (views, poses, truth) = simulate(&case);
    let mut p = HeadOffsetProcedure::new(options());
    p.begin(options(), 3_500_000, 30_000_000);
    let mut next = 0;
    let mut saw_partial = false;
    for v in &views {
        while next < poses.len() && poses[next].timestamp_us <= v.timestamp_us {
            p.feed_head_pose(poses[next]).unwrap();
            next += 1;
        }
        p.feed_view(*v).unwrap();
        let s = p.status();
        if s.state == HeadOffsetState::Collecting && s.progress > 0.1 && s.progress < 0.9 {
            saw_partial = true;
        }
    }
    assert!(saw_partial, "progress never showed partial coverage");
    assert_eq!(p.state(), HeadOffsetState::Ready, "{:?}", p.status());
    let r = p.solve_if_ready(false).expect("ready").expect("solved");
    assert!(errors(&r, &truth).0 < 0.5);
    assert_eq!(p.status().state, HeadOffsetState::Done);
}

/// Issue 16 §6: VR poses at INT64_MIN and INT64_MAX are a gap, not a wrap
/// (`b − a` overflowed: a panic in debug builds, a 1 µs span in release);
/// latency bounds at the ends of i64 are refused (their midpoint overflowed,
/// and the latency search took a step per millisecond of the range).
#[test]
fn timestamps_at_the_ends_of_int64_are_a_gap() {
    let poses = [
        HeadPose {
            timestamp_us: i64::MIN,
            rig_from_center_eye: Pose::IDENTITY,
        },
        HeadPose {
            timestamp_us: i64::MAX,
            rig_from_center_eye: Pose::IDENTITY,
        },
    ];
    let track = HeadTrack::new(&poses).unwrap();
    for t in [i64::MIN as f64 + 1e6, 0.0, i64::MAX as f64 - 1e6] {
        assert!(track.at(t).is_none(), "{t}");
    }
    assert!(track.at(i64::MIN as f64).is_some());

    let case = Case::new(Pose::IDENTITY, 0);
    let (views, poses, _) = simulate(&case);
    for (min, max) in [
        (i64::MAX - 10, i64::MAX),
        (i64::MIN, i64::MAX),
        (0, 2_000_001),
    ] {
        let mut far = options();
        far.latency_min_us = min;
        far.latency_max_us = max;
        let e = estimate_head_offset(&views, &poses, &far).unwrap_err();
        assert!(e.to_string().contains("must be between 0 and 2 s"), "{e}");
    }
}
