//! The drift watch (issue 17): rendered sessions end to end (render → detect
//! → calibrate on the first 45 frames → watch), and pose-level streams from
//! the error model (corner noise through the plugin's pose estimator): 27
//! sessions each in CI, the figures of docs/accuracy.md over 270 sessions and
//! six hours of stream in the ignored measurement.

use vrparity::calibration::{DriftKind, WatchSettings};
use vrparity::camera::RecordedSession;
use vrparity::pipeline::watch_recorded;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::synth::watch::{jump_information, run_stream, HeadPose, StreamSpec};

const FRAME_US: i64 = 33_333;

fn rendered(scenario: Scenario, seed: u64) -> vrparity::pipeline::WatchReport {
    let dir = std::env::temp_dir().join(format!(
        "vrparity-watch-{}-{}-{}",
        scenario.name(),
        seed,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let mut sim = SimSession::new(scenario, 1280, 720, seed).unwrap();
    sim.set_event_frame(75);
    sim.write(&dir, 150).unwrap();
    let session = RecordedSession::load(&dir).unwrap();
    let report =
        watch_recorded(&session, 45, Default::default(), WatchSettings::default()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    report
}

#[test]
fn a_rendered_recenter_is_flagged_after_it_happens_within_10_frames_and_measured() {
    let r = rendered(Scenario::Recenter, 3);
    let first = r.first_drift_us.expect("the recenter is flagged");
    assert!(
        (75 * FRAME_US..=85 * FRAME_US).contains(&first),
        "flagged at {first} µs"
    );
    let d = r.detections[0];
    assert_eq!(d.kind, DriftKind::TrackingJump, "{d:?}");
    assert!(d.recalibrate);
    assert!((d.offset_norm_mm - 36.0).abs() < 8.0, "{d:?}");
    assert!((d.rotation_offset_deg - 2.0).abs() < 1.0, "{d:?}");
    assert_eq!(r.detections.len(), 1, "one event, one detection");
}

#[test]
fn a_rendered_control_session_raises_no_alarm() {
    let r = rendered(Scenario::Sway, 3);
    assert_eq!(r.first_drift_us, None, "{:?}", r.detections);
    assert!(r.status.frames_tested >= 100, "{:?}", r.status);
}

#[test]
fn a_rendered_camera_bump_and_a_moved_table_are_told_apart() {
    let bump = rendered(Scenario::CameraBump, 4);
    assert_eq!(bump.detections.len(), 1, "{:?}", bump.detections);
    let d = bump.detections[0];
    assert_eq!(d.kind, DriftKind::CameraMoved, "{d:?}");
    assert!(!d.recalibrate);
    assert!(d.timestamp_us >= 75 * FRAME_US && d.timestamp_us <= 85 * FRAME_US);

    let table = rendered(Scenario::TableMoved, 4);
    let d = table
        .detections
        .first()
        .copied()
        .expect("the moved table is flagged");
    assert_eq!(d.kind, DriftKind::TableMoved, "{d:?}");
    assert!(d.recalibrate);
    // The table went 2 cm: so did the real head relative to the world.
    assert!((d.offset_norm_mm - 20.0).abs() < 8.0, "{d:?}");
}

/// Pose-level sessions over heads, resolutions and corner noise.
fn specs(n: u64) -> impl Iterator<Item = StreamSpec> {
    (0..n).map(|k| {
        let (width, height) = [(640, 480), (1280, 720), (1920, 1080)][(k % 3) as usize];
        StreamSpec {
            width,
            height,
            corner_sigma_px: [0.05, 0.1, 0.2][((k / 3) % 3) as usize],
            head: [HeadPose::Still, HeadPose::Sway, HeadPose::Pitched][((k / 9) % 3) as usize],
            ..StreamSpec::new(100 + k)
        }
    })
}

/// What the pose-level streams meet (docs/accuracy.md): no alarm before the
/// jump, and a 3.6 cm / 2° recenter and a 2 cm / 1° jump flagged within 10
/// frames at every resolution, head pose and corner noise of the 27 streams.
#[test]
fn pose_level_jumps_are_never_flagged_early_and_flagged_fast() {
    let mut late = Vec::new();
    for spec in specs(27) {
        for (length, yaw) in [(0.02, 1.0), (0.036, 2.0)] {
            let spec = spec.with_random_jump(75, length, yaw);
            let out = run_stream(&spec, WatchSettings::default()).unwrap();
            if let Some((i, d)) = out.detections.first() {
                assert!(*i >= 75, "{spec:?}: flagged before the jump: {d:?}");
                assert_eq!(d.kind, DriftKind::TrackingJump, "{spec:?}: {d:?}");
            }
            let fast = out.detections.first().is_some_and(|(i, _)| *i < 85);
            if !fast {
                late.push(spec);
            }
        }
    }
    assert!(late.is_empty(), "late or missed: {late:?}");
}

/// A bad detection (the head marker's pose 15 cm off in depth and turned
/// 30°, every 97th frame) adds no alarm: the same streams (the same noise)
/// with and without them raise the same detections — none.
#[test]
fn single_bad_detections_add_no_alarm_in_pose_level_streams() {
    let mut alarms_without = 0;
    for spec in specs(27) {
        let clean = StreamSpec {
            frames: 1000,
            ..spec
        };
        let bad = StreamSpec {
            outlier_every: Some(97),
            ..clean
        };
        let a = run_stream(&clean, WatchSettings::default()).unwrap();
        let b = run_stream(&bad, WatchSettings::default()).unwrap();
        assert!(b.frames.len() > 900, "{bad:?}");
        let frames = |o: &vrparity::synth::watch::StreamOutcome| {
            o.detections.iter().map(|d| d.0).collect::<Vec<_>>()
        };
        assert_eq!(frames(&b), frames(&a), "{bad:?}");
        alarms_without += a.detections.len();
    }
    // The clean streams' own false alarms (2 in 27 before session 14's fixes).
    assert_eq!(
        alarms_without, 0,
        "false alarms in 27 clean streams of 1000 frames"
    );
}

/// The angle (degrees, 0–90) between a stream's jump (as the residual sees it,
/// in the camera frame) and the camera's line of sight to the head marker.
fn jump_angle_to_line_of_sight_deg(spec: &StreamSpec) -> f64 {
    let rig = vrparity::synth::rig::SimRig::lab(spec.seed);
    let camera_from_world =
        rig.camera_from_table_marker_true() * rig.config.world_from_table_marker.inverse();
    let jump = camera_from_world.rotation * (rig.world_from_rig_true.rotation * spec.jump_m);
    let t = 75.0 * rig.frame_interval_us as f64 * 1e-6;
    let sight = rig.camera_from_head_marker_true(t).translation;
    (jump.normalize().dot(&sight.normalize()).abs().min(1.0))
        .acos()
        .to_degrees()
}

/// The figures of docs/accuracy.md (issue 17), a measurement, not a test:
/// `cargo test --release --test watch -- --ignored --nocapture measure_watch_figures`
/// (WATCH_SESSIONS sessions per figure, default 270; WATCH_STREAMS false-alarm streams, default 12
/// (still and swaying in turn, resolutions and noises in turn); WATCH_MINUTES of stream per false-alarm session, default 10;
/// WATCH_A_ONLY=1 for the comparison without the B rule).
#[test]
#[ignore]
fn measure_watch_figures() {
    let n: u64 = std::env::var("WATCH_SESSIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(270);
    let minutes: usize = std::env::var("WATCH_MINUTES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    // What no test can beat (Neyman–Pearson, see `jump_information`): told
    // the jump's direction and start, a one-sided test at the watch's
    // false-alarm rate per frame flags it within 10 frames in 99 % of
    // sessions only if the 10 frames' noncentrality reaches this.
    let alpha = WatchSettings::default().test.false_alarm_per_frame;
    let reachable = {
        use vrparity::calibration::uncertainty::normal_quantile;
        (normal_quantile(1.0 - alpha) + normal_quantile(0.99)).powi(2)
    };
    for (label, length, yaw) in [("2 cm / 1°", 0.02, 1.0), ("3.6 cm / 2°", 0.036, 2.0)] {
        let mut delays = Vec::new();
        // Sessions whose jump any test could flag within 10 frames in 99 %
        // of cases, and of those how many the watch did: with the baseline
        // exact, and with it learnt from 45 frames under the watch's floor.
        let (mut possible, mut possible_fast) = (0, 0);
        let (mut floored, mut floored_fast) = (0, 0);
        let mut beyond = Vec::new();
        let (mut early, mut missed) = (0, 0);
        let mut by_res = std::collections::BTreeMap::<u32, (usize, usize)>::new();
        // By the jump's angle to the camera's line of sight to the head (degrees,
        // bins of 15°): the depth is what the small marker measures worst.
        let mut by_angle = std::collections::BTreeMap::<(u32, u32), (usize, usize)>::new();
        // By corner noise (σ in thousandths of a pixel) and height.
        let mut by_noise = std::collections::BTreeMap::<(u32, u32), (usize, usize)>::new();
        for spec in specs(n) {
            let spec = spec.with_random_jump(75, length, yaw);
            let out = run_stream(&spec, exp_settings()).unwrap();
            let fast = matches!(out.detections.first(), Some((i, _)) if (75..85).contains(i));
            let info =
                jump_information(&spec, 10, &exp_settings()).expect("the jump's information");
            if info.noncentrality >= reachable {
                possible += 1;
                possible_fast += usize::from(fast);
            } else {
                beyond.push((info.noncentrality.round() as u32, fast));
            }
            if info.with_floor >= reachable {
                floored += 1;
                floored_fast += usize::from(fast);
            }
            if !fast {
                println!(
                    "  not within 10 frames: {}x{} σ {} {:?} seed {}: noncentrality {:.0}, with the floor {:.0}",
                    spec.width, spec.height, spec.corner_sigma_px, spec.head, spec.seed,
                    info.noncentrality, info.with_floor
                );
            }
            let e = by_res.entry(spec.height).or_default();
            e.1 += 1;
            let a = by_angle
                .entry((
                    spec.height,
                    (jump_angle_to_line_of_sight_deg(&spec) / 15.0) as u32 * 15,
                ))
                .or_default();
            a.0 += usize::from(fast);
            a.1 += 1;
            let noise = by_noise
                .entry(((spec.corner_sigma_px * 1000.0).round() as u32, spec.height))
                .or_default();
            noise.0 += usize::from(fast);
            noise.1 += 1;
            match out.detections.first() {
                Some((i, _)) if *i < 75 => early += 1,
                Some((i, _)) => {
                    delays.push(i - 75);
                    if i - 75 < 10 {
                        e.0 += 1;
                    }
                }
                None => missed += 1,
            }
        }
        println!("jump {label}: within 10 frames by (height, angle to the line of sight from °): {by_angle:?}");
        println!("jump {label}: within 10 frames by (corner σ in 0.001 px, height): {by_noise:?}");
        println!(
            "jump {label}: {possible} sessions where a test told the jump could flag it within 10 frames in 99 % (noncentrality of the 10 frames >= {reachable:.1}): flagged {possible_fast}; beyond (noncentrality, flagged anyway): {beyond:?}; with the watch's floor under a 45-frame baseline: {floored} sessions reachable, flagged {floored_fast}"
        );
        delays.sort();
        let within = delays.iter().filter(|&&d| d < 10).count();
        println!(
            "jump {label}: {n} sessions, flagged within 10 frames {within} ({:.1} %), median delay {} frames, early (false alarm before the jump) {early}, missed in 75 frames {missed}; within 10 by height: {by_res:?}",
            100.0 * within as f64 / n as f64,
            delays.get(delays.len() / 2).copied().unwrap_or(0),
        );
    }
    let frames = minutes * 60 * 30;
    let mut alarms = 0;
    let streams: u64 = std::env::var("WATCH_STREAMS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    for (k, spec) in specs(streams).enumerate() {
        let head = if k % 2 == 0 {
            HeadPose::Still
        } else {
            HeadPose::Sway
        };
        let spec = StreamSpec {
            frames,
            head,
            ..spec
        };
        let out = run_stream(&spec, exp_settings()).unwrap();
        alarms += out.detections.len();
        println!(
            "false-alarm stream {k}: {}x{} σ {} px {:?}: {} alarms over {frames} frames",
            spec.width,
            spec.height,
            spec.corner_sigma_px,
            spec.head,
            out.detections.len()
        );
        for (i, d) in &out.detections {
            println!(
                "  frame {i}: {:?} {:.1} mm {:.2}° χ² {:.1} > {:.1}",
                d.kind, d.offset_norm_mm, d.rotation_offset_deg, d.statistic, d.threshold
            );
        }
    }
    println!("false alarms: {alarms} in {streams} streams of {minutes} min (still and swaying)");
}

/// The watch's settings for the measurement: the defaults, or with
/// `WATCH_A_ONLY=1` tracking jumps flagged by stream A alone (as before the
/// B rule of issue 17's measurements, for comparison).
fn exp_settings() -> WatchSettings {
    WatchSettings {
        tracking_jump_from_reference: std::env::var("WATCH_A_ONLY").is_err(),
        ..WatchSettings::default()
    }
}
