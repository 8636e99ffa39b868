//! The accelerometer level check in the calibration (issue 6): the session
//! takes accelerometer readings, reports the table marker's tilt relative to
//! gravity in the quality report, and optionally levels the real branch with
//! gravity. Pose level (exact marker poses of a simulated rig) and rendered
//! (the `tilted-table` scenario through detection and replay).

use std::fs;
use vrparity::calibration::{CalibrationResult, CalibrationSession, SessionState};
use vrparity::camera::RecordedSession;
use vrparity::pipeline::{replay, ReplayOptions};
use vrparity::synth::rig::SimRig;
use vrparity::synth::session::{Scenario, SimSession, TILTED_TABLE_DEG};

const SAMPLES: usize = 20;

/// Calibrates the rig from exact marker poses; `accel` feeds the camera's
/// accelerometer (200 Hz, 0.02 m/s² noise) along.
fn calibrate(rig: &mut SimRig, level_with_gravity: bool, accel: bool) -> CalibrationResult {
    let mut config = rig.config.clone();
    config.sample_count = SAMPLES;
    config.level_with_gravity = level_with_gravity;
    let mut s = CalibrationSession::new(config);
    s.begin().unwrap();
    let mut last_accel = 0;
    for i in 0..SAMPLES {
        let f = rig.frame(i, 0);
        if accel {
            s.feed_accel(&rig.accel_samples(last_accel, f.timestamp_us))
                .unwrap();
            last_accel = f.timestamp_us + 1;
        }
        s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .unwrap();
        s.feed_observation(
            f.timestamp_us,
            f.camera_from_table_marker,
            f.camera_from_head_marker,
        )
        .unwrap();
    }
    assert_eq!(s.status().state, SessionState::Converged);
    *s.result().unwrap()
}

fn tilted(seed: u64, tilt_deg: f64) -> SimRig {
    let mut rig = SimRig::lab(seed);
    rig.set_table_tilt_deg(tilt_deg);
    rig
}

fn head_error_mm(rig: &SimRig, r: &CalibrationResult) -> f64 {
    rig.errors(&r.world_from_rig, 0.0).0 * 1e3
}

#[test]
fn the_level_check_reports_the_tilt_that_was_put_in() {
    for (seed, tilt_deg) in [(2, 0.0), (3, 0.3), (4, 1.5), (5, 3.0)] {
        let mut rig = tilted(seed, tilt_deg);
        let r = calibrate(&mut rig, false, true);
        let q = &r.quality;
        let angle = q.level_angle_deg.expect("checked");
        eprintln!(
            "tilt {tilt_deg}°: level check {angle:.4}° from {} readings, head error {:.2} mm",
            q.level_readings,
            head_error_mm(&rig, &r)
        );
        assert!((angle - tilt_deg).abs() < 0.05, "{angle} for {tilt_deg}");
        // Exact poses converge after 10 samples (1/3 s) at 200 Hz.
        assert!(q.level_readings >= 60, "{}", q.level_readings);
        assert_eq!(q.warnings.table_marker_tilted, tilt_deg > 0.5);
        assert!(!q.levelled_with_gravity);
        assert!(!q.warnings.levelling_not_applied);
    }
}

#[test]
fn without_readings_the_level_is_not_checked() {
    let r = calibrate(&mut tilted(6, 1.5), false, false);
    assert_eq!(r.quality.level_angle_deg, None);
    assert_eq!(r.quality.level_readings, 0);
    assert!(!r.quality.warnings.table_marker_tilted);
    assert!(!r.quality.warnings.levelling_not_applied);
    // Asked to level without readings: calibrated unlevelled, and said so.
    let levelled = calibrate(&mut tilted(6, 1.5), true, false);
    assert!(levelled.quality.warnings.levelling_not_applied);
    assert!(!levelled.quality.levelled_with_gravity);
    assert_eq!(levelled.world_from_rig, r.world_from_rig);
}

#[test]
fn levelling_with_gravity_removes_the_error_of_a_tilted_table_marker() {
    let seed = 7;
    let mut level_rig = SimRig::lab(seed);
    let untilted = calibrate(&mut level_rig, false, true);
    let untilted_mm = head_error_mm(&level_rig, &untilted);

    let mut rig = tilted(seed, 1.5);
    let plain = calibrate(&mut rig, false, true);
    let plain_mm = head_error_mm(&rig, &plain);
    let mut rig = tilted(seed, 1.5);
    let levelled = calibrate(&mut rig, true, true);
    let levelled_mm = head_error_mm(&rig, &levelled);
    eprintln!(
        "head error: untilted {untilted_mm:.3} mm; tilted 1.5°: {plain_mm:.2} mm unlevelled, \
         {levelled_mm:.3} mm levelled (level {:.3}°)",
        levelled.quality.level_angle_deg.unwrap()
    );
    assert!(untilted_mm < 0.1, "{untilted_mm}");
    assert!(
        plain_mm > 10.0,
        "a 1.5° tilt must cost tens of mm: {plain_mm}"
    );
    assert!(levelled_mm < 1.0, "{levelled_mm}");
    let q = &levelled.quality;
    assert!(q.levelled_with_gravity);
    // The report keeps the tilt as measured before levelling, and warns.
    assert!((q.level_angle_deg.unwrap() - 1.5).abs() < 0.05);
    assert!(q.warnings.table_marker_tilted);
    assert!(q.discarded_tilt_deg < 0.1, "{}", q.discarded_tilt_deg);
    assert!(plain.quality.discarded_tilt_deg > 1.0);
    // The floor stays level either way.
    assert!(rig.errors(&levelled.world_from_rig, 0.0).2 < 1e-6);
}

#[test]
fn an_accelerometer_bias_limits_the_levelling() {
    // A BMI055-like bias of 3 mg on one horizontal axis ≈ 0.17°.
    let mut rig = SimRig::lab(8);
    rig.accel.bias_m_s2 = nalgebra::Vector3::new(0.03, 0.0, 0.0);
    let r = calibrate(&mut rig, false, true);
    let angle = r.quality.level_angle_deg.unwrap();
    let expected = (0.03f64 / 9.80665).atan().to_degrees();
    assert!((angle - expected).abs() < 0.03, "{angle} vs {expected}");
}

#[test]
fn bad_readings_are_refused() {
    let mut s = CalibrationSession::new(Default::default());
    let bad = vrparity::calibration::AccelSample {
        timestamp_us: 5,
        camera_cv: nalgebra::Vector3::new(0.0, f64::NAN, 0.0),
    };
    let e = s.feed_accel(&[bad]).unwrap_err().to_string();
    assert!(e.contains("accelerometer reading at 5 µs"), "{e}");
}

/// The `tilted-table` scenario through rendering, detection and replay of the
/// recorded session with its `accel.csv`.
#[test]
fn the_tilted_table_scenario_replays_with_its_level_check() {
    let dir = std::env::temp_dir().join(format!("vrparity-level-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let frames = 30;
    let mut sim = SimSession::new(Scenario::TiltedTable, 1280, 720, 3).unwrap();
    sim.write(&dir, frames).unwrap();
    let session = RecordedSession::load(&dir).unwrap();
    assert!(session.accel.len() >= 190, "{}", session.accel.len());
    let run = |level_with_gravity| {
        let report = replay(
            &session,
            ReplayOptions {
                level_with_gravity,
                ..Default::default()
            },
            |_| {},
        )
        .unwrap();
        report.result.expect("calibrated")
    };
    let plain = run(false);
    let levelled = run(true);
    let (plain_mm, levelled_mm) = (
        sim.errors(&plain.world_from_rig).0 * 1e3,
        sim.errors(&levelled.world_from_rig).0 * 1e3,
    );
    let angle = plain.quality.level_angle_deg.unwrap();
    eprintln!(
        "tilted-table: level {angle:.3}° (put in {TILTED_TABLE_DEG}°), head error {plain_mm:.2} mm \
         unlevelled, {levelled_mm:.2} mm levelled"
    );
    assert!((angle - TILTED_TABLE_DEG).abs() < 0.1, "{angle}");
    assert!(plain.quality.warnings.table_marker_tilted);
    assert!(plain_mm > 10.0, "{plain_mm}");
    assert!(levelled_mm < 3.0, "{levelled_mm}");
    assert!(levelled.quality.levelled_with_gravity);
    // A session without accel.csv (an older recording) loads and is not checked.
    fs::remove_file(dir.join("accel.csv")).unwrap();
    let old = RecordedSession::load(&dir).unwrap();
    assert!(old.accel.is_empty());
    fs::remove_dir_all(dir).unwrap();
}
