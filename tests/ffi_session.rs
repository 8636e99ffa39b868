//! The session side of the C ABI: settings, detailed status, save/load and
//! recording, through the exported functions only.

use std::ffi::{CStr, CString};
use std::mem::MaybeUninit;
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};
use vrparity::calibration::{
    CalibrationConfig, CalibrationResult, Method, Quality, QualityWarnings, SavedCalibration,
};
use vrparity::ffi::*;
use vrparity::geometry::Pose;
use vrparity::synth::session::{Scenario, SimSession};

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
    let [x, y, z] = p.position_array().map(|v| v as f32);
    let [qx, qy, qz, qw] = p.rotation_xyzw().map(|v| v as f32);
    VrpPose {
        position: VrpVec3 { x, y, z },
        rotation: VrpQuat {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        },
    }
}

fn bits(p: &VrpPose) -> [u32; 7] {
    let (t, q) = (p.position, p.rotation);
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w].map(f32::to_bits)
}

fn camera_of(sim: &SimSession) -> VrpCameraConfig {
    let k = sim.scene.intrinsics;
    VrpCameraConfig {
        width: k.width,
        height: k.height,
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
        distortion: k.distortion,
        dictionary: VRP_DICTIONARY_APRILTAG_36H11,
    }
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
            position_std_error_mm: 0.31,
            yaw_std_error_deg: 0.04,
            warnings: QualityWarnings {
                large_tilt_discarded: true,
                precision_not_reached: false,
                many_outliers: true,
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
        VRP_WARNING_LARGE_TILT_DISCARDED | VRP_WARNING_MANY_OUTLIERS
    );
    assert_eq!((result.samples_used, result.samples_rejected), (20, 1));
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
        timeout_us: 100_000,
        ..settings(ctx)
    };
    assert_eq!(unsafe { vrp_set_session_settings(ctx, &s) }, VrpStatus::Ok);
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    let d = details(ctx);
    assert_eq!(d.rejected, VrpRejectionCounts::default());
    assert_eq!(d.has_std_errors, 0);
    assert!(d.position_std_error_mm.is_nan() && d.yaw_std_error_deg.is_nan());
    assert_eq!(d.failure_reason, VrpFailureReason::None);

    let blank = vec![200u8; 64 * 48];
    let feed = |t: i64| {
        let s =
            unsafe { vrp_feed_frame(ctx, blank.as_ptr(), 64, 48, 64, VRP_PIXEL_FORMAT_GRAY8, t) };
        assert_eq!(s, VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
    };
    for t in [0, 50_000, 100_000] {
        feed(t);
    }
    assert_eq!(details(ctx).rejected.table_marker_not_seen, 3);
    assert_eq!(status(ctx).state, VrpSessionState::Collecting);
    feed(150_000);
    let d = details(ctx);
    assert_eq!(d.rejected.table_marker_not_seen, 4);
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
