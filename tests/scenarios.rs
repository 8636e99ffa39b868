//! The simulated-session scenarios: each writes a loadable session whose frames
//! and VR poses tell the scenario's story, and replays to a result.

use std::collections::BTreeSet;
use std::fs;
use std::path::PathBuf;
use vrparity::calibration::Rejection;
use vrparity::camera::RecordedSession;
use vrparity::geometry::{yaw_of, Pose};
use vrparity::pipeline::{replay, ReplayOptions};
use vrparity::synth::session::{
    Scenario, SimSession, DISTRACTOR_IDS, FAST_DURATION_S, FAST_START_S, LATENCY_SCENARIO_US,
    STEP_DURATION_S, STEP_START_S, VR_INTERVAL_US,
};
use vrparity::vision::FrameProcessor;

const W: u32 = 1280;
const H: u32 = 720;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-scenario-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    dir
}

fn write(scenario: Scenario, frames: usize, seed: u64) -> (PathBuf, SimSession, RecordedSession) {
    let dir = temp_dir(&format!("{}-{frames}-{seed}", scenario.name()));
    let mut sim = SimSession::new(scenario, W, H, seed).unwrap();
    sim.write(&dir, frames).unwrap();
    let session = RecordedSession::load(&dir).unwrap();
    (dir, sim, session)
}

/// Replays on every frame: these tests follow the whole session (gating,
/// occlusion), which a calibration converged after its first 10 samples
/// would not reach.
fn every_frame(frames: usize) -> ReplayOptions {
    ReplayOptions {
        min_samples: Some(frames),
        ..ReplayOptions::default()
    }
}

fn processor(sim: &SimSession) -> FrameProcessor {
    let c = &sim.rig.config;
    FrameProcessor::new(
        sim.dictionary,
        sim.scene.intrinsics,
        c.table_marker,
        c.head_marker,
    )
    .unwrap()
}

/// The true `camera_from_head_marker` at capture time `t` (s).
fn camera_from_head_true(sim: &SimSession, t: f64) -> Pose {
    sim.rig.world_from_camera.inverse() * sim.world_from_head_marker(t)
}

#[test]
fn names_round_trip_and_unknown_names_list_the_choices() {
    for s in Scenario::ALL {
        assert_eq!(s.name().parse::<Scenario>().unwrap(), s);
        assert!(s.default_frames() >= 30);
    }
    let err = "walk".parse::<Scenario>().unwrap_err();
    assert!(err.contains("'walk'"), "{err}");
    for s in Scenario::ALL {
        assert!(err.contains(s.name()), "{err} lacks {}", s.name());
    }
}

#[test]
fn every_scenario_writes_a_consistent_session() {
    let frames = 6;
    for scenario in Scenario::ALL {
        let (dir, sim, session) = write(scenario, frames, 11);
        let name = scenario.name();
        assert_eq!(session.frames.len(), frames, "{name}");
        let interval = sim.rig.frame_interval_us;
        for (i, f) in session.frames.iter().enumerate() {
            assert_eq!(
                f.timestamp_us,
                i as i64 * interval + sim.latency_us,
                "{name} frame {i}"
            );
        }
        // VR poses at 90 Hz from 0 until past the last frame, so every frame can be interpolated.
        let last_frame = session.frames.last().unwrap().timestamp_us;
        let vr = &session.vr_poses;
        assert_eq!(vr[0].timestamp_us, 0, "{name}");
        assert!(vr.last().unwrap().timestamp_us > last_frame, "{name}");
        assert_eq!(
            vr.len() as i64,
            (frames as i64 * interval + sim.latency_us + VR_INTERVAL_US) / VR_INTERVAL_US + 1,
            "{name}"
        );
        for (k, p) in vr.iter().enumerate() {
            assert_eq!(p.timestamp_us, k as i64 * VR_INTERVAL_US, "{name}");
            // The recorded head pose is the rig's, at the VR pose's own time.
            let expected = sim.rig.rig_from_center_eye(p.timestamp_us as f64 * 1e-6);
            assert!(
                (p.rig_from_center_eye.translation - expected.translation).norm() < 1e-5,
                "{name} VR pose {k}"
            );
            assert_eq!(p.world_from_rig, sim.rig.world_from_rig_current);
        }
        let image = session.load_frame(frames - 1).unwrap();
        assert_eq!((image.width, image.height), (W, H), "{name}");
        assert_eq!(session.info.camera, sim.scene.intrinsics);
        fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn replay_of_the_scenarios_gives_a_finite_result() {
    for (scenario, frames) in [
        (Scenario::Still, 20),
        (Scenario::Sway, 20),
        (Scenario::Pitched, 20),
        (Scenario::Step, Scenario::Step.default_frames()),
        (Scenario::Occluded, 21),
        (Scenario::Distractors, 20),
    ] {
        let (dir, sim, session) = write(scenario, frames, 3);
        let report = replay(&session, every_frame(frames), |_| {}).unwrap();
        let name = scenario.name();
        let r = report
            .result
            .unwrap_or_else(|| panic!("{name}: {:?}", report.failure));
        assert!(r.world_from_rig.is_finite(), "{name}");
        assert!(
            r.quality.samples_used >= frames / 2,
            "{name}: {:?}",
            r.quality
        );
        let (head, yaw, tilt) = sim.errors(&r.world_from_rig);
        assert!(head < 0.01, "{name}: head error {} mm", head * 1e3);
        assert!(
            yaw.to_degrees() < 1.0,
            "{name}: yaw error {}°",
            yaw.to_degrees()
        );
        assert!(tilt < 1e-6, "{name}: floor tilt {tilt}°");
        fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn step_moves_the_head_towards_the_camera() {
    let frames = Scenario::Step.default_frames();
    let (dir, sim, session) = write(Scenario::Step, frames, 4);
    // The session covers the whole step, with still parts around it.
    let end_s = frames as f64 * sim.rig.frame_interval_us as f64 * 1e-6;
    assert!(end_s > STEP_START_S + STEP_DURATION_S);
    // In the VR poses (rig frame → world through the true rig).
    let world_head = |p: &Pose| (sim.rig.world_from_rig_true * *p).translation;
    let first = world_head(&session.vr_poses[0].rig_from_center_eye);
    let last = world_head(&session.vr_poses.last().unwrap().rig_from_center_eye);
    let moved = last - first;
    let towards_camera = -sim.rig.camera_axis();
    let towards_camera =
        nalgebra::Vector3::new(towards_camera.x, 0.0, towards_camera.z).normalize();
    assert!(moved.norm() >= 0.25, "head moved {} m", moved.norm());
    assert!(
        moved.dot(&towards_camera) > 0.99 * moved.norm(),
        "step {moved:?} is not towards the camera"
    );
    // Smooth: no frame-to-frame jump faster than a brisk step (1 m/s).
    for w in session.vr_poses.windows(2) {
        let d =
            (w[1].rig_from_center_eye.translation - w[0].rig_from_center_eye.translation).norm();
        assert!(
            d / (VR_INTERVAL_US as f64 * 1e-6) < 1.0,
            "speed {d} m per VR interval"
        );
    }
    // And in the frames: the detected head marker comes ≥ 0.25 m closer to the camera.
    let mut p = processor(&sim);
    let mut distance = |i: usize| {
        let obs = p.process(&session.load_frame(i).unwrap()).unwrap();
        obs.head
            .expect("head marker seen")
            .camera_from_marker
            .translation
            .norm()
    };
    let approach = distance(0) - distance(frames - 1);
    assert!(approach >= 0.25, "detected approach {approach} m");
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn fast_scenario_is_fast_in_the_middle_and_still_around_it() {
    let sim = SimSession::new(Scenario::Fast, W, H, 5).unwrap();
    let dt = 1e-3;
    let (mut peak_rate, mut peak_speed, mut still_rate, mut still_speed) =
        (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let end_s = Scenario::Fast.default_frames() as f64 / 30.0;
    assert!(end_s > FAST_START_S + FAST_DURATION_S + 0.5);
    let mut t = 0.0;
    while t < end_s {
        let a = sim.rig.rig_from_center_eye(t);
        let b = sim.rig.rig_from_center_eye(t + dt);
        let rate = (a.rotation.inverse() * b.rotation).angle().to_degrees() / dt;
        let speed = (b.translation - a.translation).norm() / dt;
        if t > FAST_START_S && t < FAST_START_S + FAST_DURATION_S {
            peak_rate = peak_rate.max(rate);
            peak_speed = peak_speed.max(speed);
        } else {
            still_rate = still_rate.max(rate);
            still_speed = still_speed.max(speed);
        }
        t += dt;
    }
    assert!(
        (100.0..250.0).contains(&peak_rate),
        "peak turn rate {peak_rate}°/s"
    );
    assert!(
        (0.7..1.5).contains(&peak_speed),
        "peak speed {peak_speed} m/s"
    );
    assert!(still_rate < 5.0, "still parts turn at {still_rate}°/s");
    assert!(still_speed < 0.05, "still parts move at {still_speed} m/s");
    // The turn is about the vertical: the head's yaw swings by tens of degrees.
    let rest = sim.rig.rig_from_center_eye(0.0).rotation;
    let yaw_at =
        |t: f64| yaw_of(&(rest.inverse() * sim.rig.rig_from_center_eye(t).rotation)).unwrap();
    let steps = (FAST_DURATION_S / dt) as usize;
    let swing = (0..steps)
        .map(|k| yaw_at(FAST_START_S + k as f64 * dt).abs())
        .fold(0.0f64, f64::max)
        .to_degrees();
    assert!(swing > 10.0, "yaw swing {swing}°");
}

#[test]
fn occluded_frames_see_no_head_marker() {
    let frames = 21;
    let (dir, sim, session) = write(Scenario::Occluded, frames, 6);
    let occluded: Vec<usize> = (0..frames).filter(|&i| sim.is_occluded(i)).collect();
    assert_eq!(occluded.len(), frames / 3);
    let mut p = processor(&sim);
    let mut seen_when_free = 0;
    for i in 0..frames {
        let obs = p.process(&session.load_frame(i).unwrap()).unwrap();
        if sim.is_occluded(i) {
            assert_eq!(
                obs.sample_poses().unwrap_err(),
                Rejection::HeadMarkerNotSeen,
                "frame {i}"
            );
            assert!(
                obs.table.is_some(),
                "frame {i}: the table marker stays visible"
            );
        } else if obs.head.is_some() {
            seen_when_free += 1;
        }
    }
    assert!(
        seen_when_free * 10 >= (frames - occluded.len()) * 8,
        "head seen in {seen_when_free} free frames"
    );
    let report = replay(&session, every_frame(frames), |_| {}).unwrap();
    assert_eq!(report.frames.frames, frames);
    assert_eq!(
        report.status.rejected.head_marker_not_seen as usize,
        frames - seen_when_free,
        "{:?}",
        report.frames
    );
    assert!(report.status.rejected.head_marker_not_seen as usize >= occluded.len());
    fs::remove_dir_all(dir).unwrap();
}

/// A session of issue 12's hard kind: blur σ 1.3 px and noise σ 5 blur the
/// 8 cm head marker's 3.6 px cells past what OpenCV's whole-frame search
/// decodes every frame; the tracker keeps it (AprilTag 3 in its region).
fn hard(scenario: Scenario, frames: usize, seed: u64) -> (PathBuf, SimSession, RecordedSession) {
    let dir = temp_dir(&format!("{}-hard-{frames}-{seed}", scenario.name()));
    let mut sim = SimSession::new(scenario, W, H, seed).unwrap();
    sim.scene.blur_sigma_px = 1.3;
    sim.scene.noise_sigma = 5.0;
    sim.write(&dir, frames).unwrap();
    let session = RecordedSession::load(&dir).unwrap();
    (dir, sim, session)
}

/// Runs every frame of `session` through the streaming processor and checks
/// the head marker's pose against the truth wherever it is found. Returns
/// the visible frames it was missed in and how many quads AprilTag 3 alone
/// proposed.
fn head_marker_in_visible_frames(sim: &SimSession, session: &RecordedSession) -> (Vec<usize>, u64) {
    let mut p = processor(sim);
    let mut missed = Vec::new();
    for (i, entry) in session.frames.iter().enumerate() {
        p.begin_frame(entry.timestamp_us);
        let obs = p.process(&session.load_frame(i).unwrap()).unwrap();
        assert!(obs.table.is_some(), "frame {i}: table marker");
        if sim.is_occluded(i) {
            assert!(obs.head.is_none(), "frame {i} is occluded");
            continue;
        }
        let Some(head) = obs.head else {
            missed.push(i);
            continue;
        };
        // Never wrong corners: within 5 mm of the truth (the depth scatter of
        // this small marker at this noise is about 1–2 mm).
        let truth = camera_from_head_true(sim, entry.timestamp_us as f64 * 1e-6);
        let off = (head.camera_from_marker.translation - truth.translation).norm();
        assert!(
            off < 0.005,
            "frame {i}: head marker {:.1} mm off",
            off * 1e3
        );
    }
    (missed, p.detector_mut().search_counts().found_by_apriltag)
}

/// A hand passing over the blurred head marker for a frame must not lose it
/// for the half second until the next small-marker pass (on the second
/// renderer 7 and 14 of 20 visible frames were found before; here frame 6).
#[test]
fn a_blurred_head_marker_is_found_again_right_after_an_occlusion() {
    let frames = 21;
    let (dir, sim, session) = hard(Scenario::Occluded, frames, 2);
    let (missed, by_apriltag) = head_marker_in_visible_frames(&sim, &session);
    assert!(
        missed.is_empty(),
        "head marker missed in visible frames {missed:?}"
    );
    assert!(
        by_apriltag > 0,
        "AprilTag 3 found none: the case is not exercised"
    );
    let visible = (0..frames).filter(|&i| !sim.is_occluded(i)).count();
    let report = replay(&session, every_frame(frames), |_| {}).unwrap();
    assert_eq!(
        report.frames.usable, visible,
        "{:?}",
        report.status.rejected
    );
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn distractors_are_detected_but_not_confused() {
    let frames = 10;
    let (dir, sim, session) = write(Scenario::Distractors, frames, 7);
    let c = &sim.rig.config;
    let mut p = processor(&sim);
    let mut ids_seen = BTreeSet::new();
    let interval_s = sim.rig.frame_interval_us as f64 * 1e-6;
    for i in 0..frames {
        let obs = p.process(&session.load_frame(i).unwrap()).unwrap();
        let head_ids = obs
            .markers
            .iter()
            .filter(|m| m.detection.id == c.head_marker.id)
            .count();
        assert!(
            head_ids <= 1,
            "frame {i}: the foreign marker was read as the head marker"
        );
        assert_ne!(
            obs.sample_poses().err(),
            Some(Rejection::DuplicateId),
            "frame {i}"
        );
        for m in &obs.markers {
            ids_seen.insert(m.detection.id);
        }
        let table = obs.table.expect("table marker seen");
        let table_true = sim.rig.camera_from_table_marker_true();
        assert!(
            (table.camera_from_marker.translation - table_true.translation).norm() < 0.01,
            "frame {i}: table pose off"
        );
        if let Some(head) = obs.head {
            let truth = camera_from_head_true(&sim, i as f64 * interval_s);
            assert!(
                (head.camera_from_marker.translation - truth.translation).norm() < 0.02,
                "frame {i}: head pose off"
            );
        }
    }
    let mut expected: BTreeSet<i32> = DISTRACTOR_IDS.into_iter().collect();
    expected.insert(c.table_marker.id);
    expected.insert(c.head_marker.id);
    assert_eq!(ids_seen, expected, "ids decoded over the session");
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn latency_frames_are_stamped_80_ms_after_capture() {
    let frames = 24;
    let (dir, sim, session) = write(Scenario::Latency, frames, 8);
    assert_eq!(sim.latency_us, LATENCY_SCENARIO_US);
    let interval = sim.rig.frame_interval_us;
    let mut p = processor(&sim);
    // The detected head marker is where the head was at capture time, not at the stamp.
    let (mut err_capture, mut err_stamp, mut n) = (0.0, 0.0, 0);
    for (i, f) in session.frames.iter().enumerate() {
        let captured_us = i as i64 * interval;
        assert_eq!(f.timestamp_us - captured_us, LATENCY_SCENARIO_US);
        let obs = p.process(&session.load_frame(i).unwrap()).unwrap();
        let Some(head) = obs.head else { continue };
        let at = |us: i64| {
            (head.camera_from_marker.translation
                - camera_from_head_true(&sim, us as f64 * 1e-6).translation)
                .norm_squared()
        };
        err_capture += at(captured_us);
        err_stamp += at(f.timestamp_us);
        n += 1;
    }
    assert!(n >= frames * 3 / 4, "head seen in {n} frames");
    let (rms_capture, rms_stamp) = (
        (err_capture / n as f64).sqrt(),
        (err_stamp / n as f64).sqrt(),
    );
    assert!(
        rms_capture * 1.5 < rms_stamp,
        "head error {:.2} mm at capture vs {:.2} mm at the stamp",
        rms_capture * 1e3,
        rms_stamp * 1e3
    );
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn fast_motion_is_gated_and_the_still_parts_calibrate() {
    let frames = Scenario::Fast.default_frames();
    let (dir, sim, session) = write(Scenario::Fast, frames, 5);
    let report = replay(&session, every_frame(frames), |_| {}).unwrap();
    let moving = report.status.rejected.head_moving;
    // About a third of the session is fast; the gate must catch a good part of it.
    assert!(
        moving >= 10,
        "only {moving} frames gated as moving: {:?}",
        report.status.rejected
    );
    let r = report.result.expect("the still parts calibrate");
    let (head, yaw, _) = sim.errors(&r.world_from_rig);
    assert!(head < 0.01, "head error {} mm", head * 1e3);
    assert!(yaw.to_degrees() < 1.0, "yaw error {}°", yaw.to_degrees());
    fs::remove_dir_all(dir).unwrap();
}
