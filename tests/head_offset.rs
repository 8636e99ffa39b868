//! The head-offset procedure (issue 15) on rendered sessions: the head marker
//! mounted off its configured pose, the head turning and nodding in front of
//! the camera; the mounting and the latency recovered, a pure turn refused,
//! and the calibration afterwards as good as with a correctly mounted marker.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use std::path::PathBuf;
use std::process::Command;
use vrparity::calibration::head_offset::{
    estimate_head_offset, HeadOffsetError, HeadOffsetOptions, HeadOffsetResult, HeadPose,
};
use vrparity::calibration::{CalibrationConfig, Method};
use vrparity::camera::GrayImage;
use vrparity::geometry::Pose;
use vrparity::pipeline::Pipeline;
use vrparity::synth::session::{head_offset_mounting, Scenario, SimSession, VR_INTERVAL_US};
use vrparity::vision::FrameProcessor;

const W: u32 = 1280;
const H: u32 = 720;
/// 4 s at 30 fps.
const FRAMES: usize = 120;

fn mounting(mm: [f64; 3], axis: [f64; 3], deg: f64) -> Pose {
    Pose::new(
        UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(Vector3::new(axis[0], axis[1], axis[2])),
            deg.to_radians(),
        ),
        Vector3::new(mm[0], mm[1], mm[2]) * 1e-3,
    )
}

/// Renders `frames` frames of `sim`, detects the head marker and runs the estimator.
fn measure(sim: &mut SimSession, frames: usize) -> Result<HeadOffsetResult, HeadOffsetError> {
    let c = sim.rig.config.clone();
    let mut processor = FrameProcessor::new(
        sim.dictionary,
        sim.scene.intrinsics,
        c.table_marker,
        c.head_marker,
    )
    .unwrap();
    let mut image = GrayImage::new(W, H);
    let mut views = Vec::new();
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        processor.begin_frame(ts);
        let observation = processor.process(&image).unwrap();
        views.extend(observation.head_marker_view(ts));
    }
    let end_us = frames as i64 * sim.rig.frame_interval_us + sim.latency_us + VR_INTERVAL_US;
    let poses: Vec<HeadPose> = (0..)
        .map(|k| k * VR_INTERVAL_US)
        .take_while(|&t| t <= end_us)
        .map(|t| HeadPose {
            timestamp_us: t,
            rig_from_center_eye: sim.vr_pose(t).rig_from_center_eye,
        })
        .collect();
    let options = HeadOffsetOptions::new(sim.scene.intrinsics, c.head_marker.size_m);
    estimate_head_offset(&views, &poses, &options)
}

fn offset_errors(r: &HeadOffsetResult, truth: &Pose) -> (f64, f64) {
    (
        (r.center_eye_from_head_marker.translation - truth.translation).norm() * 1e3,
        r.center_eye_from_head_marker.angle_to(truth).to_degrees(),
    )
}

#[test]
fn rendered_mountings_and_latencies_are_recovered() {
    for (m, latency_us, seed) in [
        (mounting([20.0, 0.0, 0.0], [0.0, 1.0, 0.0], 5.0), 0, 3),
        (mounting([-8.0, 6.0, 5.0], [1.0, 1.0, 0.5], 2.0), 45_000, 4),
        (
            mounting([6.0, -12.0, -14.0], [1.0, -0.3, 0.2], -4.0),
            150_000,
            5,
        ),
    ] {
        let mut sim = SimSession::new(Scenario::HeadOffset, W, H, seed).unwrap();
        sim.rig.head_mounting = m;
        sim.latency_us = latency_us;
        let truth = sim.rig.center_eye_from_real_head_marker();
        let r = measure(&mut sim, FRAMES).expect("estimate");
        let (dp, da) = offset_errors(&r, &truth);
        eprintln!(
            "latency {latency_us}: {dp:.3} mm, {da:.4}°, latency {} µs (± {:.0}), {} used, {:.3} px",
            r.camera_latency_us, r.latency_std_error_us, r.samples_used, r.residual_rms_px
        );
        assert!(dp < 0.5, "latency {latency_us}: position off by {dp} mm");
        assert!(da < 0.1, "latency {latency_us}: rotation off by {da}°");
        assert!(
            (r.camera_latency_us - latency_us).abs() < 2_000,
            "latency {latency_us}: got {}",
            r.camera_latency_us
        );
        assert!(r.samples_used >= FRAMES * 9 / 10, "{} used", r.samples_used);
    }
}

#[test]
fn a_rendered_pure_turn_is_refused_naming_the_nod() {
    let mut sim = SimSession::new(Scenario::HeadOffset, W, H, 6).unwrap();
    if let Some(m) = sim.rig.head.turn_nod.as_mut() {
        m.nod_rad = 0.0;
    }
    let e = measure(&mut sim, 60).unwrap_err();
    assert!(matches!(e, HeadOffsetError::MissingMotion(_)), "{e}");
    assert!(e.to_string().contains("nod as well as turn"), "{e}");
}

/// Calibrates a swaying-head session rendered with `sim` under `config`'s head offset.
fn calibrate(sim: &mut SimSession, config: &CalibrationConfig, frames: usize) -> (f64, f64) {
    let mut config = config.clone();
    config.method = Method::WorldYaw;
    config.sample_count = frames;
    let mut pipeline = Pipeline::new(config, sim.dictionary, sim.scene.intrinsics).unwrap();
    let mut image = GrayImage::new(W, H);
    let mut t = 0;
    for i in 0..frames {
        let captured = i as i64 * sim.rig.frame_interval_us;
        while t <= captured + VR_INTERVAL_US {
            pipeline.feed_vr_pose(&sim.vr_pose(t)).unwrap();
            t += VR_INTERVAL_US;
        }
        let ts = sim.render_frame(i, &mut image);
        pipeline.feed_frame(ts, &image).unwrap();
    }
    let report = pipeline.finish(Method::WorldYaw);
    let r = report.result.expect("calibration result");
    let (position, yaw, _) = sim.errors(&r.world_from_rig);
    (position * 1e3, yaw.to_degrees())
}

#[test]
fn the_calibration_after_the_procedure_is_as_good_as_with_a_correct_mounting() {
    let m = head_offset_mounting();
    // The procedure: turning and nodding close to the camera.
    let mut procedure = SimSession::new(Scenario::HeadOffset, W, H, 8).unwrap();
    let measured = measure(&mut procedure, FRAMES).expect("estimate");
    // The calibration: the usual swaying head at the lab's distance, same mounting.
    let frames = 30;
    let run = |offset: Pose| {
        let mut sim = SimSession::new(Scenario::Sway, W, H, 9).unwrap();
        sim.rig.head_mounting = m;
        let mut config = sim.rig.config.clone();
        config.center_eye_from_head_marker = offset;
        calibrate(&mut sim, &config, frames)
    };
    let nominal = procedure.rig.config.center_eye_from_head_marker;
    let truth = procedure.rig.center_eye_from_real_head_marker();
    let (p_nominal, y_nominal) = run(nominal);
    let (p_true, y_true) = run(truth);
    let (p_measured, y_measured) = run(measured.center_eye_from_head_marker);
    eprintln!(
        "head error / yaw error: nominal {p_nominal:.2} mm {y_nominal:.3}°, \
         true {p_true:.2} mm {y_true:.3}°, measured {p_measured:.2} mm {y_measured:.3}°"
    );
    // The mounting error matters ...
    assert!(
        p_nominal > 5.0 || y_nominal > 0.5,
        "{p_nominal} mm {y_nominal}°"
    );
    // ... and after the procedure it is gone, to well within the calibration's own noise.
    assert!(p_measured <= p_true + 0.5, "{p_measured} vs {p_true} mm");
    assert!(y_measured <= y_true + 0.05, "{y_measured} vs {y_true}°");
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "vrparity-head-offset-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_command_line_prints_the_mounting_and_fails_clearly() {
    let exe = env!("CARGO_BIN_EXE_vrparity");
    let dir = temp_dir("cli");
    let out = Command::new(exe)
        .args([
            "synth",
            "--scenario",
            "head-offset",
            "--latency-ms",
            "45",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(exe)
        .args(["head-offset", "--json"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sim = SimSession::new(Scenario::HeadOffset, W, H, 1).unwrap();
    let truth = sim.rig.center_eye_from_real_head_marker();
    let got: Pose = serde_json::from_value(v["center_eye_from_head_marker"].clone()).unwrap();
    let dp = (got.translation - truth.translation).norm() * 1e3;
    let da = got.angle_to(&truth).to_degrees();
    assert!(dp < 0.5 && da < 0.1, "{dp} mm {da}°: {v}");
    let latency = v["camera_latency_us"].as_i64().unwrap();
    assert!((latency - 45_000).abs() < 2_000, "{latency}");
    for key in [
        "camera_latency_std_error_us",
        "samples_used",
        "samples_rejected",
        "residual_rms_px",
        "residual_rms_mm",
    ] {
        assert!(v[key].is_number(), "{key} missing: {v}");
    }
    assert_eq!(
        v["center_eye_from_head_marker_std_error"]["position_mm"]
            .as_array()
            .unwrap()
            .len(),
        3
    );

    // Too few frames: a non-zero exit naming why.
    let short = temp_dir("cli-short");
    let out = Command::new(exe)
        .args([
            "synth",
            "--scenario",
            "head-offset",
            "--frames",
            "10",
            "--out",
        ])
        .arg(&short)
        .output()
        .unwrap();
    assert!(out.status.success());
    let out = Command::new(exe)
        .arg("head-offset")
        .arg(&short)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not enough frames with the head marker"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&short);
}
