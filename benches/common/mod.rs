//! Set-up shared by the benches and the allocation check
//! (tests/hot_path_allocations.rs): a context calibrated or configured through
//! the exported functions on a simulated session, its frames encoded as Unity
//! hands them over, /proc readers and the counting global allocator.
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

/// A context configured through the C ABI for `sim`'s rig (markers, their
/// poses) and camera (APRILTAG_36h11), not calibrating yet;
/// `sample_count` overrides the default number of samples.
pub fn configured_context(sim: &SimSession, sample_count: Option<u32>) -> *mut VrpContext {
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
    assert_eq!(
        unsafe { vrp_get_config(ctx, config.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let default = unsafe { config.assume_init() };
    let config = VrpConfig {
        sample_count: sample_count.unwrap_or(default.sample_count),
        ..VrpConfig::from_core(&sim.rig.config)
    };
    assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
    let k = sim.scene.intrinsics;
    let camera = VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11);
    assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
    ctx
}

/// A context configured like the simulated rig (Still scenario, 1280x720),
/// calibrated by feeding frames and VR poses, so `vrp_get_transform` returns
/// a published transform (generation 1).
pub fn calibrated_context() -> Calibrated {
    let mut sim = SimSession::new(Scenario::Still, WIDTH, HEIGHT, 11).expect("simulated session");
    let samples = 8;
    let ctx = configured_context(&sim, Some(samples));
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

/// A rendered sequence played forwards and backwards for as long as needed
/// (0, 1, …, n−1, n−2, …, 1, 0, 1, …), with the VR poses of the same
/// triangle-wave time: the head's motion stays continuous (it only
/// reverses), so frames and VR poses agree at every stream time.
pub struct Looped {
    pub sim: SimSession,
    /// Frame `i` of the sequence, encoded for `vrp_feed_frame`.
    pub frames: Vec<Vec<u8>>,
    pub format: VrpPixelFormat,
    pub frame_interval_us: i64,
}

impl Looped {
    /// `frames` frames (at least 2) of `scenario` at 1280x720, in `format`, bottom-up.
    pub fn new(scenario: Scenario, frames: usize, format: VrpPixelFormat) -> Looped {
        assert!(frames >= 2);
        let mut sim = SimSession::new(scenario, WIDTH, HEIGHT, 5).expect("simulated session");
        let mut grey = GrayImage::new(WIDTH, HEIGHT);
        let encoded = (0..frames)
            .map(|i| {
                let ts = sim.render_frame(i, &mut grey);
                assert_eq!(ts, i as i64 * sim.rig.frame_interval_us, "no latency");
                encode_bottom_up(&grey, format)
            })
            .collect();
        let frame_interval_us = sim.rig.frame_interval_us;
        Looped {
            sim,
            frames: encoded,
            format,
            frame_interval_us,
        }
    }

    /// The sequence time (µs) shown at stream time `t_us`.
    pub fn sequence_time_us(&self, t_us: i64) -> i64 {
        let span = (self.frames.len() as i64 - 1) * self.frame_interval_us;
        let m = t_us.rem_euclid(2 * span);
        if m <= span {
            m
        } else {
            2 * span - m
        }
    }

    /// Stream frame `k`: its timestamp and its encoded pixels.
    pub fn frame(&self, k: usize) -> (i64, &[u8]) {
        let ts = k as i64 * self.frame_interval_us;
        let i = (self.sequence_time_us(ts) / self.frame_interval_us) as usize;
        (ts, &self.frames[i])
    }

    /// Feeds the VR poses from `*t_vr_us` up to `until_us` (90 Hz).
    pub fn feed_vr_poses(&self, ctx: *mut VrpContext, t_vr_us: &mut i64, until_us: i64) {
        while *t_vr_us <= until_us {
            let mut p = self.sim.vr_pose(self.sequence_time_us(*t_vr_us));
            p.timestamp_us = *t_vr_us;
            let s = unsafe {
                vrp_feed_vr_pose(
                    ctx,
                    p.timestamp_us,
                    &vrp_pose(&p.world_from_rig),
                    &vrp_pose(&p.rig_from_center_eye),
                )
            };
            assert_eq!(s, VrpStatus::Ok);
            *t_vr_us += VR_INTERVAL_US;
        }
    }
}

pub fn frame_stats(ctx: *mut VrpContext) -> VrpFrameStats {
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    assert_eq!(
        unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) },
        VrpStatus::Ok
    );
    unsafe { stats.assume_init() }
}

/// Linux /proc readings for the CPU and memory figures.
pub mod procfs {
    /// CPU time of the whole process so far (user + system, all threads,
    /// including ended ones), seconds; clock-tick resolution (10 ms).
    pub fn process_cpu_s() -> f64 {
        let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
        // Fields after the command name (which may hold spaces), from field 3.
        let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 =
            f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime");
        ticks / 100.0
    }

    /// CPU time of thread `tid` of this process, ns (scheduler accounting, exact).
    pub fn thread_cpu_ns(tid: u32) -> u64 {
        let s = std::fs::read_to_string(format!("/proc/self/task/{tid}/schedstat"))
            .expect("task schedstat");
        s.split_whitespace()
            .next()
            .and_then(|v| v.parse().ok())
            .expect("schedstat run time")
    }

    /// CPU time of the calling thread, ns, from `CLOCK_THREAD_CPUTIME_ID`:
    /// exact at the moment of the call (the schedstat figure of a running
    /// thread is only brought up to date at the next scheduler tick).
    pub fn this_thread_cpu_ns() -> u64 {
        #[repr(C)]
        struct Timespec {
            tv_sec: i64,
            tv_nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: ts is a valid, writable timespec (x86_64 / aarch64 Linux layout).
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    /// The id of the oldest live thread of this process named `name` (its
    /// `comm`), if any. Threads a thread starts inherit its name (OpenCV's
    /// pool threads started by the detection worker are also
    /// "vrparity-detect"), and thread ids grow, so the oldest is the one named.
    pub fn thread_named(name: &str) -> Option<u32> {
        threads()
            .into_iter()
            .filter(|(_, comm, _)| comm == name)
            .map(|(tid, _, _)| tid)
            .min()
    }

    /// The calling thread's id.
    pub fn this_thread_id() -> u32 {
        std::fs::read_link("/proc/thread-self")
            .ok()
            .and_then(|p| p.file_name()?.to_str()?.parse().ok())
            .expect("/proc/thread-self")
    }

    /// Every live thread of this process: `(tid, comm, CPU ns)`.
    pub fn threads() -> Vec<(u32, String, u64)> {
        let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
            return Vec::new();
        };
        dir.filter_map(|e| {
            let e = e.ok()?;
            let tid: u32 = e.file_name().to_str()?.parse().ok()?;
            let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
            let s = std::fs::read_to_string(e.path().join("schedstat")).ok()?;
            let ns = s.split_whitespace().next()?.parse().ok()?;
            Some((tid, comm.trim_end().to_string(), ns))
        })
        .collect()
    }

    /// `(VmRSS, VmHWM)` of the process, KiB.
    pub fn rss_kib() -> (u64, u64) {
        let s = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
        let field = |name: &str| {
            s.lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
                .unwrap_or(0)
        };
        (field("VmRSS:"), field("VmHWM:"))
    }

    pub fn loadavg() -> String {
        std::fs::read_to_string("/proc/loadavg")
            .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
            .unwrap_or_else(|_| "?".into())
    }
}

/// A global allocator that reports every allocation (its size) to
/// `on_alloc` and then uses the system's: `#[global_allocator] static A:
/// CountingAllocator = CountingAllocator { on_alloc: count };` in the one
/// binary that counts (the allocation test, the memory bench). `on_alloc`
/// must not allocate, except through a re-entrancy guard of its own.
pub struct CountingAllocator {
    pub on_alloc: fn(usize),
}

unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        (self.on_alloc)(layout.size());
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        (self.on_alloc)(layout.size());
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        (self.on_alloc)(new_size);
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}
