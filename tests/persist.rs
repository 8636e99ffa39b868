//! Saving and loading a calibration.

use std::fs;
use vrparity::calibration::{CalibrationSession, SavedCalibration, SessionState};
use vrparity::synth::rig::SimRig;

fn calibrated() -> CalibrationSession {
    let mut rig = SimRig::lab(4);
    rig.config.sample_count = 12;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    for i in 0..12 {
        let f = rig.frame(i, 0);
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
    s
}

#[test]
fn save_load_round_trip() {
    let dir = std::env::temp_dir().join(format!("vrparity-persist-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calibration.json");
    let s = calibrated();
    s.to_saved().save(&path).unwrap();
    // Nothing temporary left beside it.
    let names: Vec<_> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    let loaded = SavedCalibration::load(&path).unwrap();
    assert_eq!(loaded.result, s.result().copied(), "bit-identical result");
    assert_eq!(&loaded.config, s.config());
    assert!(loaded.saved_at_unix_s > 1_600_000_000);
    let mut fresh = CalibrationSession::new(Default::default());
    fresh.apply_saved(&loaded).unwrap();
    assert_eq!(fresh.result(), s.result());
    assert_eq!(fresh.status().state, SessionState::Converged);
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn corrupt_truncated_or_foreign_files_leave_the_state_untouched() {
    let dir = std::env::temp_dir().join(format!("vrparity-persist-bad-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let good = calibrated();
    let json = good.to_saved().to_json();
    let cases = [
        ("truncated", json[..json.len() / 2].to_string(), "line"),
        (
            "foreign",
            r#"{"format":"something-else","version":1}"#.to_string(),
            "something-else",
        ),
        (
            "not json",
            "hello".to_string(),
            "not a vrparity calibration file",
        ),
        (
            "newer",
            json.replace("\"version\": 1", "\"version\": 9"),
            "version 9",
        ),
        (
            "bad config",
            json.replace("\"size_m\": 0.15", "\"size_m\": -1.0"),
            "table_marker.size_m",
        ),
        (
            "NaN",
            json.replace("\"sample_count\": 12", "\"sample_count\": NaN"),
            "line",
        ),
    ];
    for (name, text, expected) in cases {
        let path = dir.join(format!("{}.json", name.replace(' ', "_")));
        fs::write(&path, &text).unwrap();
        let mut session = calibrated();
        let before = (session.config().clone(), session.result().copied());
        let err = SavedCalibration::load(&path)
            .and_then(|saved| session.apply_saved(&saved).map_err(|e| e.to_string()))
            .unwrap_err();
        assert!(
            err.contains(expected),
            "{name}: '{err}' should mention '{expected}'"
        );
        assert!(
            err.contains(&path.display().to_string()) || name == "bad config",
            "{name}: {err}"
        );
        assert_eq!(
            (session.config().clone(), session.result().copied()),
            before,
            "{name}"
        );
    }
    // A calibration in progress refuses a load, and keeps going.
    let mut busy = calibrated();
    busy.begin().unwrap();
    let saved = good.to_saved();
    assert!(busy.apply_saved(&saved).is_err());
    assert_eq!(busy.status().state, SessionState::Collecting);
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn level_fields_round_trip_and_files_without_them_still_load() {
    let dir = std::env::temp_dir().join(format!("vrparity-persist-level-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calibration.json");
    // A calibration with the accelerometer level check and levelling on.
    let mut rig = SimRig::lab(4);
    rig.set_table_tilt_deg(1.0);
    rig.config.sample_count = 12;
    rig.config.level_with_gravity = true;
    let mut s = CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    for i in 0..12 {
        let f = rig.frame(i, 0);
        s.feed_accel(&rig.accel_samples(f.timestamp_us - 33_000, f.timestamp_us))
            .unwrap();
        s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .unwrap();
        s.feed_observation(
            f.timestamp_us,
            f.camera_from_table_marker,
            f.camera_from_head_marker,
        )
        .unwrap();
    }
    let q = s.result().unwrap().quality;
    assert!(q.level_angle_deg.is_some() && q.levelled_with_gravity);
    assert!(q.warnings.table_marker_tilted);
    s.to_saved().save(&path).unwrap();
    let loaded = SavedCalibration::load(&path).unwrap();
    assert_eq!(loaded.result, s.result().copied(), "bit-identical result");
    assert!(loaded.config.level_with_gravity);

    // A file written before the level check existed: no level fields anywhere.
    let mut json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    json["config"]
        .as_object_mut()
        .unwrap()
        .remove("level_with_gravity");
    let quality = json["result"]["quality"].as_object_mut().unwrap();
    for key in ["level_angle_deg", "level_readings", "levelled_with_gravity"] {
        assert!(quality.remove(key).is_some(), "{key}");
    }
    let warnings = quality["warnings"].as_object_mut().unwrap();
    for key in ["table_marker_tilted", "levelling_not_applied"] {
        assert!(warnings.remove(key).is_some(), "{key}");
    }
    fs::write(&path, json.to_string()).unwrap();
    let old = SavedCalibration::load(&path).unwrap();
    let q = old.result.unwrap().quality;
    assert_eq!(q.level_angle_deg, None, "not checked, never a fake 0");
    assert_eq!(q.level_readings, 0);
    assert!(!q.levelled_with_gravity && !q.warnings.table_marker_tilted);
    assert!(!old.config.level_with_gravity);
    fs::remove_dir_all(dir).unwrap();
}
