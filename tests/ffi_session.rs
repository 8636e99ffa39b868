//! The session side of the C ABI: settings, detailed status, save/load and
//! recording, through the exported functions only.

use std::ffi::{CStr, CString};
use std::mem::MaybeUninit;
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};
use vrparity::calibration::{
    CalibrationConfig, CalibrationResult, Method, Quality, QualityWarnings, SavedCalibration,
};
use vrparity::camera::RecordedSession;
use vrparity::ffi::*;
use vrparity::geometry::Pose;
use vrparity::pipeline::{replay, ReplayOptions};
use vrparity::synth::session::{Scenario, SimSession, TILTED_TABLE_DEG};

const FLUSH_MS: u32 = 60_000;

fn last_error(ctx: *mut VrpContext) -> String {
    let mut buf = [0 as std::ffi::c_char; 1024];
    let s = unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), null_mut()) };
    assert_eq!(s, VrpStatus::Ok);
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

fn new_context() -> *mut VrpContext {
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    ctx
}

fn get<T>(f: impl FnOnce(*mut T) -> VrpStatus) -> T {
    let mut out = MaybeUninit::<T>::uninit();
    assert_eq!(f(out.as_mut_ptr()), VrpStatus::Ok);
    unsafe { out.assume_init() }
}

fn settings(ctx: *mut VrpContext) -> VrpSessionSettings {
    get(|p| unsafe { vrp_get_session_settings(ctx, p) })
}

fn config(ctx: *mut VrpContext) -> VrpConfig {
    get(|p| unsafe { vrp_get_config(ctx, p) })
}

fn details(ctx: *mut VrpContext) -> VrpStatusDetails {
    get(|p| unsafe { vrp_calibration_status_details(ctx, p) })
}

fn status(ctx: *mut VrpContext) -> VrpStatusInfo {
    get(|p| unsafe { vrp_calibration_status(ctx, p) })
}

fn transform(ctx: *mut VrpContext) -> Option<(VrpPose, u64)> {
    let mut pose = MaybeUninit::<VrpPose>::uninit();
    let mut generation = 0u64;
    match unsafe { vrp_get_transform(ctx, pose.as_mut_ptr(), &mut generation) } {
        VrpStatus::Ok => Some((unsafe { pose.assume_init() }, generation)),
        VrpStatus::NoResult => None,
        other => panic!("vrp_get_transform: {other:?}"),
    }
}

fn c_path(p: &Path) -> CString {
    CString::new(p.to_str().expect("UTF-8 test path")).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("ffi_session")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn vrp_pose(p: &Pose) -> VrpPose {
    VrpPose::from_core(p)
}

fn bits(p: &VrpPose) -> [u32; 7] {
    let (t, q) = (p.position, p.rotation);
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w].map(f32::to_bits)
}

fn camera_of(sim: &SimSession) -> VrpCameraConfig {
    let k = sim.scene.intrinsics;
    VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11)
}

#[test]
fn settings_roundtrip_are_checked_and_survive_set_config() {
    let ctx = new_context();
    let default: VrpSessionSettings = get(|p| unsafe { vrp_session_settings_default(p) });
    let core = CalibrationConfig::default();
    assert_eq!(
        default.max_reprojection_error_px,
        core.gates.max_reprojection_error_px
    );
    assert_eq!(default.timeout_us, core.convergence.timeout_us);
    assert_eq!(default.min_samples as usize, core.convergence.min_samples);
    assert_eq!(default.reject_ambiguous, 0);
    assert_eq!(default.level_with_gravity, 0, "off by default");
    assert_eq!(settings(ctx), default);

    let custom = VrpSessionSettings {
        max_reprojection_error_px: 2.5,
        min_marker_width_px: 9.0,
        max_head_speed_m_s: 0.3,
        max_head_angular_speed_deg_s: 20.0,
        target_position_std_error_mm: 0.25,
        target_yaw_std_error_deg: 0.02,
        timeout_us: 5_000_000,
        camera_latency_us: 80_000,
        min_samples: 12,
        reject_ambiguous: 1,
        level_with_gravity: 1,
        reserved: 0,
    };
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &custom) },
        VrpStatus::Ok
    );
    assert_eq!(settings(ctx), custom);
    // vrp_set_config keeps the settings (it used to reset them to the defaults).
    let c = VrpConfig {
        sample_count: 17,
        ..config(ctx)
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &c) }, VrpStatus::Ok);
    assert_eq!(settings(ctx), custom);
    assert_eq!(config(ctx).sample_count, 17);

    let bad = [
        (
            VrpSessionSettings {
                max_head_speed_m_s: f64::NAN,
                ..custom
            },
            VrpStatus::NotFinite,
            "settings.max_head_speed_m_s",
        ),
        (
            VrpSessionSettings {
                reject_ambiguous: 2,
                ..custom
            },
            VrpStatus::InvalidArgument,
            "settings.reject_ambiguous 2",
        ),
        (
            VrpSessionSettings {
                level_with_gravity: 3,
                ..custom
            },
            VrpStatus::InvalidArgument,
            "settings.level_with_gravity 3",
        ),
        (
            VrpSessionSettings {
                min_samples: 0,
                ..custom
            },
            VrpStatus::InvalidConfig,
            "min_samples",
        ),
        (
            VrpSessionSettings {
                camera_latency_us: -1,
                ..custom
            },
            VrpStatus::InvalidConfig,
            "camera_latency_us",
        ),
        (
            VrpSessionSettings {
                timeout_us: 0,
                ..custom
            },
            VrpStatus::InvalidConfig,
            "timeout_us",
        ),
    ];
    for (s, want, message) in bad {
        assert_eq!(
            unsafe { vrp_set_session_settings(ctx, &s) },
            want,
            "{message}"
        );
        let e = last_error(ctx);
        assert!(
            e.starts_with("vrp_set_session_settings: ") && e.contains(message),
            "{e}"
        );
        assert_eq!(settings(ctx), custom, "unchanged after {message}");
    }
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &default) },
        VrpStatus::Busy
    );
    assert_eq!(settings(ctx), custom);
    assert_eq!(unsafe { vrp_calibration_cancel(ctx) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &default) },
        VrpStatus::Ok
    );
    assert_eq!(settings(ctx), default);
    unsafe { vrp_context_destroy(ctx) };
}

/// A calibration file with a result, as the core writes it.
fn saved_with_result(world_from_rig: Pose) -> SavedCalibration {
    let config = CalibrationConfig {
        sample_count: 21,
        camera_latency_us: 40_000,
        ..CalibrationConfig::default()
    };
    let result = CalibrationResult {
        world_from_rig,
        quality: Quality {
            samples_used: 20,
            samples_rejected: 1,
            position_std_error_mm: Some(0.31),
            yaw_std_error_deg: Some(0.04),
            level_angle_deg: Some(1.25),
            level_readings: 312,
            levelled_with_gravity: true,
            warnings: QualityWarnings {
                large_tilt_discarded: true,
                precision_not_reached: false,
                many_outliers: true,
                table_marker_tilted: true,
                levelling_not_applied: false,
                rotation_yaw_discarded: true,
            },
            ..Quality::default()
        },
        method: Method::WorldYaw,
    };
    SavedCalibration::new(config, Some(result))
}

fn some_pose() -> Pose {
    Pose::from_unity([0.4, -0.1, 1.3], [0.0, 0.2588190451, 0.0, 0.9659258263]).unwrap()
}

#[test]
fn load_publishes_the_saved_result_and_save_writes_it_back() {
    let dir = temp_dir("load_save");
    let file = dir.join("in.json");
    let saved = saved_with_result(some_pose());
    saved.save(&file).unwrap();

    let ctx = new_context();
    assert!(transform(ctx).is_none());
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&file).as_ptr()) },
        VrpStatus::Ok
    );
    let (pose, generation) = transform(ctx).expect("published by vrp_load");
    assert_eq!(generation, 1);
    assert_eq!(bits(&pose), bits(&vrp_pose(&some_pose())));
    let result: VrpResult = get(|p| unsafe { vrp_calibration_result(ctx, p) });
    assert_eq!(result.generation, 1);
    assert_eq!(bits(&result.world_from_rig), bits(&pose));
    assert_eq!(
        result.warnings,
        VRP_WARNING_LARGE_TILT_DISCARDED
            | VRP_WARNING_MANY_OUTLIERS
            | VRP_WARNING_TABLE_MARKER_TILTED
            | VRP_WARNING_ROTATION_YAW_DISCARDED
    );
    assert_eq!((result.samples_used, result.samples_rejected), (20, 1));
    assert_eq!(result.has_level_check, 1);
    assert_eq!(result.level_angle_deg, 1.25);
    assert_eq!(result.level_readings, 312);
    assert_eq!(result.levelled_with_gravity, 1);
    assert_eq!(status(ctx).state, VrpSessionState::Converged);
    assert_eq!(config(ctx).sample_count, 21);
    assert_eq!(settings(ctx).camera_latency_us, 40_000);

    // Loading again publishes again: a new generation.
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&file).as_ptr()) },
        VrpStatus::Ok
    );
    assert_eq!(transform(ctx).unwrap().1, 2);

    let out = dir.join("out.json");
    assert_eq!(
        unsafe { vrp_save(ctx, c_path(&out).as_ptr()) },
        VrpStatus::Ok
    );
    let back = SavedCalibration::load(&out).unwrap();
    assert_eq!(back.config, saved.config);
    assert_eq!(back.result, saved.result);
    assert!(back.saved_at_unix_s >= saved.saved_at_unix_s);
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn bad_files_are_refused_naming_the_file_and_change_nothing() {
    let dir = temp_dir("bad_files");
    let good = dir.join("good.json");
    saved_with_result(some_pose()).save(&good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    let truncated = dir.join("truncated.json");
    std::fs::write(&truncated, &text[..text.len() / 2]).unwrap();
    let foreign = dir.join("foreign.json");
    std::fs::write(&foreign, r#"{"format": "something-else", "version": 1}"#).unwrap();
    let newer = dir.join("newer.json");
    std::fs::write(&newer, text.replace("\"version\": 1", "\"version\": 99")).unwrap();
    let binary = dir.join("binary.json");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x7b]).unwrap();
    let missing = dir.join("missing.json");

    let ctx = new_context();
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&good).as_ptr()) },
        VrpStatus::Ok
    );
    let before = (config(ctx), settings(ctx), transform(ctx).unwrap());
    for (path, want, message) in [
        (&truncated, VrpStatus::BadFile, "truncated.json"),
        (&foreign, VrpStatus::BadFile, "something-else"),
        (&newer, VrpStatus::BadFile, "version 99"),
        (&binary, VrpStatus::BadFile, "not UTF-8"),
        (&missing, VrpStatus::IoError, "cannot read"),
    ] {
        assert_eq!(
            unsafe { vrp_load(ctx, c_path(path).as_ptr()) },
            want,
            "{message}"
        );
        let e = last_error(ctx);
        assert!(
            e.starts_with("vrp_load: ")
                && e.contains(&*path.to_string_lossy())
                && e.contains(message),
            "{e}"
        );
        assert_eq!(
            (config(ctx), settings(ctx), transform(ctx).unwrap()),
            before
        );
    }
    assert_eq!(unsafe { vrp_load(ctx, null()) }, VrpStatus::NullPointer);
    assert_eq!(unsafe { vrp_save(ctx, null()) }, VrpStatus::NullPointer);
    assert_eq!(
        unsafe { vrp_load(ctx, c"".as_ptr()) },
        VrpStatus::InvalidArgument
    );
    let nowhere = dir.join("no/such/folder/out.json");
    assert_eq!(
        unsafe { vrp_save(ctx, c_path(&nowhere).as_ptr()) },
        VrpStatus::IoError
    );
    assert!(last_error(ctx).contains("out.json"), "{}", last_error(ctx));
    // Not while collecting.
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&good).as_ptr()) },
        VrpStatus::Busy
    );
    assert_eq!(transform(ctx).unwrap(), before.2);
    // A marker outside the camera's dictionary (AprilTag 16h5 has 30 ids).
    assert_eq!(unsafe { vrp_calibration_cancel(ctx) }, VrpStatus::Ok);
    let mut saved = saved_with_result(some_pose());
    saved.config.head_marker.id = 40;
    let far = dir.join("far_id.json");
    saved.save(&far).unwrap();
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    let camera = VrpCameraConfig {
        dictionary: VRP_DICTIONARY_APRILTAG_16H5,
        ..camera_of(&sim)
    };
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&far).as_ptr()) },
        VrpStatus::InvalidConfig
    );
    assert!(
        last_error(ctx).contains("far_id.json"),
        "{}",
        last_error(ctx)
    );
    assert_eq!(transform(ctx).unwrap(), before.2);
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn frames_without_markers_are_counted_by_reason_and_time_out_keeping_the_result() {
    let dir = temp_dir("timeout");
    let file = dir.join("c.json");
    saved_with_result(some_pose()).save(&file).unwrap();
    let ctx = new_context();
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&file).as_ptr()) },
        VrpStatus::Ok
    );
    let published = transform(ctx).unwrap();
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    assert_eq!(
        unsafe { vrp_set_camera(ctx, &camera_of(&sim)) },
        VrpStatus::Ok
    );
    let s = VrpSessionSettings {
        timeout_us: 300_000,
        ..settings(ctx)
    };
    assert_eq!(unsafe { vrp_set_session_settings(ctx, &s) }, VrpStatus::Ok);
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    let d = details(ctx);
    assert_eq!(d.rejected, VrpRejectionCounts::default());
    assert_eq!(d.has_std_errors, 0);
    assert!(d.position_std_error_mm.is_nan() && d.yaw_std_error_deg.is_nan());
    assert_eq!(d.failure_reason, VrpFailureReason::None);
    assert_eq!(d.hint, VrpHint::None);

    let blank = vec![200u8; 64 * 48];
    let feed = |t: i64| {
        let s =
            unsafe { vrp_feed_frame(ctx, blank.as_ptr(), 64, 48, 64, VRP_PIXEL_FORMAT_GRAY8, t) };
        assert_eq!(s, VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
    };
    for i in 0..=6 {
        feed(i * 50_000);
    }
    let d = details(ctx);
    assert_eq!(d.rejected.table_marker_not_seen, 7);
    assert_eq!(d.hint, VrpHint::ShowMarkers);
    assert_eq!(status(ctx).state, VrpSessionState::Collecting);
    feed(350_000);
    let d = details(ctx);
    assert_eq!(d.rejected.table_marker_not_seen, 8);
    assert_eq!(d.hint, VrpHint::None);
    assert_eq!(d.failure_reason, VrpFailureReason::MarkersNotSeen);
    assert_eq!(status(ctx).state, VrpSessionState::Failed);
    let stats: VrpFrameStats = get(|p| unsafe { vrp_frame_stats(ctx, p) });
    assert_eq!(stats.last_worker_status, VrpStatus::CalibrationFailed);
    assert_eq!(stats.detection_errors, 0);
    assert!(
        last_error(ctx).contains("did not see both markers"),
        "{}",
        last_error(ctx)
    );
    // Failing never touches the published result; neither does cancelling.
    assert_eq!(transform(ctx).unwrap(), published);
    let r: VrpResult = get(|p| unsafe { vrp_calibration_result(ctx, p) });
    assert_eq!(bits(&r.world_from_rig), bits(&published.0));
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    assert_eq!(details(ctx).rejected, VrpRejectionCounts::default());
    assert_eq!(unsafe { vrp_calibration_cancel(ctx) }, VrpStatus::Ok);
    assert_eq!(transform(ctx).unwrap(), published);
    assert_eq!(
        unsafe { vrp_calibration_status_details(ctx, null_mut()) },
        VrpStatus::NullPointer
    );
    unsafe { vrp_context_destroy(ctx) };
}

/// A context configured like a recorded session (sizes and poses as the f32
/// the ABI stores), its camera set and a calibration begun with `sample_count`.
fn context_for_session(session: &RecordedSession, sample_count: u32) -> *mut VrpContext {
    let ctx = new_context();
    let info = &session.info;
    let c = VrpConfig {
        table_marker_id: info.table_marker.id,
        table_marker_size_m: info.table_marker.size_m as f32,
        head_marker_id: info.head_marker.id,
        head_marker_size_m: info.head_marker.size_m as f32,
        world_from_table_marker: vrp_pose(&info.world_from_table_marker),
        center_eye_from_head_marker: vrp_pose(&info.center_eye_from_head_marker),
        sample_count,
        ..config(ctx)
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &c) }, VrpStatus::Ok);
    let k = info.camera;
    let camera = VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11);
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    ctx
}

/// Feeds a recorded session as Unity would, in replay's order: the VR poses
/// up to each frame's timestamp (and the first one at or after it), then the
/// frame, then `vrp_flush`, so the worker has processed the frame before the
/// next VR pose arrives. Without the flush, how far the VR poses had got when
/// the worker took the frame would depend on thread timing (the head-speed
/// gate looks at the poses around the frame): the flush makes the run
/// deterministic. Stops after the frame that converged, like replay.
fn feed_like_unity(ctx: *mut VrpContext, session: &RecordedSession) {
    let poses = &session.vr_poses;
    let mut next = 0;
    let feed_pose = |i: usize| {
        let p = &poses[i];
        let s = unsafe {
            vrp_feed_vr_pose(
                ctx,
                p.timestamp_us,
                &vrp_pose(&p.world_from_rig),
                &vrp_pose(&p.rig_from_center_eye),
            )
        };
        assert!(
            s == VrpStatus::Ok || s == VrpStatus::CalibrationFailed,
            "{s:?}: {}",
            last_error(ctx)
        );
    };
    let mut next_accel = 0;
    for (i, frame) in session.frames.iter().enumerate() {
        while next < poses.len() && (next == 0 || poses[next - 1].timestamp_us < frame.timestamp_us)
        {
            feed_pose(next);
            next += 1;
        }
        // The accelerometer readings up to the frame (accel.csv, if any), as replay feeds them.
        let readings: Vec<VrpAccelSample> = session.accel[next_accel..]
            .iter()
            .take_while(|a| a.timestamp_us <= frame.timestamp_us)
            .map(|a| VrpAccelSample {
                timestamp_us: a.timestamp_us,
                x: a.camera_cv.x,
                y: a.camera_cv.y,
                z: a.camera_cv.z,
            })
            .collect();
        next_accel += readings.len();
        assert_eq!(
            unsafe { vrp_feed_accel(ctx, readings.as_ptr(), readings.len()) },
            VrpStatus::Ok
        );
        let image = session.load_frame(i).unwrap();
        let s = unsafe {
            vrp_feed_frame(
                ctx,
                image.pixels.as_ptr(),
                image.width,
                image.height,
                image.width as i32,
                VRP_PIXEL_FORMAT_GRAY8,
                frame.timestamp_us,
            )
        };
        assert_eq!(s, VrpStatus::Ok, "{}", last_error(ctx));
        assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
        if status(ctx).state != VrpSessionState::Collecting {
            return;
        }
    }
    while next < poses.len() && status(ctx).state == VrpSessionState::Collecting {
        feed_pose(next);
        next += 1;
    }
}

fn replay_options(sample_count: u32) -> ReplayOptions {
    ReplayOptions {
        method: Method::WorldYaw,
        sample_count: Some(sample_count as usize),
        camera_latency_us: 0,
        level_with_gravity: false,
        // The ABI's own default: stop at the precision targets.
        min_samples: None,
    }
}

#[test]
fn a_live_run_recorded_through_the_abi_replays_to_the_same_bits() {
    let dir = temp_dir("record_replay");
    let mut sim = SimSession::new(Scenario::Pitched, 1280, 720, 8).unwrap();
    sim.write(&dir.join("sim"), 30).unwrap();
    let input = RecordedSession::load(dir.join("sim")).unwrap();
    let samples = input.frames.len() as u32;

    let ctx = context_for_session(&input, samples);
    let recorded = dir.join("recorded");
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&recorded).as_ptr()) },
        VrpStatus::Ok,
        "{}",
        last_error(ctx)
    );
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&dir.join("other")).as_ptr()) },
        VrpStatus::Busy
    );
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    feed_like_unity(ctx, &input);
    let live = transform(ctx);
    let live_result: Option<VrpResult> =
        live.map(|_| get(|p| unsafe { vrp_calibration_result(ctx, p) }));
    let frames: VrpFrameStats = get(|p| unsafe { vrp_frame_stats(ctx, p) });
    assert_eq!(frames.frames_dropped, 0);
    assert_eq!(
        unsafe { vrp_record_stop(ctx) },
        VrpStatus::Ok,
        "{}",
        last_error(ctx)
    );
    let stats: VrpRecordStats = get(|p| unsafe { vrp_record_stats(ctx, p) });
    assert_eq!(stats.recording, 0);
    assert_eq!(stats.frames_received, frames.frames_received);
    assert_eq!(stats.frames_recorded, frames.frames_received);
    assert_eq!(
        (
            stats.frames_dropped,
            stats.frames_out_of_order,
            stats.frames_failed,
            stats.frames_pending
        ),
        (0, 0, 0, 0)
    );
    assert_eq!(stats.vr_poses_dropped, 0);

    let back = RecordedSession::load(&recorded).unwrap();
    assert_eq!(back.frames.len() as u64, stats.frames_recorded);
    assert_eq!(back.vr_poses.len() as u64, stats.vr_poses_recorded);
    // The recorded frames are the fed grey images, bit for bit.
    for i in 0..back.frames.len() {
        assert_eq!(back.frames[i].timestamp_us, input.frames[i].timestamp_us);
        assert_eq!(
            back.load_frame(i).unwrap().pixels,
            input.load_frame(i).unwrap().pixels
        );
    }
    let report = replay(&back, replay_options(samples), |_| {}).unwrap();
    let replayed = report.result.expect("the recording calibrates");
    let (pose, generation) = live.expect("the live run calibrated");
    assert_eq!(generation, 1);
    assert_eq!(bits(&pose), bits(&vrp_pose(&replayed.world_from_rig)));
    let r = live_result.unwrap();
    assert_eq!(r.samples_used as usize, replayed.quality.samples_used);
    assert_eq!(
        r.position_std_error_mm.to_bits(),
        (replayed.quality.position_std_error_mm.unwrap() as f32).to_bits()
    );
    // And it is a calibration, not just a repeatable number.
    let estimate = Pose::from_unity(
        [pose.position.x, pose.position.y, pose.position.z].map(f64::from),
        [
            pose.rotation.x,
            pose.rotation.y,
            pose.rotation.z,
            pose.rotation.w,
        ]
        .map(f64::from),
    )
    .unwrap();
    let (position_m, yaw_rad, _) = sim.errors(&estimate);
    assert!(
        position_m < 0.02 && yaw_rad.abs() < 1f64.to_radians(),
        "{position_m} m, {yaw_rad} rad"
    );
    eprintln!(
        "live = replay after {} of {} frames, {} samples",
        back.frames.len(),
        input.frames.len(),
        r.samples_used
    );
    unsafe { vrp_context_destroy(ctx) };
}

/// A tilted table marker with the accelerometer fed through `vrp_feed_accel`
/// and levelling on: the recording keeps the readings (`accel.csv`), and its
/// replay reproduces the level check and the levelled result bit for bit.
#[test]
fn a_recording_with_accelerometer_replays_the_level_check_and_the_levelling() {
    let dir = temp_dir("record_level");
    let mut sim = SimSession::new(Scenario::TiltedTable, 1280, 720, 5).unwrap();
    sim.write(&dir.join("sim"), 30).unwrap();
    let input = RecordedSession::load(dir.join("sim")).unwrap();
    assert!(!input.accel.is_empty());
    // Fewer than the frames with both markers: the live run stops at the limit.
    let samples = 20;
    let ctx = context_for_session(&input, samples);
    let s = VrpSessionSettings {
        level_with_gravity: 1,
        ..settings(ctx)
    };
    assert_eq!(unsafe { vrp_set_session_settings(ctx, &s) }, VrpStatus::Ok);
    let recorded = dir.join("recorded");
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&recorded).as_ptr()) },
        VrpStatus::Ok
    );
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    feed_like_unity(ctx, &input);
    let live: VrpResult = get(|p| unsafe { vrp_calibration_result(ctx, p) });
    assert_eq!(unsafe { vrp_record_stop(ctx) }, VrpStatus::Ok);
    unsafe { vrp_context_destroy(ctx) };

    assert_eq!(live.has_level_check, 1);
    assert_eq!(live.levelled_with_gravity, 1);
    assert_ne!(live.warnings & VRP_WARNING_TABLE_MARKER_TILTED, 0);
    assert!((live.level_angle_deg as f64 - TILTED_TABLE_DEG).abs() < 0.1);

    let back = RecordedSession::load(&recorded).unwrap();
    let fed = input
        .accel
        .iter()
        .filter(|a| a.timestamp_us <= back.frames.last().unwrap().timestamp_us)
        .count();
    assert_eq!(back.accel.len(), fed, "every reading fed is recorded");
    assert_eq!(back.accel[..], input.accel[..fed]);
    let options = ReplayOptions {
        level_with_gravity: true,
        ..replay_options(samples)
    };
    let replayed = replay(&back, options, |_| {})
        .unwrap()
        .result
        .expect("calibrates");
    let q = &replayed.quality;
    assert_eq!(
        bits(&live.world_from_rig),
        bits(&vrp_pose(&replayed.world_from_rig))
    );
    assert_eq!(
        live.level_angle_deg.to_bits(),
        (q.level_angle_deg.unwrap() as f32).to_bits()
    );
    assert_eq!(live.level_readings as usize, q.level_readings);
    assert!(q.levelled_with_gravity && q.warnings.table_marker_tilted);
    let (head_m, _, _) = sim.errors(&replayed.world_from_rig);
    eprintln!(
        "recorded tilted table: level {:.3}° from {} readings, levelled head error {:.2} mm",
        live.level_angle_deg,
        live.level_readings,
        head_m * 1e3
    );
    assert!(head_m < 0.003, "{head_m}");
}

#[test]
fn recording_is_refused_or_guarded_where_it_would_lie_and_destroy_finishes_it() {
    let dir = temp_dir("record_rules");
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    let ctx = new_context();
    let folder = dir.join("session");
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&folder).as_ptr()) },
        VrpStatus::CameraNotSet
    );
    assert!(!folder.exists(), "nothing is created without a camera");
    let camera = camera_of(&sim);
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    // A folder below a file cannot be created.
    let file = dir.join("a_file");
    std::fs::write(&file, "x").unwrap();
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&file.join("sub")).as_ptr()) },
        VrpStatus::IoError
    );
    assert!(last_error(ctx).contains("a_file"), "{}", last_error(ctx));

    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&folder).as_ptr()) },
        VrpStatus::Ok
    );
    // The camera and the markers session.json describes are frozen; the rest is not.
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    let other = VrpCameraConfig {
        fx: camera.fx + 1.0,
        ..camera
    };
    assert_eq!(unsafe { vrp_set_camera(ctx, &other) }, VrpStatus::Busy);
    assert!(last_error(ctx).contains("recording"), "{}", last_error(ctx));
    let c = config(ctx);
    let moved = VrpConfig {
        table_marker_size_m: 0.2,
        ..c
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &moved) }, VrpStatus::Busy);
    let more = VrpConfig {
        sample_count: 12,
        ..c
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &more) }, VrpStatus::Ok);
    let mut saved = saved_with_result(some_pose());
    saved.config.table_marker.size_m = 0.2;
    let file = dir.join("other_markers.json");
    saved.save(&file).unwrap();
    assert_eq!(
        unsafe { vrp_load(ctx, c_path(&file).as_ptr()) },
        VrpStatus::Busy
    );
    assert!(transform(ctx).is_none());

    let frame = vec![90u8; 64 * 48];
    for t in [10, 20, 15, 30] {
        let s =
            unsafe { vrp_feed_frame(ctx, frame.as_ptr(), 64, 48, 64, VRP_PIXEL_FORMAT_GRAY8, t) };
        assert_eq!(s, VrpStatus::Ok);
    }
    let identity = vrp_pose(&Pose::IDENTITY);
    for t in [0, 11_111] {
        assert_eq!(
            unsafe { vrp_feed_vr_pose(ctx, t, &identity, &identity) },
            VrpStatus::Ok
        );
    }
    // Refused by the session: not recorded either.
    assert_eq!(
        unsafe { vrp_feed_vr_pose(ctx, 5, &identity, &identity) },
        VrpStatus::InvalidArgument
    );
    assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
    let shown = folder.clone();
    unsafe { vrp_context_destroy(ctx) };

    // Destroying the context finished the recording.
    let back = RecordedSession::load(&shown).unwrap();
    let stamps: Vec<i64> = back.frames.iter().map(|f| f.timestamp_us).collect();
    assert_eq!(stamps, [10, 20, 30], "the out-of-order frame is skipped");
    assert_eq!(back.vr_poses.len(), 2);
    assert_eq!(back.load_frame(0).unwrap().pixels, frame);
    assert_eq!(back.info.camera.fx, camera.fx);

    // A folder holding a session is never overwritten.
    let ctx = new_context();
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&shown).as_ptr()) },
        VrpStatus::InvalidArgument
    );
    assert!(
        last_error(ctx).contains("already holds"),
        "{}",
        last_error(ctx)
    );
    let s: VrpRecordStats = get(|p| unsafe { vrp_record_stats(ctx, p) });
    assert_eq!(s.recording, 0);
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn a_frame_that_cannot_be_written_is_counted_and_reported_by_record_stop() {
    let dir = temp_dir("record_io_error");
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    let ctx = new_context();
    assert_eq!(
        unsafe { vrp_set_camera(ctx, &camera_of(&sim)) },
        VrpStatus::Ok
    );
    let folder = dir.join("session");
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&folder).as_ptr()) },
        VrpStatus::Ok
    );
    // The frames folder disappears under the recording (a removed drive, ...).
    std::fs::remove_dir_all(folder.join("frames")).unwrap();
    let frame = vec![0u8; 64 * 48];
    let s = unsafe { vrp_feed_frame(ctx, frame.as_ptr(), 64, 48, 64, VRP_PIXEL_FORMAT_GRAY8, 1) };
    assert_eq!(s, VrpStatus::Ok, "the caller never sees the disk");
    assert_eq!(unsafe { vrp_record_stop(ctx) }, VrpStatus::IoError);
    let e = last_error(ctx);
    assert!(
        e.starts_with("vrp_record_stop: ") && e.contains("000000.png"),
        "{e}"
    );
    let stats: VrpRecordStats = get(|p| unsafe { vrp_record_stats(ctx, p) });
    assert_eq!(
        (
            stats.frames_received,
            stats.frames_failed,
            stats.frames_recorded
        ),
        (1, 1, 0)
    );
    // What could be written is a valid (empty) session.
    let back = RecordedSession::load(&folder).unwrap();
    assert!(back.frames.is_empty());
    // A new recording can start afterwards.
    let again = dir.join("again");
    assert_eq!(
        unsafe { vrp_record_start(ctx, c_path(&again).as_ptr()) },
        VrpStatus::Ok
    );
    assert_eq!(unsafe { vrp_record_stop(ctx) }, VrpStatus::Ok);
    assert_eq!(RecordedSession::load(&again).unwrap().frames.len(), 0);
    unsafe { vrp_context_destroy(ctx) };
}
