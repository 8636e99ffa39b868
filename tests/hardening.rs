//! Issue 16's reproductions for the readers, the core and the ABI: each test
//! names its finding and failed before the fix (see the commit messages).

use std::fs;
use std::path::{Path, PathBuf};
use std::ptr::null_mut;
use vrparity::calibration::{CalibrationConfig, CalibrationSession, SessionState};
use vrparity::camera::recorded::{SessionInfo, FRAMES_HEADER, VR_POSES_HEADER};
use vrparity::camera::{write_png, GrayImage, RecordedSession};
use vrparity::ffi::*;
use vrparity::geometry::{CameraIntrinsics, Pose};
use vrparity::vision::Dictionary;

const W: u32 = 64;
const H: u32 = 48;

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("vrparity-hardening-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(dir.join("frames")).unwrap();
    dir
}

fn info() -> SessionInfo {
    SessionInfo::new(
        CameraIntrinsics::d435i_like(W, H),
        Dictionary::default(),
        &CalibrationConfig::default(),
    )
}

const IDENTITY_POSE: &str = "0,0,0,0,0,0,1";

/// A small valid session: one frame, two VR poses.
fn write_session(dir: &Path) {
    fs::write(
        dir.join("session.json"),
        serde_json::to_string_pretty(&info()).unwrap(),
    )
    .unwrap();
    write_png(&GrayImage::new(W, H), dir.join("frames/000000.png")).unwrap();
    fs::write(
        dir.join("frames.csv"),
        format!("{FRAMES_HEADER}\n1000,frames/000000.png\n"),
    )
    .unwrap();
    fs::write(
        dir.join("vr_poses.csv"),
        format!("{VR_POSES_HEADER}\n0,{IDENTITY_POSE},{IDENTITY_POSE}\n2000,{IDENTITY_POSE},{IDENTITY_POSE}\n"),
    )
    .unwrap();
}

fn load_err(dir: &Path) -> String {
    RecordedSession::load(dir).map(|_| ()).unwrap_err()
}

#[test]
fn the_small_session_loads() {
    let dir = temp_dir("valid");
    write_session(&dir);
    let s = RecordedSession::load(&dir).unwrap();
    assert_eq!(s.load_frame(0).unwrap().width, W);
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 4: a FIFO in place of session.json, frames.csv or a frame blocked
/// forever; finding 3: session.json symlinked to /dev/zero grew to 18.5 GB.
#[cfg(unix)]
#[test]
fn fifos_and_devices_are_refused_without_blocking() {
    let fifo = |p: &Path| {
        let _ = fs::remove_file(p);
        assert!(std::process::Command::new("mkfifo")
            .arg(p)
            .status()
            .unwrap()
            .success());
    };
    for name in ["session.json", "frames.csv", "vr_poses.csv", "accel.csv"] {
        let dir = temp_dir(&format!("fifo-{name}"));
        write_session(&dir);
        fifo(&dir.join(name));
        let err = load_err(&dir);
        assert!(
            err.contains(name) && err.contains("not a regular file"),
            "{name}: {err}"
        );
        fs::remove_file(dir.join(name)).unwrap();
        std::os::unix::fs::symlink("/dev/zero", dir.join(name)).unwrap();
        let err = load_err(&dir);
        assert!(
            err.contains(name) && err.contains("not a regular file"),
            "{name}: {err}"
        );
        fs::remove_dir_all(dir).unwrap();
    }
    let dir = temp_dir("fifo-frame");
    write_session(&dir);
    fifo(&dir.join("frames/000000.png"));
    let s = RecordedSession::load(&dir).unwrap();
    let err = s.load_frame(0).unwrap_err();
    assert!(
        err.contains("000000.png") && err.contains("not a regular file"),
        "{err}"
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 3: a sparse 1 GiB CSV is refused from its size, not read.
#[test]
fn huge_files_are_refused_from_their_size() {
    let dir = temp_dir("huge");
    write_session(&dir);
    fs::OpenOptions::new()
        .append(true)
        .open(dir.join("vr_poses.csv"))
        .unwrap()
        .set_len(1 << 30)
        .unwrap();
    let err = load_err(&dir);
    assert!(
        err.contains("vr_poses.csv") && err.contains("bytes allowed"),
        "{err}"
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 3: frames were decoded before their size was compared with the
/// session's camera. The first 200 bytes of a 4000x4000 PNG: refused from
/// the header, naming both sizes (before: decoded first, so a decode error).
#[test]
fn a_frame_declaring_another_size_is_refused_before_decoding() {
    let dir = temp_dir("declared");
    write_session(&dir);
    // The start of a 4000x4000 PNG: its header and the beginning of the data.
    let mut header = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut header, 4000, 4000);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&vec![0u8; 4000 * 4000]).unwrap();
    }
    header.truncate(200);
    fs::write(dir.join("frames/000000.png"), &header).unwrap();
    let err = RecordedSession::load(&dir)
        .unwrap()
        .load_frame(0)
        .unwrap_err();
    assert!(
        err.contains("image is 4000x4000, but session.json says the camera is 64x48"),
        "{err}"
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 10: a UTF-8 byte-order mark made the header differ invisibly.
#[test]
fn byte_order_marks_are_accepted() {
    let dir = temp_dir("bom");
    write_session(&dir);
    for name in ["session.json", "frames.csv", "vr_poses.csv"] {
        let text = fs::read_to_string(dir.join(name)).unwrap();
        fs::write(dir.join(name), format!("\u{feff}{text}")).unwrap();
    }
    RecordedSession::load(&dir).unwrap();
    // Any other invisible difference is shown escaped.
    let text = fs::read_to_string(dir.join("frames.csv")).unwrap();
    fs::write(
        dir.join("frames.csv"),
        text.replacen("timestamp_us", "timestamp_us\u{200b}", 1),
    )
    .unwrap();
    let err = load_err(&dir);
    assert!(err.contains("\\u{200b}"), "{err}");
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 10: an empty file field reported "Is a directory" without the line.
#[test]
fn an_empty_frame_file_field_names_the_line() {
    let dir = temp_dir("empty-field");
    write_session(&dir);
    fs::write(
        dir.join("frames.csv"),
        format!("{FRAMES_HEADER}\n1000,frames/000000.png\n2000, \n"),
    )
    .unwrap();
    let err = load_err(&dir);
    assert!(
        err.contains("frames.csv:3") && err.contains("file field is empty"),
        "{err}"
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 10: a broken accel.csv link was treated as no accelerometer.
#[cfg(unix)]
#[test]
fn a_broken_accel_link_is_an_error() {
    let dir = temp_dir("accel-link");
    write_session(&dir);
    std::os::unix::fs::symlink("missing.csv", dir.join("accel.csv")).unwrap();
    let err = load_err(&dir);
    assert!(
        err.contains("accel.csv") && err.contains("cannot read"),
        "{err}"
    );
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 5: `world_from_table_marker.position = [1e308, …]` converged to
/// null positions; eye positions of 1e300 likewise. Refused, naming the field
/// and printing the number short.
#[test]
fn absurd_positions_in_a_session_are_refused_naming_the_field() {
    let dir = temp_dir("absurd");
    write_session(&dir);
    let mut json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("session.json")).unwrap()).unwrap();
    json["world_from_table_marker"]["position"] = serde_json::json!([1e308, 0.0, 0.0]);
    fs::write(dir.join("session.json"), json.to_string()).unwrap();
    let err = load_err(&dir);
    assert!(
        err.contains("world_from_table_marker.position has 1e308"),
        "{err}"
    );
    assert!(err.len() < 300, "{err}");

    write_session(&dir);
    fs::write(
        dir.join("vr_poses.csv"),
        format!("{VR_POSES_HEADER}\n0,{IDENTITY_POSE},1e300,0,0,0,0,0,1\n"),
    )
    .unwrap();
    let err = load_err(&dir);
    assert!(
        err.contains("vr_poses.csv:2") && err.contains("eye_px = 1e300"),
        "{err}"
    );

    // Intrinsics out of any camera's range.
    write_session(&dir);
    let mut json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("session.json")).unwrap()).unwrap();
    json["camera"]["fx"] = serde_json::json!(1e300);
    fs::write(dir.join("session.json"), json.to_string()).unwrap();
    let err = load_err(&dir);
    assert!(err.contains("fx = 1e300"), "{err}");
    fs::remove_dir_all(dir).unwrap();
}

/// Finding 6: `b.timestamp_us - a.timestamp_us` wrapped, so two VR poses
/// ~1.8e19 µs apart looked 1 µs apart (release) or panicked (debug): an
/// observation between them was paired. Now the gap is a gap.
#[test]
fn no_pairing_across_an_overflowing_gap() {
    let mut config = CalibrationConfig {
        sample_count: 1,
        ..CalibrationConfig::default()
    };
    config.convergence.min_samples = 1;
    let mut s = CalibrationSession::new(config);
    s.begin().unwrap();
    let eye = Pose::IDENTITY;
    s.feed_vr_pose(i64::MIN, Pose::IDENTITY, eye).unwrap();
    s.feed_vr_pose(i64::MAX, Pose::IDENTITY, eye).unwrap();
    for t in [i64::MIN + 1, 0, i64::MAX - 1] {
        assert!(s.vr_pose_at(t).is_none(), "{t}");
        assert!(s.head_speed_at(t).is_none(), "{t}");
    }
    let table = Pose::from_unity([0.0, 0.0, 2.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
    let head = Pose::from_unity([0.0, 0.3, 1.5], [0.0, 1.0, 0.0, 0.0]).unwrap();
    assert!(s.feed_observation(0, table, head).unwrap().is_none());
    assert_eq!(s.status().state, SessionState::Collecting);
    assert!(s.samples().is_empty());

    // With a latency, INT64_MIN − latency must not wrap either.
    let mut config = CalibrationConfig {
        camera_latency_us: 50_000,
        ..CalibrationConfig::default()
    };
    config.convergence.min_samples = 1;
    let mut s = CalibrationSession::new(config);
    s.begin().unwrap();
    s.feed_vr_pose(i64::MIN, Pose::IDENTITY, eye).unwrap();
    s.feed_observation(i64::MIN, table, head).unwrap();
    s.feed_vr_pose(i64::MAX, Pose::IDENTITY, eye).unwrap();
    s.feed_observation(i64::MAX, table, head).unwrap();
    assert!(s.samples().is_empty());
}

fn new_context() -> *mut VrpContext {
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    ctx
}

/// Finding 5 at the ABI: a table marker at 3e38 m "converged".
#[test]
fn absurd_positions_at_the_abi_are_refused() {
    let ctx = new_context();
    let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
    assert_eq!(
        unsafe { vrp_config_default(config.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let mut config = unsafe { config.assume_init() };
    config.world_from_table_marker.position.x = 3e38;
    assert_eq!(
        unsafe { vrp_set_config(ctx, &config) },
        VrpStatus::InvalidArgument
    );
    let pose = VrpPose {
        position: VrpVec3 {
            x: 0.0,
            y: 1e30,
            z: 0.0,
        },
        rotation: VrpQuat {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
    };
    let identity = VrpPose {
        position: VrpVec3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        ..pose
    };
    assert_eq!(
        unsafe { vrp_feed_vr_pose(ctx, 0, &identity, &pose) },
        VrpStatus::InvalidArgument
    );
    unsafe { vrp_context_destroy(ctx) };
}

/// Finding 10: `VrpSessionSettings.reserved = 1` was accepted.
#[test]
fn a_nonzero_reserved_field_is_refused() {
    let ctx = new_context();
    let mut settings = std::mem::MaybeUninit::<VrpSessionSettings>::uninit();
    assert_eq!(
        unsafe { vrp_session_settings_default(settings.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let mut settings = unsafe { settings.assume_init() };
    settings.reserved = 1;
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &settings) },
        VrpStatus::InvalidArgument
    );
    unsafe { vrp_context_destroy(ctx) };
}

fn last_error(ctx: *mut VrpContext) -> String {
    let mut buf = vec![0 as std::ffi::c_char; 1024];
    let mut needed = 0usize;
    assert_eq!(
        unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), &mut needed) },
        VrpStatus::Ok
    );
    unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// Finding 5 for thresholds: `VrpSessionSettings` took any finite,
/// non-negative number (a head-speed gate of 1e300 m/s, a day-long timeout
/// times 10^8). Each beyond its physical range is INVALID_CONFIG, the
/// message names the field and prints the number short, the old settings stay.
#[test]
fn thresholds_at_the_abi_are_bounded_naming_the_field() {
    let ctx = new_context();
    let mut s = std::mem::MaybeUninit::<VrpSessionSettings>::uninit();
    assert_eq!(
        unsafe { vrp_session_settings_default(s.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let good = unsafe { s.assume_init() };
    type Edit = fn(&mut VrpSessionSettings);
    let cases: [(&str, Edit); 7] = [
        ("gates.max_reprojection_error_px = 1e300", |s| {
            s.max_reprojection_error_px = 1e300
        }),
        ("gates.min_marker_width_px = 16385.0", |s| {
            s.min_marker_width_px = 16_385.0
        }),
        ("gates.max_head_speed_m_s = 1e300", |s| {
            s.max_head_speed_m_s = 1e300
        }),
        ("gates.max_head_angular_speed_deg_s = 1e20", |s| {
            s.max_head_angular_speed_deg_s = 1e20
        }),
        ("convergence.target_position_std_error_mm = 1e308", |s| {
            s.target_position_std_error_mm = 1e308
        }),
        ("convergence.target_yaw_std_error_deg = 360.0", |s| {
            s.target_yaw_std_error_deg = 360.0
        }),
        ("convergence.timeout_us = 9223372036854775807", |s| {
            s.timeout_us = i64::MAX
        }),
    ];
    for (needle, edit) in cases {
        let mut bad = good;
        edit(&mut bad);
        assert_eq!(
            unsafe { vrp_set_session_settings(ctx, &bad) },
            VrpStatus::InvalidConfig,
            "{needle}"
        );
        let e = last_error(ctx);
        assert!(e.contains(needle) && e.len() < 300, "{needle}: {e}");
        let mut now = std::mem::MaybeUninit::<VrpSessionSettings>::uninit();
        assert_eq!(
            unsafe { vrp_get_session_settings(ctx, now.as_mut_ptr()) },
            VrpStatus::Ok
        );
        assert_eq!(unsafe { now.assume_init() }, good, "{needle}");
    }
    // The ends of the ranges are settings.
    let edge = VrpSessionSettings {
        max_reprojection_error_px: 100.0,
        min_marker_width_px: 16_384.0,
        max_head_speed_m_s: 100.0,
        max_head_angular_speed_deg_s: 10_000.0,
        target_position_std_error_mm: 0.0,
        target_yaw_std_error_deg: 180.0,
        timeout_us: 86_400_000_000,
        ..good
    };
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &edge) },
        VrpStatus::Ok
    );
    unsafe { vrp_context_destroy(ctx) };
}
