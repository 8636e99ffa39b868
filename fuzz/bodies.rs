//! The body of every fuzz target, in one file shared by the cargo-fuzz binaries
//! (fuzz/fuzz_targets/<target>.rs, under libFuzzer and ASan) and by the
//! ordinary test tests/fuzz_corpus.rs, which replays every committed seed
//! (fuzz/corpus/<target>/) and every known crash (fuzz/known-crashes/) through
//! exactly these functions in each `cargo test` run. Each takes the raw bytes
//! libFuzzer hands over.
// Each fuzz binary uses one body: the others are dead code there.
#![allow(dead_code)]

use std::ffi::CString;
use std::io::Write;
use vrparity::ffi::*;

/// The targets, by name (fuzz/Cargo.toml's `[[bin]]`s).
pub const TARGETS: &[&str] = &[
    "abi_sequence",
    "accel_csv",
    "camera_json",
    "frames_csv",
    "image_decode",
    "saved_calibration",
    "session_json",
    "source_string",
    "vr_poses_csv",
];

/// Runs `target`'s body on `data`; false if there is no such target.
pub fn run(target: &str, data: &[u8]) -> bool {
    match target {
        "abi_sequence" => abi_sequence::run(data),
        "accel_csv" => session::parse_with(session::Replace::AccelCsv, data),
        "camera_json" => camera_json(data),
        "frames_csv" => session::parse_with(session::Replace::FramesCsv, data),
        "image_decode" => image_decode(data),
        "saved_calibration" => saved_calibration(data),
        "session_json" => session::parse_with(session::Replace::SessionJson, data),
        "source_string" => source_string(data),
        "vr_poses_csv" => session::parse_with(session::Replace::VrPosesCsv, data),
        _ => return false,
    }
    true
}

/// `load_intrinsics` (`?intrinsics=<file>`, `vrparity detect --camera`) of
/// the bytes as a file: our JSON, a session.json, or anything else (handed to
/// OpenCV's FileStorage). What loads is within the physical ranges.
pub fn camera_json(data: &[u8]) {
    let mut file = tempfile::NamedTempFile::new().expect("temporary file");
    file.write_all(data).expect("write");
    if let Ok(k) = vrparity::camera::intrinsics_file::load_intrinsics(file.path()) {
        assert!(k.validate().is_ok());
        assert!((1..=16_384).contains(&k.width) && (1..=16_384).contains(&k.height));
    }
}

/// Frame and photo decoding (PNG and JPEG, by content), bounded by the side
/// and allocation limits; once more as a session frame that must be 64x48.
/// Whatever decodes has the size it says.
pub fn image_decode(data: &[u8]) {
    use vrparity::camera::decode_image;
    if let Ok(image) = decode_image(data, "fuzz", None) {
        assert_eq!(
            image.pixels.len(),
            image.width as usize * image.height as usize
        );
        assert!(image.width <= 16_384 && image.height <= 16_384);
    }
    if let Ok(image) = decode_image(data, "fuzz", Some((64, 48))) {
        assert_eq!((image.width, image.height), (64, 48));
    }
}

/// `vrp_load` of the bytes as a calibration file, on one context (and
/// `SavedCalibration::from_json`): only the documented statuses, and a
/// refused file changes nothing.
pub fn saved_calibration(data: &[u8]) {
    let _ = std::str::from_utf8(data).map(vrparity::calibration::SavedCalibration::from_json);
    let mut file = tempfile::NamedTempFile::new().expect("temporary file");
    file.write_all(data).expect("write");
    let path = CString::new(file.path().to_str().expect("UTF-8 path")).expect("no NUL");
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let mut before = std::mem::MaybeUninit::<VrpConfig>::uninit();
    assert_eq!(
        unsafe { vrp_get_config(ctx, before.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let status = unsafe { vrp_load(ctx, path.as_ptr()) };
    assert!(
        matches!(
            status,
            VrpStatus::Ok | VrpStatus::IoError | VrpStatus::BadFile | VrpStatus::InvalidConfig
        ),
        "vrp_load: {status:?}"
    );
    if status != VrpStatus::Ok {
        let mut after = std::mem::MaybeUninit::<VrpConfig>::uninit();
        assert_eq!(
            unsafe { vrp_get_config(ctx, after.as_mut_ptr()) },
            VrpStatus::Ok
        );
        assert_eq!(unsafe { before.assume_init() }, unsafe {
            after.assume_init()
        });
    }
    unsafe { vrp_context_destroy(ctx) };
}

/// Source strings: `SourceSpec::parse`, then `vrp_open_source` and
/// `vrp_close_source` with the same string: documented statuses only.
pub fn source_string(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = vrparity::camera::source::SourceSpec::parse(text);
    let Ok(source) = CString::new(text) else {
        return;
    };
    let mut ctx = std::ptr::null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let status = unsafe { vrp_open_source(ctx, source.as_ptr()) };
    assert!(
        matches!(
            status,
            VrpStatus::Ok
                | VrpStatus::InvalidArgument
                | VrpStatus::NotSupported
                | VrpStatus::IoError
                | VrpStatus::BadFile
                | VrpStatus::InvalidConfig
                | VrpStatus::CameraNotSet
        ),
        "vrp_open_source({text:?}): {status:?}"
    );
    assert_eq!(unsafe { vrp_close_source(ctx) }, VrpStatus::Ok);
    unsafe { vrp_context_destroy(ctx) };
}

/// A valid session whose one file is replaced by the bytes, parsed as
/// `RecordedSession::load` parses: errors, never a panic, a hang or a
/// blow-up; what is accepted is within the documented bounds.
pub mod session {
    use vrparity::calibration::CalibrationConfig;
    use vrparity::camera::recorded::{SessionInfo, ACCEL_HEADER, FRAMES_HEADER, VR_POSES_HEADER};
    use vrparity::camera::{RecordedSession, SessionTexts};
    use vrparity::geometry::CameraIntrinsics;
    use vrparity::vision::Dictionary;

    pub enum Replace {
        SessionJson,
        FramesCsv,
        VrPosesCsv,
        AccelCsv,
    }

    pub fn parse_with(which: Replace, data: &[u8]) {
        let Ok(text) = std::str::from_utf8(data) else {
            return; // the readers refuse non-UTF-8 before parsing
        };
        let info = SessionInfo::new(
            CameraIntrinsics::d435i_like(64, 48),
            Dictionary::default(),
            &CalibrationConfig::default(),
        );
        let session_json = serde_json::to_string_pretty(&info).expect("plain data serialises");
        let frames = format!("{FRAMES_HEADER}\n0,frames/000000.png\n");
        let identity = "0,0,0,0,0,0,1";
        let poses =
            format!("{VR_POSES_HEADER}\n0,{identity},{identity}\n10,{identity},{identity}\n");
        let accel = format!("{ACCEL_HEADER}\n0,0,-9.8,0\n");
        let mut texts = SessionTexts {
            session_json: &session_json,
            frames_csv: &frames,
            vr_poses_csv: &poses,
            accel_csv: Some(&accel),
        };
        match which {
            Replace::SessionJson => texts.session_json = text,
            Replace::FramesCsv => texts.frames_csv = text,
            Replace::VrPosesCsv => texts.vr_poses_csv = text,
            Replace::AccelCsv => texts.accel_csv = Some(text),
        }
        if let Ok(session) = RecordedSession::parse("/nonexistent-fuzz-session", texts) {
            let m = vrparity::calibration::MAX_POSITION_M;
            for p in &session.vr_poses {
                for pose in [&p.world_from_rig, &p.rig_from_center_eye] {
                    assert!(pose.is_finite());
                    assert!(pose.position_array().iter().all(|v| v.abs() <= m));
                }
            }
            assert!(session
                .frames
                .windows(2)
                .all(|w| w[0].timestamp_us <= w[1].timestamp_us));
            // Frames are files: none exists here, and that is an error, not a crash.
            if !session.frames.is_empty() {
                assert!(session.load_frame(0).is_err());
            }
        }
    }
}

/// Arbitrary sequences of ABI calls with arbitrary arguments on one context
/// (NULLs included): every call returns a documented status (never PANIC or
/// INTERNAL), and nothing crashes, leaks or reads out of bounds (ASan). The
/// bytes become calls as libfuzzer-sys turns bytes into a typed input
/// (`arbitrary_take_rest`, too short an input is skipped).
pub mod abi_sequence {
    use arbitrary::{Arbitrary, Unstructured};
    use std::ptr::{null, null_mut};
    use vrparity::ffi::*;

    #[derive(Arbitrary, Debug)]
    pub struct Pose {
        p: [f32; 3],
        q: [f32; 4],
    }

    impl Pose {
        fn abi(&self) -> VrpPose {
            VrpPose {
                position: VrpVec3 {
                    x: self.p[0],
                    y: self.p[1],
                    z: self.p[2],
                },
                rotation: VrpQuat {
                    x: self.q[0],
                    y: self.q[1],
                    z: self.q[2],
                    w: self.q[3],
                },
            }
        }
    }

    #[derive(Arbitrary, Debug)]
    pub enum Call {
        SetConfig {
            table_id: i32,
            table_size: f32,
            head_id: i32,
            head_size: f32,
            table: Pose,
            method: u32,
            samples: u32,
        },
        SetSettings {
            values: [f64; 6],
            min_samples: u32,
            timeout_us: i64,
            latency_us: i64,
            flags: [u32; 3],
        },
        FeedVrPose {
            t: i64,
            rig: Pose,
            eye: Pose,
            null: bool,
        },
        FeedObservation {
            t: i64,
            table: Pose,
            head: Pose,
        },
        FeedObservationCv {
            t: i64,
            rvec: [f64; 6],
            tvec: [f64; 6],
        },
        FeedAccel {
            t: i64,
            xyz: [f64; 3],
            count: u8,
        },
        Begin,
        Cancel,
        Status,
        Result,
        Transform,
        SetCamera {
            width: u16,
            height: u16,
            k: [f64; 4],
            distortion: [f64; 5],
            dictionary: u32,
        },
        FeedFrame {
            width: u8,
            height: u8,
            stride: i16,
            format: u32,
            t: i64,
            fill: u8,
        },
        Detections {
            len: u8,
        },
        Stats,
        Flush {
            ms: u8,
        },
        Save,
        Load {
            bytes: Vec<u8>,
        },
        LastError {
            len: u8,
        },
        Details,
    }

    pub fn run(data: &[u8]) {
        if data.len() < <Vec<Call> as Arbitrary>::size_hint(0).0 {
            return;
        }
        let Ok(calls) = Vec::<Call>::arbitrary_take_rest(Unstructured::new(data)) else {
            return;
        };
        calls_on_one_context(&calls);
    }

    fn calls_on_one_context(calls: &[Call]) {
        let dir = tempfile::tempdir().expect("temporary folder");
        let file = std::ffi::CString::new(dir.path().join("c.json").to_str().unwrap()).unwrap();
        let mut ctx = null_mut();
        assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
        for call in calls.iter().take(64) {
            let status = unsafe { one_call(ctx, call, dir.path(), &file) };
            assert!(
                !matches!(status, VrpStatus::Panic | VrpStatus::Internal),
                "{call:?}: {status:?}"
            );
        }
        unsafe { vrp_context_destroy(ctx) };
    }

    /// # Safety
    /// `ctx` is a live context.
    unsafe fn one_call(
        ctx: *mut VrpContext,
        call: &Call,
        dir: &std::path::Path,
        file: &std::ffi::CStr,
    ) -> VrpStatus {
        match call {
            Call::SetConfig {
                table_id,
                table_size,
                head_id,
                head_size,
                table,
                method,
                samples,
            } => {
                let mut c = std::mem::MaybeUninit::<VrpConfig>::uninit();
                vrp_config_default(c.as_mut_ptr());
                let mut c = c.assume_init();
                c.table_marker_id = *table_id;
                c.table_marker_size_m = *table_size;
                c.head_marker_id = *head_id;
                c.head_marker_size_m = *head_size;
                c.world_from_table_marker = table.abi();
                c.method = *method;
                c.sample_count = *samples % 2000;
                vrp_set_config(ctx, &c)
            }
            Call::SetSettings {
                values,
                min_samples,
                timeout_us,
                latency_us,
                flags,
            } => {
                let mut s = std::mem::MaybeUninit::<VrpSessionSettings>::uninit();
                vrp_session_settings_default(s.as_mut_ptr());
                let mut s = s.assume_init();
                s.max_reprojection_error_px = values[0];
                s.min_marker_width_px = values[1];
                s.max_head_speed_m_s = values[2];
                s.max_head_angular_speed_deg_s = values[3];
                s.target_position_std_error_mm = values[4];
                s.target_yaw_std_error_deg = values[5];
                s.min_samples = *min_samples;
                s.timeout_us = *timeout_us;
                s.camera_latency_us = *latency_us;
                s.reject_ambiguous = flags[0];
                s.level_with_gravity = flags[1];
                s.reserved = flags[2];
                vrp_set_session_settings(ctx, &s)
            }
            Call::FeedVrPose {
                t,
                rig,
                eye,
                null: n,
            } => {
                let (r, e) = (rig.abi(), eye.abi());
                vrp_feed_vr_pose(ctx, *t, if *n { null() } else { &r }, &e)
            }
            Call::FeedObservation { t, table, head } => {
                vrp_feed_observation(ctx, *t, &table.abi(), &head.abi())
            }
            Call::FeedObservationCv { t, rvec, tvec } => {
                let table = VrpCvPose {
                    rvec: [rvec[0], rvec[1], rvec[2]],
                    tvec: [tvec[0], tvec[1], tvec[2]],
                };
                let head = VrpCvPose {
                    rvec: [rvec[3], rvec[4], rvec[5]],
                    tvec: [tvec[3], tvec[4], tvec[5]],
                };
                vrp_feed_observation_opencv(ctx, *t, &table, &head)
            }
            Call::FeedAccel { t, xyz, count } => {
                let r = VrpAccelSample {
                    timestamp_us: *t,
                    x: xyz[0],
                    y: xyz[1],
                    z: xyz[2],
                };
                let readings = vec![r; usize::from(*count % 8)];
                let p = if readings.is_empty() {
                    null()
                } else {
                    readings.as_ptr()
                };
                vrp_feed_accel(ctx, p, readings.len())
            }
            Call::Begin => vrp_calibration_begin(ctx),
            Call::Cancel => vrp_calibration_cancel(ctx),
            Call::Status => {
                let mut out = std::mem::MaybeUninit::<VrpStatusInfo>::uninit();
                vrp_calibration_status(ctx, out.as_mut_ptr())
            }
            Call::Result => {
                let mut out = std::mem::MaybeUninit::<VrpResult>::uninit();
                vrp_calibration_result(ctx, out.as_mut_ptr())
            }
            Call::Transform => {
                let mut out = std::mem::MaybeUninit::<VrpPose>::uninit();
                let mut generation = 0;
                vrp_get_transform(ctx, out.as_mut_ptr(), &mut generation)
            }
            Call::SetCamera {
                width,
                height,
                k,
                distortion,
                dictionary,
            } => {
                let c = VrpCameraConfig {
                    width: u32::from(*width),
                    height: u32::from(*height),
                    fx: k[0],
                    fy: k[1],
                    cx: k[2],
                    cy: k[3],
                    distortion: *distortion,
                    dictionary: *dictionary,
                };
                vrp_set_camera(ctx, &c)
            }
            Call::FeedFrame {
                width,
                height,
                stride,
                format,
                t,
                fill,
            } => {
                // The buffer is exactly what the arguments describe when
                // they are consistent; ASan catches any read beyond it.
                let (w, h) = (usize::from(*width), usize::from(*height));
                let bytes = (stride.unsigned_abs() as usize).max(w * 4) * h;
                let pixels = vec![*fill; bytes.max(1)];
                vrp_feed_frame(
                    ctx,
                    pixels.as_ptr(),
                    u32::from(*width),
                    u32::from(*height),
                    i32::from(*stride),
                    *format,
                    *t,
                )
            }
            Call::Detections { len } => {
                let mut out = vec![std::mem::zeroed::<VrpDetection>(); usize::from(*len % 8)];
                let (mut n, mut ts) = (0usize, 0i64);
                let p = if out.is_empty() {
                    null_mut()
                } else {
                    out.as_mut_ptr()
                };
                vrp_get_detections(ctx, p, out.len(), &mut n, &mut ts)
            }
            Call::Stats => {
                let mut out = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
                vrp_frame_stats(ctx, out.as_mut_ptr())
            }
            Call::Flush { ms } => vrp_flush(ctx, u32::from(*ms % 20)),
            Call::Save => vrp_save(ctx, file.as_ptr()),
            Call::Load { bytes } => {
                let _ = std::fs::write(dir.join("l.json"), bytes);
                let path = std::ffi::CString::new(dir.join("l.json").to_str().unwrap()).unwrap();
                vrp_load(ctx, path.as_ptr())
            }
            Call::LastError { len } => {
                let mut buf = vec![0 as std::ffi::c_char; usize::from(*len)];
                let mut needed = 0usize;
                let p = if buf.is_empty() {
                    null_mut()
                } else {
                    buf.as_mut_ptr()
                };
                vrp_last_error(ctx, p, buf.len(), &mut needed)
            }
            Call::Details => {
                let mut out = std::mem::MaybeUninit::<VrpStatusDetails>::uninit();
                vrp_calibration_status_details(ctx, out.as_mut_ptr())
            }
        }
    }
}
