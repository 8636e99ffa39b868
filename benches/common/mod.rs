//! Set-up shared by the hot-path benchmark (benches/ffi_hot_path.rs) and the
//! allocation check (tests/hot_path_allocations.rs): a context calibrated
//! through the exported functions on a simulated session, and its frames
//! encoded as Unity hands them over.
#![allow(dead_code)] // each binary uses a different part

use std::ptr::null_mut;
use vrparity::camera::GrayImage;
use vrparity::ffi::*;
use vrparity::geometry::Pose;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};

pub const WIDTH: u32 = 1280;
pub const HEIGHT: u32 = 720;
const FLUSH_MS: u32 = 60_000;

fn vrp_pose(p: &Pose) -> VrpPose {
    VrpPose::from_core(p)
}

pub fn identity_pose() -> VrpPose {
    vrp_pose(&Pose::IDENTITY)
}

/// A live context and the simulated session it was calibrated on.
pub struct Calibrated {
    pub ctx: *mut VrpContext,
    pub sim: SimSession,
    /// The last frame rendered (1280x720 grey, shows both markers).
    pub grey: GrayImage,
    /// Timestamp of the next frame to feed.
    pub next_timestamp_us: i64,
}

// The context is made for use from any thread (src/ffi/context.rs).
unsafe impl Send for Calibrated {}

/// A context configured like the simulated rig (Still scenario, 1280x720),
/// calibrated by feeding frames and VR poses, so `vrp_get_transform` returns
/// a published transform (generation 1).
pub fn calibrated_context() -> Calibrated {
    let mut sim = SimSession::new(Scenario::Still, WIDTH, HEIGHT, 11).expect("simulated session");
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
    assert_eq!(
        unsafe { vrp_get_config(ctx, config.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let rig = &sim.rig.config;
    let samples = 8;
    let config = VrpConfig {
        table_marker_id: rig.table_marker.id,
        table_marker_size_m: rig.table_marker.size_m as f32,
        head_marker_id: rig.head_marker.id,
        head_marker_size_m: rig.head_marker.size_m as f32,
        world_from_table_marker: vrp_pose(&rig.world_from_table_marker),
        center_eye_from_head_marker: vrp_pose(&rig.center_eye_from_head_marker),
        sample_count: samples,
        ..unsafe { config.assume_init() }
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
    let k = sim.scene.intrinsics;
    let camera = VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11);
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);

    let mut grey = GrayImage::new(WIDTH, HEIGHT);
    let mut t_vr = 0;
    let mut next_timestamp_us = 0;
    let mut out = identity_pose();
    let mut generation = 0;
    for i in 0..(samples as usize + 4) {
        let ts = sim.render_frame(i, &mut grey);
        next_timestamp_us = ts + 33_333;
        let s = unsafe {
            vrp_feed_frame(
                ctx,
                grey.pixels.as_ptr(),
                WIDTH,
                HEIGHT,
                WIDTH as i32,
                VRP_PIXEL_FORMAT_GRAY8,
                ts,
            )
        };
        assert_eq!(s, VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, FLUSH_MS) }, VrpStatus::Ok);
        // VR poses up to just past the frame, so the observation pairs.
        while t_vr <= ts + VR_INTERVAL_US {
            let p = sim.vr_pose(t_vr);
            let s = unsafe {
                vrp_feed_vr_pose(
                    ctx,
                    t_vr,
                    &vrp_pose(&p.world_from_rig),
                    &vrp_pose(&p.rig_from_center_eye),
                )
            };
            assert_eq!(s, VrpStatus::Ok);
            t_vr += VR_INTERVAL_US;
        }
        if unsafe { vrp_get_transform(ctx, &mut out, &mut generation) } == VrpStatus::Ok {
            break;
        }
    }
    assert_eq!(generation, 1, "the benchmark context did not calibrate");
    Calibrated {
        ctx,
        sim,
        grey,
        next_timestamp_us,
    }
}

impl Drop for Calibrated {
    fn drop(&mut self) {
        unsafe { vrp_context_destroy(self.ctx) };
    }
}

pub fn bytes_per_pixel(format: VrpPixelFormat) -> usize {
    match format {
        VRP_PIXEL_FORMAT_GRAY8 => 1,
        VRP_PIXEL_FORMAT_RGB24 => 3,
        _ => 4,
    }
}

/// `grey` encoded in `format`, rows bottom-up and tightly packed, as Unity's
/// `GetPixels32`/`GetRawTextureData` give it; colours tinted so that every
/// channel matters.
pub fn encode_bottom_up(grey: &GrayImage, format: VrpPixelFormat) -> Vec<u8> {
    let (w, h) = (grey.width as usize, grey.height as usize);
    let bpp = bytes_per_pixel(format);
    let mut data = vec![0u8; w * h * bpp];
    for y in 0..h {
        let row = h - 1 - y;
        for x in 0..w {
            let v = grey.pixels[y * w + x];
            let d = ((x * 7 + y * 3) % 41) as i32 - 20;
            let r = (v as i32 + d).clamp(0, 255) as u8;
            let b = (v as i32 - d).clamp(0, 255) as u8;
            let px = &mut data[(row * w + x) * bpp..][..bpp];
            match format {
                VRP_PIXEL_FORMAT_GRAY8 => px[0] = v,
                VRP_PIXEL_FORMAT_RGB24 => px.copy_from_slice(&[r, v, b]),
                VRP_PIXEL_FORMAT_RGBA32 => px.copy_from_slice(&[r, v, b, 255]),
                _ => px.copy_from_slice(&[b, v, r, 255]),
            }
        }
    }
    data
}

/// `vrp_feed_frame` of a bottom-up tightly packed 1280x720 frame.
pub fn feed_bottom_up(
    ctx: *mut VrpContext,
    data: &[u8],
    format: VrpPixelFormat,
    timestamp_us: i64,
) -> VrpStatus {
    let stride = -((WIDTH as usize * bytes_per_pixel(format)) as i32);
    assert_eq!(
        data.len(),
        (WIDTH * HEIGHT) as usize * bytes_per_pixel(format)
    );
    unsafe {
        vrp_feed_frame(
            ctx,
            data.as_ptr(),
            WIDTH,
            HEIGHT,
            stride,
            format,
            timestamp_us,
        )
    }
}
