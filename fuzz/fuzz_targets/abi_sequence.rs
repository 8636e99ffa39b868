#![no_main]
//! Arbitrary sequences of ABI calls with arbitrary arguments on one context
//! (NULLs included): every call returns a documented status (never PANIC or
//! INTERNAL), and nothing crashes, leaks or reads out of bounds (ASan).
use libfuzzer_sys::arbitrary::{self, Arbitrary};
use libfuzzer_sys::fuzz_target;
use std::ptr::{null, null_mut};
use vrparity::ffi::*;

#[derive(Arbitrary, Debug)]
struct Pose {
    p: [f32; 3],
    q: [f32; 4],
}

impl Pose {
    fn abi(&self) -> VrpPose {
        VrpPose {
            position: VrpVec3 { x: self.p[0], y: self.p[1], z: self.p[2] },
            rotation: VrpQuat { x: self.q[0], y: self.q[1], z: self.q[2], w: self.q[3] },
        }
    }
}

#[derive(Arbitrary, Debug)]
enum Call {
    SetConfig { table_id: i32, table_size: f32, head_id: i32, head_size: f32, table: Pose, method: u32, samples: u32 },
    SetSettings { values: [f64; 6], min_samples: u32, timeout_us: i64, latency_us: i64, flags: [u32; 3] },
    FeedVrPose { t: i64, rig: Pose, eye: Pose, null: bool },
    FeedObservation { t: i64, table: Pose, head: Pose },
    FeedObservationCv { t: i64, rvec: [f64; 6], tvec: [f64; 6] },
    FeedAccel { t: i64, xyz: [f64; 3], count: u8 },
    Begin,
    Cancel,
    Status,
    Result,
    Transform,
    SetCamera { width: u16, height: u16, k: [f64; 4], distortion: [f64; 5], dictionary: u32 },
    FeedFrame { width: u8, height: u8, stride: i16, format: u32, t: i64, fill: u8 },
    Detections { len: u8 },
    Stats,
    Flush { ms: u8 },
    Save,
    Load { bytes: Vec<u8> },
    LastError { len: u8 },
    Details,
}

fn ok(status: VrpStatus, call: &Call) {
    assert!(
        !matches!(status, VrpStatus::Panic | VrpStatus::Internal),
        "{call:?}: {status:?}"
    );
}

fuzz_target!(|calls: Vec<Call>| {
    let dir = tempfile::tempdir().expect("temporary folder");
    let file = std::ffi::CString::new(dir.path().join("c.json").to_str().unwrap()).unwrap();
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    for call in calls.iter().take(64) {
        let s = unsafe {
            match call {
                Call::SetConfig { table_id, table_size, head_id, head_size, table, method, samples } => {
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
                Call::SetSettings { values, min_samples, timeout_us, latency_us, flags } => {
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
                Call::FeedVrPose { t, rig, eye, null: n } => {
                    let (r, e) = (rig.abi(), eye.abi());
                    vrp_feed_vr_pose(ctx, *t, if *n { null() } else { &r }, &e)
                }
                Call::FeedObservation { t, table, head } => {
                    vrp_feed_observation(ctx, *t, &table.abi(), &head.abi())
                }
                Call::FeedObservationCv { t, rvec, tvec } => {
                    let table = VrpCvPose { rvec: [rvec[0], rvec[1], rvec[2]], tvec: [tvec[0], tvec[1], tvec[2]] };
                    let head = VrpCvPose { rvec: [rvec[3], rvec[4], rvec[5]], tvec: [tvec[3], tvec[4], tvec[5]] };
                    vrp_feed_observation_opencv(ctx, *t, &table, &head)
                }
                Call::FeedAccel { t, xyz, count } => {
                    let r = VrpAccelSample { timestamp_us: *t, x: xyz[0], y: xyz[1], z: xyz[2] };
                    let readings = vec![r; usize::from(*count % 8)];
                    vrp_feed_accel(ctx, if readings.is_empty() { null() } else { readings.as_ptr() }, readings.len())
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
                Call::SetCamera { width, height, k, distortion, dictionary } => {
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
                Call::FeedFrame { width, height, stride, format, t, fill } => {
                    // The buffer is exactly what the arguments describe when
                    // they are consistent; ASan catches any read beyond it.
                    let (w, h) = (usize::from(*width), usize::from(*height));
                    let bytes = (stride.unsigned_abs() as usize).max(w * 4) * h;
                    let pixels = vec![*fill; bytes.max(1)];
                    vrp_feed_frame(ctx, pixels.as_ptr(), u32::from(*width), u32::from(*height), i32::from(*stride), *format, *t)
                }
                Call::Detections { len } => {
                    let mut out = vec![std::mem::zeroed::<VrpDetection>(); usize::from(*len % 8)];
                    let (mut n, mut ts) = (0usize, 0i64);
                    let p = if out.is_empty() { null_mut() } else { out.as_mut_ptr() };
                    vrp_get_detections(ctx, p, out.len(), &mut n, &mut ts)
                }
                Call::Stats => {
                    let mut out = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
                    vrp_frame_stats(ctx, out.as_mut_ptr())
                }
                Call::Flush { ms } => vrp_flush(ctx, u32::from(*ms % 20)),
                Call::Save => vrp_save(ctx, file.as_ptr()),
                Call::Load { bytes } => {
                    let _ = std::fs::write(dir.path().join("l.json"), bytes);
                    let path = std::ffi::CString::new(dir.path().join("l.json").to_str().unwrap()).unwrap();
                    vrp_load(ctx, path.as_ptr())
                }
                Call::LastError { len } => {
                    let mut buf = vec![0 as std::ffi::c_char; usize::from(*len)];
                    let mut needed = 0usize;
                    let p = if buf.is_empty() { null_mut() } else { buf.as_mut_ptr() };
                    vrp_last_error(ctx, p, buf.len(), &mut needed)
                }
                Call::Details => {
                    let mut out = std::mem::MaybeUninit::<VrpStatusDetails>::uninit();
                    vrp_calibration_status_details(ctx, out.as_mut_ptr())
                }
            }
        };
        ok(s, call);
    }
    unsafe { vrp_context_destroy(ctx) };
});
