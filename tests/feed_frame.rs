//! `vrp_feed_frame` end to end through the exported functions: frames of a
//! simulated session in every pixel format and row order give exactly the
//! detections of `FrameProcessor` on the grey image; bad arguments give clear
//! statuses; drops are counted; the worker calibrates.

use nalgebra::Vector2;
use std::ffi::CStr;
use std::ptr::{null, null_mut};
use vrparity::camera::{luma_bt601, GrayImage};
use vrparity::ffi::*;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};
use vrparity::vision::{FrameObservation, FrameProcessor};

const FLUSH_MS: u32 = 60_000;

fn last_error(ctx: *mut VrpContext) -> String {
    let mut buf = [0 as std::ffi::c_char; 512];
    let s = unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), null_mut()) };
    assert_eq!(s, VrpStatus::Ok);
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

fn camera_of(sim: &SimSession) -> VrpCameraConfig {
    let k = sim.scene.intrinsics;
    VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11)
}

/// A context configured like the simulated rig, with its camera set.
fn context_for(sim: &SimSession, sample_count: u32) -> *mut VrpContext {
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let config = VrpConfig {
        sample_count,
        ..VrpConfig::from_core(&sim.rig.config)
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_set_camera(ctx, &camera_of(sim)) },
        VrpStatus::Ok
    );
    ctx
}

/// The reference: a `FrameProcessor` configured like `ctx` (sizes as the f32
/// the ABI stores). Fed the same frames in the same order as the context's
/// worker, it tracks the markers the same way.
fn reference_processor(sim: &SimSession) -> FrameProcessor {
    let mut table = sim.rig.config.table_marker;
    let mut head = sim.rig.config.head_marker;
    table.size_m = table.size_m as f32 as f64;
    head.size_m = head.size_m as f32 as f64;
    FrameProcessor::new(sim.dictionary, sim.scene.intrinsics, table, head).unwrap()
}

/// The reference processor's observation of a single frame.
fn reference(sim: &SimSession, grey: &GrayImage) -> FrameObservation {
    reference_processor(sim).process(grey).unwrap()
}

fn detections(ctx: *mut VrpContext) -> (Vec<VrpDetection>, i64) {
    let mut n = 0usize;
    let mut ts = 0i64;
    let s = unsafe { vrp_get_detections(ctx, null_mut(), 0, &mut n, &mut ts) };
    assert!(
        s == VrpStatus::BufferTooSmall || (s == VrpStatus::Ok && n == 0),
        "{s:?}"
    );
    let mut out = vec![
        VrpDetection {
            id: -1,
            has_pose: 9,
            corners_px: [VrpPoint2::default(); 4],
            camera_from_marker: VrpPose {
                position: VrpVec3::default(),
                rotation: VrpQuat {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0
                }
            },
            reprojection_error_px: -1.0,
            alternative_reprojection_error_px: -1.0,
            ambiguous: 9,
        };
        n
    ];
    let mut m = 0usize;
    let s = unsafe { vrp_get_detections(ctx, out.as_mut_ptr(), out.len(), &mut m, &mut ts) };
    assert_eq!((s, m), (VrpStatus::Ok, n));
    (out, ts)
}

fn assert_same(got: &[VrpDetection], want: &FrameObservation, what: &str) {
    assert_eq!(got.len(), want.markers.len(), "{what}: marker count");
    for (g, w) in got.iter().zip(&want.markers) {
        assert_eq!(g.id, w.detection.id, "{what}");
        let corners: Vec<Vector2<f64>> = g
            .corners_px
            .iter()
            .map(|c| Vector2::new(c.x, c.y))
            .collect();
        for (a, b) in corners.iter().zip(&w.detection.corners_px) {
            assert_eq!(a.x.to_bits(), b.x.to_bits(), "{what}: id {} corner x", g.id);
            assert_eq!(a.y.to_bits(), b.y.to_bits(), "{what}: id {} corner y", g.id);
        }
        assert_eq!(g.has_pose == 1, w.pose.is_some(), "{what}: id {}", g.id);
        if let Some(p) = &w.pose {
            let [x, y, z] = p.camera_from_marker.position_array().map(|v| v as f32);
            assert_eq!(
                (
                    g.camera_from_marker.position.x,
                    g.camera_from_marker.position.y,
                    g.camera_from_marker.position.z
                ),
                (x, y, z),
                "{what}: id {} position",
                g.id
            );
            assert_eq!(g.reprojection_error_px, p.reprojection_error_px as f32);
            assert_eq!(g.ambiguous == 1, p.ambiguous);
        }
    }
}

/// Encodes `grey` in `format` with a per-pixel tint, returning the bytes and
/// the grey image the plugin must see (the luma of the tinted colours).
fn encode(grey: &GrayImage, format: u32, pad: usize, bottom_up: bool) -> (Vec<u8>, i32, GrayImage) {
    let (w, h) = (grey.width as usize, grey.height as usize);
    let bpp = match format {
        VRP_PIXEL_FORMAT_GRAY8 => 1,
        VRP_PIXEL_FORMAT_RGB24 => 3,
        _ => 4,
    };
    let stride = w * bpp + pad;
    let mut data = vec![0xA5u8; stride * h];
    let mut expected = GrayImage::new(grey.width, grey.height);
    for y in 0..h {
        let row = if bottom_up { h - 1 - y } else { y };
        for x in 0..w {
            let v = grey.pixels[y * w + x];
            // A tint that changes red and blue differently, so a swapped
            // channel order changes the luma.
            let d = ((x * 7 + y * 3) % 41) as i32 - 20;
            let r = (v as i32 + d).clamp(0, 255) as u8;
            let b = (v as i32 - d).clamp(0, 255) as u8;
            let px = &mut data[row * stride + x * bpp..][..bpp];
            let luma = match format {
                VRP_PIXEL_FORMAT_GRAY8 => {
                    px[0] = v;
                    v
                }
                VRP_PIXEL_FORMAT_RGB24 => {
                    px.copy_from_slice(&[r, v, b]);
                    luma_bt601(r, v, b)
                }
                VRP_PIXEL_FORMAT_RGBA32 => {
                    px.copy_from_slice(&[r, v, b, 0]);
                    luma_bt601(r, v, b)
                }
                _ => {
                    px.copy_from_slice(&[b, v, r, 255]);
                    luma_bt601(r, v, b)
                }
            };
            expected.pixels[y * w + x] = luma;
        }
    }
    let stride = stride as i32 * if bottom_up { -1 } else { 1 };
    (data, stride, expected)
}

#[test]
fn every_format_and_row_order_gives_the_processors_detections() {
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 5).unwrap();
    let mut grey = GrayImage::new(1280, 720);
    let ts = sim.render_frame(0, &mut grey);
    let ctx = context_for(&sim, 30);
    let mut count = 0;
    let usable = reference(&sim, &grey).sample_poses().is_ok();
    let mut reference = reference_processor(&sim);
    for format in [
        VRP_PIXEL_FORMAT_GRAY8,
        VRP_PIXEL_FORMAT_RGB24,
        VRP_PIXEL_FORMAT_RGBA32,
        VRP_PIXEL_FORMAT_BGRA32,
    ] {
        for (pad, bottom_up) in [(0, true), (12, false)] {
            let (data, stride, expected) = encode(&grey, format, pad, bottom_up);
            let want = reference.process(&expected).unwrap();
            let ids: Vec<i32> = want.markers.iter().map(|m| m.detection.id).collect();
            assert!(
                ids.contains(&0) && ids.contains(&1),
                "scene shows both markers: {ids:?}"
            );
            let stamp = ts + count;
            let s = unsafe { vrp_feed_frame(ctx, data.as_ptr(), 1280, 720, stride, format, stamp) };
            assert_eq!(s, VrpStatus::Ok, "{}", last_error(ctx));
            drop(data);
            assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
            let (got, got_ts) = detections(ctx);
            assert_eq!(got_ts, stamp);
            assert_same(&got, &want, &format!("format {format} stride {stride}"));
            count += 1;
        }
    }
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    assert_eq!(
        unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let stats = unsafe { stats.assume_init() };
    assert_eq!(
        (
            stats.frames_received,
            stats.frames_processed,
            stats.frames_dropped
        ),
        (8, 8, 0)
    );
    assert_eq!((stats.detection_errors, stats.frames_pending), (0, 0));
    assert_eq!(stats.last_worker_status, VrpStatus::Ok);
    // Not collecting, but a usable frame is still fed as an observation.
    assert!(usable, "both markers are seen once each");
    let observations = 8;
    assert_eq!(stats.frames_usable, observations);
    let mut info = std::mem::MaybeUninit::<VrpStatusInfo>::uninit();
    unsafe { vrp_calibration_status(ctx, info.as_mut_ptr()) };
    assert_eq!(
        unsafe { info.assume_init() }.observations_received,
        observations
    );
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn bad_frames_give_clear_statuses_and_are_not_counted() {
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    let mut ctx = null_mut();
    unsafe { vrp_context_create(&mut ctx) };
    let px = vec![0u8; 64 * 48 * 4];
    let rgba = VRP_PIXEL_FORMAT_RGBA32;
    let feed = |p: *const u8, w: u32, h: u32, stride: i32, f: u32| unsafe {
        vrp_feed_frame(ctx, p, w, h, stride, f, 0)
    };
    // Before the camera is set.
    assert_eq!(
        feed(px.as_ptr(), 64, 48, 256, rgba),
        VrpStatus::CameraNotSet
    );
    assert!(
        last_error(ctx).contains("vrp_set_camera"),
        "{}",
        last_error(ctx)
    );
    assert_eq!(
        unsafe { vrp_set_camera(ctx, &camera_of(&sim)) },
        VrpStatus::Ok
    );
    let cases: [(*const u8, u32, u32, i32, u32, VrpStatus, &str); 9] = [
        (
            null(),
            64,
            48,
            256,
            rgba,
            VrpStatus::NullPointer,
            "pixels is NULL",
        ),
        (
            px.as_ptr(),
            64,
            48,
            256,
            0,
            VrpStatus::InvalidArgument,
            "format 0",
        ),
        (
            px.as_ptr(),
            64,
            48,
            256,
            5,
            VrpStatus::InvalidArgument,
            "format 5",
        ),
        (
            px.as_ptr(),
            0,
            48,
            256,
            rgba,
            VrpStatus::InvalidArgument,
            "width is 0",
        ),
        (
            px.as_ptr(),
            64,
            0,
            256,
            rgba,
            VrpStatus::InvalidArgument,
            "height is 0",
        ),
        (
            px.as_ptr(),
            64,
            48,
            255,
            rgba,
            VrpStatus::InvalidArgument,
            "stride_bytes 255 is smaller than a row",
        ),
        (
            px.as_ptr(),
            64,
            48,
            -255,
            rgba,
            VrpStatus::InvalidArgument,
            "stride_bytes -255",
        ),
        // 2^32 - 1 rows of 2^31 bytes: addressable on 64 bits, never read.
        (
            px.as_ptr(),
            1 << 31,
            u32::MAX,
            i32::MIN,
            VRP_PIXEL_FORMAT_GRAY8,
            VrpStatus::InvalidArgument,
            "does not match the camera's",
        ),
        (
            px.as_ptr(),
            32,
            48,
            256,
            rgba,
            VrpStatus::InvalidArgument,
            "does not match the camera's 64x48",
        ),
    ];
    for (p, w, h, stride, f, status, message) in cases {
        assert_eq!(feed(p, w, h, stride, f), status, "{message}");
        let e = last_error(ctx);
        assert!(
            e.starts_with("vrp_feed_frame: ") && e.contains(message),
            "{e}"
        );
    }
    // A huge width overflows a row before any stride can hold it.
    assert_eq!(
        feed(px.as_ptr(), u32::MAX, 1, i32::MAX, rgba),
        VrpStatus::InvalidArgument
    );
    assert!(last_error(ctx).contains("smaller than a row"));
    assert_eq!(
        unsafe { vrp_feed_frame(null_mut(), px.as_ptr(), 64, 48, 256, rgba, 0) },
        VrpStatus::NullPointer
    );
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) };
    assert_eq!(unsafe { stats.assume_init() }.frames_received, 0);
    // Nothing was processed: no detections yet, count written as 0.
    let mut n = 5usize;
    assert_eq!(
        unsafe { vrp_get_detections(ctx, null_mut(), 0, &mut n, null_mut()) },
        VrpStatus::NoResult
    );
    assert_eq!(n, 0);
    assert_eq!(
        unsafe { vrp_get_detections(ctx, null_mut(), 4, &mut n, null_mut()) },
        VrpStatus::NullPointer
    );
    // A valid frame now goes through.
    assert_eq!(feed(px.as_ptr(), 64, 48, -256, rgba), VrpStatus::Ok);
    assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
    assert_eq!(
        unsafe { vrp_get_detections(ctx, null_mut(), 0, &mut n, null_mut()) },
        VrpStatus::Ok
    );
    assert_eq!(n, 0, "a blank frame shows no marker");
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn bad_camera_configs_name_the_field() {
    let sim = SimSession::new(Scenario::Still, 64, 48, 1).unwrap();
    let mut ctx = null_mut();
    unsafe { vrp_context_create(&mut ctx) };
    let good = camera_of(&sim);
    let cases = [
        (
            VrpCameraConfig { width: 0, ..good },
            VrpStatus::InvalidArgument,
            "camera.width 0",
        ),
        (
            VrpCameraConfig {
                height: 20_000,
                ..good
            },
            VrpStatus::InvalidArgument,
            "camera.height 20000",
        ),
        (
            VrpCameraConfig {
                fx: f64::NAN,
                ..good
            },
            VrpStatus::NotFinite,
            "camera.fx",
        ),
        (
            VrpCameraConfig { fy: -1.0, ..good },
            VrpStatus::InvalidArgument,
            "fy",
        ),
        (
            VrpCameraConfig {
                dictionary: 21,
                ..good
            },
            VrpStatus::InvalidArgument,
            "camera.dictionary 21",
        ),
    ];
    for (camera, status, message) in cases {
        assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, status, "{message}");
        assert!(last_error(ctx).contains(message), "{}", last_error(ctx));
    }
    assert_eq!(
        unsafe { vrp_set_camera(ctx, null()) },
        VrpStatus::NullPointer
    );
    // AprilTag 16h5 has 30 markers: ids 0 and 1 fit, 40 does not.
    let small = VrpCameraConfig {
        dictionary: VRP_DICTIONARY_APRILTAG_16H5,
        ..good
    };
    assert_eq!(unsafe { vrp_set_camera(ctx, &small) }, VrpStatus::Ok);
    let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
    unsafe { vrp_get_config(ctx, config.as_mut_ptr()) };
    let config = VrpConfig {
        head_marker_id: 40,
        ..unsafe { config.assume_init() }
    };
    assert_eq!(
        unsafe { vrp_set_config(ctx, &config) },
        VrpStatus::InvalidConfig
    );
    assert!(
        last_error(ctx).contains("head_marker_id 40"),
        "{}",
        last_error(ctx)
    );
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn feeding_faster_than_the_worker_drops_the_oldest_frames() {
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 3).unwrap();
    let mut grey = GrayImage::new(1280, 720);
    sim.render_frame(0, &mut grey);
    let ctx = context_for(&sim, 30);
    // Converting a GRAY8 frame is a copy; detecting it takes far longer.
    let n = 40;
    for i in 0..n {
        let s = unsafe {
            vrp_feed_frame(
                ctx,
                grey.pixels.as_ptr(),
                1280,
                720,
                1280,
                VRP_PIXEL_FORMAT_GRAY8,
                i,
            )
        };
        assert_eq!(s, VrpStatus::Ok);
    }
    assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) };
    let stats = unsafe { stats.assume_init() };
    assert_eq!(stats.frames_received, n as u64);
    assert!(stats.frames_dropped > 0, "{stats:?}");
    assert_eq!(
        stats.frames_processed + stats.frames_dropped,
        stats.frames_received
    );
    assert_eq!(stats.frames_pending, 0);
    // The newest frame is never the one dropped.
    let (_, ts) = detections(ctx);
    assert_eq!(ts, n - 1);
    unsafe { vrp_context_destroy(ctx) };
}

#[test]
fn the_worker_calibrates_from_frames() {
    let mut sim = SimSession::new(Scenario::Still, 1280, 720, 11).unwrap();
    let samples = 8;
    let ctx = context_for(&sim, samples);
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    let mut grey = GrayImage::new(1280, 720);
    let vr = |ctx: *mut VrpContext, t: i64, sim: &SimSession| {
        let p = sim.vr_pose(t);
        let pose = |p: &vrparity::geometry::Pose| VrpPose::from_core(p);
        let s = unsafe {
            vrp_feed_vr_pose(
                ctx,
                t,
                &pose(&p.world_from_rig),
                &pose(&p.rig_from_center_eye),
            )
        };
        assert_eq!(s, VrpStatus::Ok, "{}", last_error(ctx));
    };
    let mut t_vr = 0;
    let mut generation = 0u64;
    let mut world_from_rig = VrpPose {
        position: VrpVec3::default(),
        rotation: VrpQuat {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
    };
    for i in 0..(samples as usize + 4) {
        let ts = sim.render_frame(i, &mut grey);
        let s = unsafe {
            vrp_feed_frame(
                ctx,
                grey.pixels.as_ptr(),
                1280,
                720,
                1280,
                VRP_PIXEL_FORMAT_GRAY8,
                ts,
            )
        };
        assert_eq!(s, VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
        // VR poses up to just past the frame, so the observation pairs.
        while t_vr <= ts + VR_INTERVAL_US {
            vr(ctx, t_vr, &sim);
            t_vr += VR_INTERVAL_US;
        }
        if unsafe { vrp_get_transform(ctx, &mut world_from_rig, &mut generation) } == VrpStatus::Ok
        {
            break;
        }
    }
    assert_eq!(
        generation,
        1,
        "calibrated through the worker: {}",
        last_error(ctx)
    );
    let p = world_from_rig;
    let estimate = vrparity::geometry::Pose::from_unity(
        [
            p.position.x as f64,
            p.position.y as f64,
            p.position.z as f64,
        ],
        [
            p.rotation.x as f64,
            p.rotation.y as f64,
            p.rotation.z as f64,
            p.rotation.w as f64,
        ],
    )
    .unwrap();
    let (position_m, yaw_rad, _) = sim.errors(&estimate);
    assert!(
        position_m < 0.02 && yaw_rad.abs() < 1f64.to_radians(),
        "{position_m} m, {yaw_rad} rad"
    );
    unsafe { vrp_context_destroy(ctx) };
}
