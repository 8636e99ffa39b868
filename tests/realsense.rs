//! The `recording:` source (feature `realsense`) against the real
//! librealsense runtime, without a camera: recordings of rendered scenes are
//! written with librealsense's own recorder through a software device
//! (tests/realsense/record.py, pyrealsense2) and played back through the
//! production source and capture thread.
//!
//! Needs the runtime of scripts/realsense-runtime.sh in the environment
//! (scripts/test.sh sets it up): `eval "$(scripts/realsense-runtime.sh)"`,
//! and `LD_PRELOAD=$VRPARITY_REALSENSE_PRELOAD` when running.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::mpsc;
use vrparity::calibration::{
    AccelSample, CalibrationConfig, CalibrationResult, Convergence, GravityAccumulator,
};
use vrparity::camera::{
    open_source, CaptureThread, GrayImage, SinkControl, SourceSpec, SourceState, SourceStatus,
};
use vrparity::geometry::level::cv_to_unity_vector;
use vrparity::geometry::CameraIntrinsics;
use vrparity::pipeline::{Pipeline, ReplayReport};
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};

const FRAMES: usize = 30;
/// Pure colour patches at the top-left corner, away from the markers.
const RED_PATCH: (usize, usize) = (8, 8);
const BLUE_PATCH: (usize, usize) = (40, 8);
const PATCH: usize = 24;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-rs-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Rendered {
    sim: SimSession,
    /// Grey frames as rendered, with the patches' grey painted in.
    frames: Vec<GrayImage>,
    timestamps_us: Vec<i64>,
}

fn in_patch(x: usize, y: usize, (px, py): (usize, usize)) -> bool {
    (px..px + PATCH).contains(&x) && (py..py + PATCH).contains(&y)
}

/// Renders a still scene and writes it as raw RGB8 with a red and a blue patch.
fn render(dir: &Path, frames: usize) -> Rendered {
    render_scenario(dir, frames, Scenario::Still)
}

fn render_scenario(dir: &Path, frames: usize, scenario: Scenario) -> Rendered {
    let mut sim = SimSession::new(scenario, 1280, 720, 3).unwrap();
    let (w, h) = (1280usize, 720usize);
    let mut out = Rendered {
        sim: SimSession::new(scenario, 1280, 720, 3).unwrap(),
        frames: Vec::new(),
        timestamps_us: Vec::new(),
    };
    let mut image = GrayImage::new(w as u32, h as u32);
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        let mut rgb = Vec::with_capacity(w * h * 3);
        for (k, &v) in image.pixels.iter().enumerate() {
            let (x, y) = (k % w, k / w);
            rgb.extend_from_slice(&if in_patch(x, y, RED_PATCH) {
                [255, 0, 0]
            } else if in_patch(x, y, BLUE_PATCH) {
                [0, 0, 255]
            } else {
                [v, v, v]
            });
        }
        std::fs::write(dir.join(format!("{i:03}.rgb")), &rgb).unwrap();
        // BT.601 grey of the patches: red 76, blue 29 (swapped channels give 29 and 76).
        for (k, p) in image.pixels.iter_mut().enumerate() {
            let (x, y) = (k % w, k / w);
            if in_patch(x, y, RED_PATCH) {
                *p = 76;
            } else if in_patch(x, y, BLUE_PATCH) {
                *p = 29;
            }
        }
        out.frames.push(image.clone());
        out.timestamps_us.push(ts);
    }
    out.sim = sim;
    out
}

/// The accelerometer reading (OpenCV camera axes) of a camera whose table
/// marker is mounted `tilt_deg` off its twin: true up turned by the tilt.
fn accel_reading(sim: &SimSession, tilt_deg: f64) -> Vector3<f64> {
    let up_camera = sim.rig.world_from_camera.rotation.inverse() * Vector3::y();
    let axis = Unit::new_normalize(up_camera.cross(&Vector3::z()));
    let tilted = UnitQuaternion::from_axis_angle(&axis, tilt_deg.to_radians()) * up_camera;
    // Unity → OpenCV camera axes is the same S_y flip both ways.
    cv_to_unity_vector(&tilted) * 9.80665
}

/// Motion samples per colour frame in the recordings.
const ACCEL_PER_FRAME: usize = 2;

/// Writes the recording with tests/realsense/record.py.
fn record(dir: &Path, rendered: &Rendered, reading: Vector3<f64>, color_frames: usize) -> PathBuf {
    let accel = serde_json::json!({"reading": [reading.x, reading.y, reading.z],
        "color_from_accel_rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "per_frame": ACCEL_PER_FRAME});
    record_with(dir, rendered, accel, color_frames)
}

/// A recording whose accelerometer reads the rig's true gravity with the
/// simulated IMU's noise (0.02 m/s²), one reading per motion sample.
fn record_noisy(dir: &Path, rendered: &mut Rendered) -> PathBuf {
    let interval = rendered.sim.rig.frame_interval_us / ACCEL_PER_FRAME as i64;
    let readings: Vec<_> = (0..rendered.timestamps_us.len() * ACCEL_PER_FRAME)
        .map(|k| {
            let t = k as i64 * interval;
            let v = rendered.sim.rig.accel_samples(t, t)[0].camera_cv;
            [v.x, v.y, v.z]
        })
        .collect();
    let accel = serde_json::json!({"reading": [0.0, -9.8, 0.0], "readings": readings,
        "color_from_accel_rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "per_frame": ACCEL_PER_FRAME});
    let frames = rendered.timestamps_us.len();
    record_with(dir, rendered, accel, frames)
}

fn record_with(
    dir: &Path,
    rendered: &Rendered,
    accel: serde_json::Value,
    color_frames: usize,
) -> PathBuf {
    let out = dir.join("recording.db3");
    let k = rendered.sim.scene.intrinsics;
    let frames: Vec<_> = rendered
        .timestamps_us
        .iter()
        .enumerate()
        .map(|(i, ts)| {
            serde_json::json!({"file": dir.join(format!("{i:03}.rgb")), "timestamp_us": ts})
        })
        .collect();
    let manifest = serde_json::json!({
        "out": out, "serial": "000000000042", "width": k.width, "height": k.height, "fps": 30,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "distortion": k.distortion},
        "frames": frames, "color_frames": color_frames, "accel": accel,
    });
    let manifest_path = dir.join("manifest.json");
    std::fs::write(&manifest_path, manifest.to_string()).unwrap();
    let site = std::env::var("VRPARITY_REALSENSE_PYTHONPATH").expect(
        "VRPARITY_REALSENSE_PYTHONPATH is not set: run eval \"$(scripts/realsense-runtime.sh)\" first",
    );
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/realsense/record.py");
    let status = Command::new(python)
        .arg(script)
        .arg(&manifest_path)
        .env("PYTHONPATH", site)
        // The recorder runs in its own process: keep our preload out of it.
        .env_remove("LD_PRELOAD")
        .status()
        .unwrap();
    assert!(status.success(), "record.py failed");
    out
}

struct Played {
    frames: Vec<(i64, GrayImage)>,
    intrinsics: Vec<Option<CameraIntrinsics>>,
    /// The accelerometer readings delivered with each frame.
    accel: Vec<Vec<AccelSample>>,
    gravity: GravityAccumulator,
    status: SourceStatus,
}

fn play(path: &Path) -> Played {
    let spec = SourceSpec::parse(&format!("recording:{}", path.display())).unwrap();
    let (tx, rx) = mpsc::channel();
    let capture = CaptureThread::start(open_source(&spec).unwrap(), move |frame, accel| {
        // Only convert and hand on: playback runs in real time.
        let mut grey = GrayImage::new(0, 0);
        frame.to_gray(&mut grey).unwrap();
        tx.send((frame.timestamp_us, grey, frame.intrinsics, accel.to_vec()))
            .unwrap();
        SinkControl::Continue
    })
    .unwrap();
    let status = capture.join();
    let mut played = Played {
        frames: Vec::new(),
        intrinsics: Vec::new(),
        accel: Vec::new(),
        gravity: GravityAccumulator::new(),
        status,
    };
    for (ts, grey, intrinsics, accel) in rx.iter() {
        played.frames.push((ts, grey));
        played.intrinsics.push(intrinsics);
        played.gravity.add(&accel);
        played.accel.push(accel);
    }
    played
}

/// Frames + the simulated VR poses through the same pipeline as replay, on
/// up to `samples` frames (not stopped at the precision targets before: the
/// tests compare what every frame gives, accelerometer readings included).
fn calibrate(sim: &SimSession, frames: &[(i64, GrayImage)], samples: usize) -> ReplayReport {
    calibrate_with(sim, frames, &[], samples, false)
}

/// … with the accelerometer readings delivered with each frame fed before it,
/// and optionally levelling with gravity.
fn calibrate_with(
    sim: &SimSession,
    frames: &[(i64, GrayImage)],
    accel: &[Vec<AccelSample>],
    samples: usize,
    level_with_gravity: bool,
) -> ReplayReport {
    let info = sim.info();
    let config = info.calibration_config(&CalibrationConfig {
        sample_count: samples,
        level_with_gravity,
        convergence: Convergence {
            min_samples: samples,
            ..Convergence::default()
        },
        ..CalibrationConfig::default()
    });
    let method = config.method;
    let mut pipeline = Pipeline::new(config, info.dictionary, sim.scene.intrinsics).unwrap();
    let end_us = frames.last().map_or(0, |f| f.0) + 2 * VR_INTERVAL_US;
    let mut t = 0;
    for (i, (ts, image)) in frames.iter().enumerate() {
        while t <= (*ts + VR_INTERVAL_US).min(end_us) {
            pipeline.feed_vr_pose(&sim.vr_pose(t)).unwrap();
            t += VR_INTERVAL_US;
        }
        if let Some(readings) = accel.get(i) {
            pipeline.feed_accel(readings).unwrap();
        }
        pipeline.feed_frame(*ts, image).unwrap();
        if pipeline.result().is_some() {
            break;
        }
    }
    pipeline.finish(method)
}

fn errors(sim: &SimSession, r: &CalibrationResult) -> (f64, f64, f64) {
    sim.errors(&r.world_from_rig)
}

#[test]
fn a_recording_plays_with_its_intrinsics_colours_and_tilt_and_calibrates_like_replay() {
    let dir = temp_dir("full");
    let rendered = render(&dir, FRAMES);
    let sim = &rendered.sim;
    let tilt_deg = 1.5;
    let path = record(&dir, &rendered, accel_reading(sim, tilt_deg), FRAMES);
    let played = play(&path);
    assert_eq!(
        played.status.state,
        SourceState::Ended,
        "{:?}",
        played.status
    );

    // The frames in order, with the recorded timestamps and exactly the pixels.
    // Real-time playback on a loaded machine may drop a frame, as a camera would.
    assert!(
        played.frames.len() >= FRAMES - 2,
        "{} frames delivered",
        played.frames.len()
    );
    let mut last = None;
    for (ts, grey) in &played.frames {
        let i = rendered
            .timestamps_us
            .iter()
            .position(|t| (t - ts).abs() <= 1)
            .unwrap_or_else(|| panic!("a frame at {ts} µs was never recorded"));
        assert!(last < Some(i), "frame {i} out of order");
        last = Some(i);
        assert!(*grey == rendered.frames[i], "frame {i}: pixels differ");
    }
    // Channel order: the red patch is red (grey 76), the blue one blue (29).
    let first = &played.frames[0].1;
    assert_eq!(
        first.get(RED_PATCH.0 as u32 + 3, RED_PATCH.1 as u32 + 3),
        76
    );
    assert_eq!(
        first.get(BLUE_PATCH.0 as u32 + 3, BLUE_PATCH.1 as u32 + 3),
        29
    );
    // The stream profile's intrinsics are the rendering camera's (f32 precision).
    let k = sim.scene.intrinsics;
    for got in &played.intrinsics {
        let got = got.expect("the recording carries intrinsics");
        assert_eq!((got.width, got.height), (k.width, k.height));
        for (a, b) in [
            (got.fx, k.fx),
            (got.fy, k.fy),
            (got.cx, k.cx),
            (got.cy, k.cy),
        ] {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }

    // Calibration through the recording equals the replay path on the rendered frames.
    let from_recording = calibrate_with(sim, &played.frames, &played.accel, FRAMES, false);
    let direct: Vec<_> = rendered
        .timestamps_us
        .iter()
        .copied()
        .zip(rendered.frames.iter().cloned())
        .collect();
    let from_replay = calibrate(sim, &direct, FRAMES);
    let r = from_recording.result.as_ref().expect("calibrated");
    let (head, yaw, tilt) = errors(sim, r);
    let (head_replay, yaw_replay, _) = errors(sim, from_replay.result.as_ref().unwrap());
    eprintln!(
        "recording: head {:.2} mm (replay {:.2}), yaw {:.3}° (replay {:.3}°)",
        head * 1e3,
        head_replay * 1e3,
        yaw.to_degrees(),
        yaw_replay.to_degrees()
    );
    assert!(head < 0.003, "head error {} mm", head * 1e3);
    assert!(yaw.to_degrees() < 0.5, "yaw error {}°", yaw.to_degrees());
    assert!(tilt < 1e-6, "floor tilt {tilt}°");
    // As accurate as replaying the rendered frames (bit-identical when no frame dropped).
    assert!(
        head <= head_replay + 3e-4,
        "head {head} vs replay {head_replay}"
    );
    assert!(
        yaw <= yaw_replay + 0.02f64.to_radians(),
        "yaw {yaw} vs replay {yaw_replay}"
    );

    // The level check reports the tilt that was put in, in the calibration's quality report.
    let q = &r.quality;
    let angle = q
        .level_angle_deg
        .expect("the recording has an accelerometer");
    eprintln!(
        "calibration level check: {angle:.3}° from {} readings (put in {tilt_deg}°)",
        q.level_readings
    );
    assert!((angle - tilt_deg).abs() < 0.1, "{angle}");
    // One reading comes with each colour frame; real-time playback may drop a frame.
    assert!(q.level_readings >= FRAMES - 2, "{}", q.level_readings);
    assert!(q.warnings.table_marker_tilted);
    assert!(!q.levelled_with_gravity);
    // The replay path without readings: not checked.
    assert_eq!(
        from_replay.result.as_ref().unwrap().quality.level_angle_deg,
        None
    );
    let level = played
        .gravity
        .check(
            &sim.rig.config.world_from_table_marker,
            &from_recording.samples,
        )
        .unwrap();
    eprintln!(
        "level: {:.3}° from {} readings (put in {tilt_deg}°)",
        level.check.angle_deg, level.readings
    );
    assert!(level.readings >= FRAMES - 2, "{} readings", level.readings);
    assert!(
        (level.check.angle_deg - tilt_deg).abs() < 0.15,
        "{}",
        level.check.angle_deg
    );
    let warning = level.warning.expect("a 1.5° tilt is warned about");
    // The warning names the tilt as measured (1.47–1.50° here), not the one put in.
    let named = format!("{:.2}° off its virtual twin", level.check.angle_deg);
    assert!(warning.contains(&named), "{warning} (expected {named})");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_recording_whose_colour_ends_early_is_a_source_error_and_the_result_survives() {
    let dir = temp_dir("early");
    let rendered = render(&dir, FRAMES);
    let sim = &rendered.sim;
    let path = record(&dir, &rendered, accel_reading(sim, 0.0), 12);
    let played = play(&path);
    assert_eq!(
        played.status.state,
        SourceState::Failed,
        "{:?}",
        played.status
    );
    let message = played.status.message.clone().unwrap();
    assert!(message.contains("ended early"), "{message}");
    // The pipeline may hold back the last colour frames it could not pair.
    assert!(
        (8..=12).contains(&played.frames.len()),
        "{} frames",
        played.frames.len()
    );
    // What arrived before the end still calibrates, and the level is level.
    let report = calibrate(sim, &played.frames, 10);
    let r = report.result.expect("calibrated before the end");
    let (head, yaw, _) = errors(sim, &r);
    assert!(head < 0.004 && yaw.to_degrees() < 0.5, "{head} {yaw}");
    let level = played
        .gravity
        .check(&sim.rig.config.world_from_table_marker, &report.samples)
        .unwrap();
    assert!(level.check.angle_deg < 0.15, "{}", level.check.angle_deg);
    assert_eq!(level.warning, None);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn listing_devices_works_against_the_runtime_and_finds_none_here() {
    // No camera is attached to the test machine: an empty list, not an error.
    let devices = vrparity::camera::realsense_devices().unwrap();
    assert!(devices.is_empty(), "{devices:?}");
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .args(["cameras", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "[]");
    let out = Command::new(env!("CARGO_BIN_EXE_vrparity"))
        .arg("cameras")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("no RealSense device is connected"));
}

#[test]
fn a_missing_recording_or_serial_is_an_open_error() {
    let e = open_source(&SourceSpec::parse("recording:/nonexistent/a.db3").unwrap())
        .err()
        .unwrap();
    assert!(e.to_string().contains("/nonexistent/a.db3"), "{e}");
    let e = open_source(&SourceSpec::parse("realsense:123456").unwrap())
        .err()
        .unwrap();
    assert!(
        e.to_string().contains("RealSense 123456: not connected"),
        "{e}"
    );
}

/// Through the ABI: the context's own camera on a recording whose colour ends
/// early calibrates, reports the early end as a source failure, and keeps the
/// published result.
#[test]
fn through_the_abi_an_early_end_is_a_failed_source_and_the_transform_survives() {
    use vrparity::ffi::*;
    let dir = temp_dir("abi");
    let rendered = render(&dir, FRAMES);
    let sim = &rendered.sim;
    let path = record(&dir, &rendered, accel_reading(sim, 0.0), 16);

    let pose = |p: &vrparity::geometry::Pose| VrpPose::from_core(p);
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let config = VrpConfig {
        sample_count: 6,
        ..VrpConfig::from_core(&sim.rig.config)
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    // No vrp_set_camera: the recording's intrinsics are the camera.
    let status = play_recording_through_the_abi(ctx, &rendered, &path);
    let mut buf = [0 as std::ffi::c_char; 512];
    assert_eq!(
        unsafe { vrp_source_message(ctx, buf.as_mut_ptr(), buf.len(), std::ptr::null_mut()) },
        VrpStatus::Ok
    );
    let message = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    assert_eq!(status.state, VRP_SOURCE_STATE_FAILED, "{message}");
    assert!(message.contains("ended early"), "{message}");
    assert_eq!(status.frames_rejected, 0);
    assert_eq!(unsafe { vrp_flush(ctx, 10_000) }, VrpStatus::Ok);
    let mut world_from_rig = pose(&vrparity::geometry::Pose::IDENTITY);
    let mut generation = 0;
    assert_eq!(
        unsafe { vrp_get_transform(ctx, &mut world_from_rig, &mut generation) },
        VrpStatus::Ok,
        "calibrated from the frames before the end"
    );
    let p = world_from_rig;
    let estimate = vrparity::geometry::Pose::from_unity(
        [p.position.x, p.position.y, p.position.z].map(f64::from),
        [p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w].map(f64::from),
    )
    .unwrap();
    let (head, yaw, _) = sim.errors(&estimate);
    eprintln!(
        "abi recording: {} frames, head {:.2} mm, yaw {:.3}°",
        status.frames,
        head * 1e3,
        yaw.to_degrees()
    );
    assert!(
        head < 0.005 && yaw.to_degrees() < 0.5,
        "{head} m, {yaw} rad"
    );
    // Closing the failed source leaves the result in place.
    assert_eq!(unsafe { vrp_close_source(ctx) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_get_transform(ctx, &mut world_from_rig, &mut generation) },
        VrpStatus::Ok
    );
    assert_eq!(generation, 1);
    unsafe { vrp_context_destroy(ctx) };
    std::fs::remove_dir_all(dir).unwrap();
}

/// A tilted table marker (the `tilted-table` scene: the physical marker 1.5°
/// off its twin) recorded with a noisy accelerometer reading the true gravity:
/// the calibration reports the tilt that was put in, and levelling with
/// gravity restores the accuracy.
#[test]
fn a_tilted_table_recording_reports_its_tilt_and_levelling_restores_the_accuracy() {
    use vrparity::synth::session::TILTED_TABLE_DEG;
    let dir = temp_dir("tilted");
    let mut rendered = render_scenario(&dir, FRAMES, Scenario::TiltedTable);
    let path = record_noisy(&dir, &mut rendered);
    let sim = &rendered.sim;
    let played = play(&path);
    assert_eq!(played.status.state, SourceState::Ended);
    let plain = calibrate_with(sim, &played.frames, &played.accel, FRAMES, false);
    let levelled = calibrate_with(sim, &played.frames, &played.accel, FRAMES, true);
    let (plain, levelled) = (plain.result.unwrap(), levelled.result.unwrap());
    let (plain_mm, levelled_mm) = (errors(sim, &plain).0 * 1e3, errors(sim, &levelled).0 * 1e3);
    let q = &plain.quality;
    let angle = q.level_angle_deg.unwrap();
    eprintln!(
        "tilted table {TILTED_TABLE_DEG}°: level {angle:.3}° from {} readings; head error \
         {plain_mm:.2} mm unlevelled, {levelled_mm:.2} mm levelled",
        q.level_readings
    );
    assert!((angle - TILTED_TABLE_DEG).abs() < 0.1, "{angle}");
    assert!(q.warnings.table_marker_tilted && !q.levelled_with_gravity);
    assert!(plain_mm > 10.0, "a 1.5° tilt costs tens of mm: {plain_mm}");
    assert!(levelled.quality.levelled_with_gravity);
    assert!(levelled_mm < 3.0, "{levelled_mm}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// The same through the ABI: `vrp_open_source("recording:…")` forwards the
/// recording's accelerometer to the session; `vrp_calibration_result` carries
/// the level check and the warning, and `level_with_gravity` levels.
#[test]
fn through_the_abi_the_level_check_and_levelling_come_from_the_recording() {
    use std::mem::MaybeUninit;
    use vrparity::ffi::*;
    use vrparity::synth::session::TILTED_TABLE_DEG;
    let dir = temp_dir("abi-tilted");
    let mut rendered = render_scenario(&dir, FRAMES, Scenario::TiltedTable);
    let path = record_noisy(&dir, &mut rendered);
    let sim = &rendered.sim;

    let run = |level_with_gravity: u32| -> VrpResult {
        let mut ctx = std::ptr::null_mut();
        assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
        let config = VrpConfig {
            sample_count: 20,
            ..VrpConfig::from_core(&sim.rig.config)
        };
        assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
        let mut settings = MaybeUninit::<VrpSessionSettings>::uninit();
        assert_eq!(
            unsafe { vrp_get_session_settings(ctx, settings.as_mut_ptr()) },
            VrpStatus::Ok
        );
        let settings = VrpSessionSettings {
            level_with_gravity,
            ..unsafe { settings.assume_init() }
        };
        assert_eq!(
            unsafe { vrp_set_session_settings(ctx, &settings) },
            VrpStatus::Ok
        );
        assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
        play_recording_through_the_abi(ctx, &rendered, &path);
        assert_eq!(unsafe { vrp_flush(ctx, 10_000) }, VrpStatus::Ok);
        let mut result = MaybeUninit::<VrpResult>::uninit();
        assert_eq!(
            unsafe { vrp_calibration_result(ctx, result.as_mut_ptr()) },
            VrpStatus::Ok,
            "calibrated from the recording"
        );
        unsafe { vrp_context_destroy(ctx) };
        unsafe { result.assume_init() }
    };
    let head_mm = |r: &VrpResult| {
        let p = r.world_from_rig;
        let estimate = vrparity::geometry::Pose::from_unity(
            [p.position.x, p.position.y, p.position.z].map(f64::from),
            [p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w].map(f64::from),
        )
        .unwrap();
        sim.errors(&estimate).0 * 1e3
    };
    let plain = run(0);
    let levelled = run(1);
    eprintln!(
        "abi tilted table: level {:.3}° from {} readings, head {:.2} mm unlevelled, {:.2} mm levelled",
        plain.level_angle_deg,
        plain.level_readings,
        head_mm(&plain),
        head_mm(&levelled)
    );
    assert_eq!(plain.has_level_check, 1);
    assert!(
        (plain.level_angle_deg as f64 - TILTED_TABLE_DEG).abs() < 0.1,
        "{}",
        plain.level_angle_deg
    );
    assert!(plain.level_readings >= 10, "{}", plain.level_readings);
    assert_ne!(plain.warnings & VRP_WARNING_TABLE_MARKER_TILTED, 0);
    assert_eq!(plain.levelled_with_gravity, 0);
    assert!(head_mm(&plain) > 10.0);
    assert_eq!(levelled.levelled_with_gravity, 1);
    assert_eq!(levelled.warnings & VRP_WARNING_LEVELLING_NOT_APPLIED, 0);
    assert!(head_mm(&levelled) < 3.0, "{}", head_mm(&levelled));
    std::fs::remove_dir_all(dir).unwrap();
}

/// Feeds the simulated VR poses over the recording's timeline (the file's
/// own, `clock=file`), opens `recording:<path>` as the context's source and
/// waits until it stops streaming; returns its final status.
fn play_recording_through_the_abi(
    ctx: *mut vrparity::ffi::VrpContext,
    rendered: &Rendered,
    path: &std::path::Path,
) -> vrparity::ffi::VrpSourceStatus {
    use vrparity::ffi::*;
    let sim = &rendered.sim;
    let last_us = *rendered.timestamps_us.last().expect("rendered frames");
    let mut t = 0;
    while t <= last_us + VR_INTERVAL_US {
        let p = sim.vr_pose(t);
        let s = unsafe {
            vrp_feed_vr_pose(
                ctx,
                t,
                &VrpPose::from_core(&p.world_from_rig),
                &VrpPose::from_core(&p.rig_from_center_eye),
            )
        };
        assert_eq!(s, VrpStatus::Ok);
        t += VR_INTERVAL_US;
    }
    let source = std::ffi::CString::new(format!("recording:{}", path.display())).unwrap();
    assert_eq!(
        unsafe { vrp_open_source(ctx, source.as_ptr()) },
        VrpStatus::Ok
    );
    loop {
        let mut s = std::mem::MaybeUninit::<VrpSourceStatus>::uninit();
        assert_eq!(
            unsafe { vrp_source_status(ctx, s.as_mut_ptr()) },
            VrpStatus::Ok
        );
        let s = unsafe { s.assume_init() };
        if s.state != VRP_SOURCE_STATE_STREAMING {
            return s;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
