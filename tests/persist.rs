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

/// The file's text as written before saved calibrations had a checksum.
fn without_checksum(json: &str) -> String {
    let mut value: serde_json::Value = serde_json::from_str(json).unwrap();
    assert!(value.as_object_mut().unwrap().remove("checksum").is_some());
    serde_json::to_string_pretty(&value).unwrap()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-persist-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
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
    // Edited by hand below: as a file from before the checksum (which would
    // otherwise refuse every edit first, see `one_byte_corruptions_never_load_a_different_calibration`).
    let json = without_checksum(&good.to_saved().to_json());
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
    json.as_object_mut().unwrap().remove("checksum");
    fs::write(&path, json.to_string()).unwrap();
    let old = SavedCalibration::load(&path).unwrap();
    let q = old.result.unwrap().quality;
    assert_eq!(q.level_angle_deg, None, "not checked, never a fake 0");
    assert_eq!(q.level_readings, 0);
    assert!(!q.levelled_with_gravity && !q.warnings.table_marker_tilted);
    assert!(!old.config.level_with_gravity);
    fs::remove_dir_all(dir).unwrap();
}

/// Issue 16, finding 9: of 1,000 random one-byte corruptions, 107 loaded a
/// different calibration with OK before the checksum. Now each one either is
/// refused or loads exactly the saved calibration (a changed space or
/// newline changes no value).
#[test]
fn one_byte_corruptions_never_load_a_different_calibration() {
    use rand::{Rng, SeedableRng};
    let saved = calibrated().to_saved();
    let text = saved.to_json();
    let original = SavedCalibration::from_json(&text).unwrap();
    assert_eq!(original.checksum, Some(saved.content_checksum()));
    let mut rng = rand::rngs::StdRng::seed_from_u64(16);
    let (mut refused, mut same) = (0, 0);
    for _ in 0..1000 {
        let mut bytes = text.clone().into_bytes();
        let i = rng.gen_range(0..bytes.len());
        let old = bytes[i];
        while bytes[i] == old {
            bytes[i] = rng.gen_range(0x20..0x7f);
        }
        let Ok(corrupt) = String::from_utf8(bytes) else {
            refused += 1;
            continue;
        };
        match SavedCalibration::from_json(&corrupt) {
            Err(_) => refused += 1,
            Ok(loaded) => {
                assert_eq!(
                    (&loaded.config, &loaded.result, loaded.saved_at_unix_s),
                    (&original.config, &original.result, original.saved_at_unix_s),
                    "byte {i} changed from {:?}: a different calibration loaded",
                    old as char
                );
                same += 1;
            }
        }
    }
    // Most bytes are content; the rest are indentation and key characters
    // whose change leaves every value as it was.
    assert!(refused > 600, "{refused} refused, {same} unchanged");
    // The message says what is wrong.
    let changed = text.replacen("\"sample_count\": 12", "\"sample_count\": 13", 1);
    assert_ne!(changed, text);
    let err = SavedCalibration::from_json(&changed).unwrap_err();
    assert!(err.contains("checksum mismatch"), "{err}");
}

/// A UTF-8 byte-order mark (added by some editors) is not content.
#[test]
fn a_byte_order_mark_is_accepted() {
    let dir = temp_dir("bom");
    let path = dir.join("calibration.json");
    let text = calibrated().to_saved().to_json();
    fs::write(&path, format!("\u{feff}{text}")).unwrap();
    SavedCalibration::load(&path).unwrap();
    fs::remove_dir_all(dir).unwrap();
}

/// Issue 16, finding 1: saves used one fixed temporary name without a lock;
/// two threads saving one path lost saves ("cannot write: No such file or
/// directory") and readers saw truncated files. Four threads save one path
/// while a fifth loads it: no save fails, every load is whole.
#[test]
fn concurrent_saves_of_one_path_never_fail_and_every_load_is_whole() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let dir = temp_dir("concurrent");
    let path = dir.join("calibration.json");
    let saved = calibrated().to_saved();
    saved.save(&path).unwrap();
    let done = AtomicBool::new(false);
    let loads = std::thread::scope(|scope| {
        let reader = scope.spawn(|| {
            let mut loads = 0u32;
            while !done.load(Ordering::Relaxed) {
                let loaded =
                    SavedCalibration::load(&path).unwrap_or_else(|e| panic!("load {loads}: {e}"));
                assert_eq!(loaded.result, saved.result);
                loads += 1;
            }
            loads
        });
        let savers: Vec<_> = (0..4)
            .map(|t| {
                let (saved, path) = (&saved, &path);
                scope.spawn(move || {
                    for i in 0..200 {
                        saved
                            .save(path)
                            .unwrap_or_else(|e| panic!("thread {t} save {i}: {e}"));
                    }
                })
            })
            .collect();
        for s in savers {
            s.join().unwrap();
        }
        done.store(true, Ordering::Relaxed);
        reader.join().unwrap()
    });
    assert!(loads > 0);
    // Nothing temporary left behind.
    let names: Vec<_> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["calibration.json"]);
    fs::remove_dir_all(dir).unwrap();
}

/// Issue 16, finding 1: a link placed at the old fixed temporary name made
/// the save overwrite the link's target; saving through a symlinked path
/// replaced the link instead of updating its target.
#[cfg(unix)]
#[test]
fn saves_follow_the_destination_link_and_never_a_planted_one() {
    let dir = temp_dir("links");
    let victim = dir.join("victim.txt");
    fs::write(&victim, "untouched").unwrap();
    let path = dir.join("calibration.json");
    std::os::unix::fs::symlink(&victim, dir.join(".calibration.json.tmp~")).unwrap();
    let saved = calibrated().to_saved();
    saved.save(&path).unwrap();
    assert_eq!(fs::read_to_string(&victim).unwrap(), "untouched");
    SavedCalibration::load(&path).unwrap();

    // Saving through a link updates the linked file; the link stays a link.
    let real = dir.join("real.json");
    let link = dir.join("link.json");
    std::os::unix::fs::symlink("real.json", &link).unwrap();
    saved.save(&link).unwrap();
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(SavedCalibration::load(&real).unwrap().result, saved.result);
    fs::remove_dir_all(dir).unwrap();
}

/// Issue 16, findings 3 and 4: a saved calibration that is a FIFO, a device
/// or huge is refused before it is read (a FIFO used to block forever).
#[cfg(unix)]
#[test]
fn non_regular_or_huge_calibration_files_are_refused_at_once() {
    let dir = temp_dir("special");
    let fifo = dir.join("fifo.json");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let err = SavedCalibration::load(&fifo).unwrap_err();
    assert!(err.contains("not a regular file"), "{err}");
    let err = SavedCalibration::load(std::path::Path::new("/dev/zero")).unwrap_err();
    assert!(err.contains("not a regular file"), "{err}");
    // Sparse: 1 GiB on paper, nothing on disk.
    let big = dir.join("big.json");
    fs::File::create(&big).unwrap().set_len(1 << 30).unwrap();
    let err = SavedCalibration::load(&big).unwrap_err();
    assert!(err.contains("bytes allowed"), "{err}");
    fs::remove_dir_all(dir).unwrap();
}

/// Issue 16 §5: thresholds in a saved calibration's configuration were only
/// checked for sign: 1e300 m/s loaded. Each beyond its physical range is
/// refused, naming the field and printing the number short.
#[test]
fn thresholds_beyond_their_physical_range_are_refused_naming_the_field() {
    let dir = temp_dir("thresholds");
    let good = calibrated();
    let json: serde_json::Value =
        serde_json::from_str(&without_checksum(&good.to_saved().to_json())).unwrap();
    // (group, field, value, as the message prints it)
    let cases = [
        ("gates", "max_reprojection_error_px", 101.0, "101.0"),
        ("gates", "min_marker_width_px", 1e300, "1e300"),
        ("gates", "max_head_speed_m_s", 1e300, "1e300"),
        ("gates", "max_head_angular_speed_deg_s", 1e5, "100000.0"),
        (
            "convergence",
            "target_position_std_error_mm",
            1e308,
            "1e308",
        ),
        ("convergence", "target_yaw_std_error_deg", 181.0, "181.0"),
    ];
    let timeout = (
        "convergence",
        "timeout_us",
        serde_json::json!(i64::MAX),
        "9223372036854775807",
    );
    let cases = cases
        .into_iter()
        .map(|(g, f, v, shown)| (g, f, serde_json::json!(v), shown))
        .chain([timeout]);
    for (group, field, value, shown) in cases {
        let mut edited = json.clone();
        edited["config"][group][field] = value;
        let path = dir.join(format!("{field}.json"));
        fs::write(&path, edited.to_string()).unwrap();
        let mut session = CalibrationSession::new(Default::default());
        let err = SavedCalibration::load(&path)
            .and_then(|saved| session.apply_saved(&saved).map_err(|e| e.to_string()))
            .unwrap_err();
        let shown = format!("{group}.{field} = {shown} must");
        assert!(err.contains(&shown), "'{err}' should say '{shown}'");
        assert!(err.len() < 300, "{err}");
        assert_eq!(session.result(), None);
    }
    fs::remove_dir_all(dir).unwrap();
}
