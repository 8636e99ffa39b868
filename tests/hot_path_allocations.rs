//! Heap allocations on the hot path after warm-up (issue 7, benchmark 6),
//! counted by a global allocator that only this test binary installs:
//!
//! * the caller's thread: `vrp_feed_frame` (1280x720 bottom-up, each format)
//!   and `vrp_get_transform` must allocate nothing (asserted);
//! * the detection worker (detection, refinement, poses, the calibration
//!   feed, the detections snapshot) must make no Rust-heap allocation per
//!   frame either (asserted); where any come from is printed. OpenCV's own
//!   C++ allocations (`cv::Mat` buffers) bypass Rust's allocator and are not
//!   counted here;
//! * the same worker while calibrations collect (each frame becomes a
//!   sample, and from `min_samples` on every sample runs a convergence
//!   check over all of them, levelled with gravity): after the first
//!   calibration on the context, the next ones make no allocation per frame
//!   either (asserted, from their first frame).
//!
//!     cargo test --test hot_path_allocations -- --nocapture

use std::cell::Cell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use vrparity::ffi::*;
use vrparity::synth::session::{Scenario, VR_INTERVAL_US};

#[path = "../benches/common/mod.rs"]
mod common;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);
/// While set, allocations on threads other than the main one record where
/// they come from (in `ORIGINS`).
static TRACE: AtomicBool = AtomicBool::new(false);
static ORIGINS: Mutex<Option<HashMap<String, u64>>> = Mutex::new(None);

thread_local! {
    // Const-initialised and without destructors: using them never allocates.
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static IS_MAIN: Cell<bool> = const { Cell::new(false) };
    static TRACING: Cell<bool> = const { Cell::new(false) };
}

fn count(size: usize) {
    if TRACING.try_with(|t| t.get()).unwrap_or(false) {
        return; // the trace's own (its backtrace), not the code's
    }
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(size as u64, Ordering::Relaxed);
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
    if TRACE.load(Ordering::Relaxed) && !IS_MAIN.try_with(|m| m.get()).unwrap_or(true) {
        trace();
    }
}

/// Records the innermost project (and OpenCV binding) frames of this
/// allocation. Re-entrant allocations (the backtrace's own) are not traced.
fn trace() {
    if TRACING.try_with(|t| t.replace(true)).unwrap_or(true) {
        return;
    }
    let bt = std::backtrace::Backtrace::force_capture().to_string();
    let frames: Vec<&str> = bt
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with("at "))
        .filter_map(|l| l.split_once(": ").map(|(_, f)| f))
        .collect();
    let project = frames.iter().find(|f| f.starts_with("vrparity::"));
    let binding = frames.iter().find(|f| f.starts_with("opencv::"));
    let key = format!(
        "{} <- {}",
        binding.map_or("(Rust code)", |f| f),
        project.map_or("(outside vrparity)", |f| f)
    );
    if let Ok(mut origins) = ORIGINS.lock() {
        *origins
            .get_or_insert_with(HashMap::new)
            .entry(key)
            .or_default() += 1;
    }
    let _ = TRACING.try_with(|t| t.set(false));
}

#[global_allocator]
static GLOBAL: common::CountingAllocator = common::CountingAllocator { on_alloc: count };

fn this_thread() -> u64 {
    THREAD_ALLOCATIONS.with(|c| c.get())
}

fn flush(ctx: *mut VrpContext) {
    assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
}

fn main() {
    IS_MAIN.with(|m| m.set(true));
    let rig = common::calibrated_context();
    let ctx = rig.ctx;
    let mut ts = rig.next_timestamp_us;
    let mut pose = common::identity_pose();
    let mut generation = 0u64;
    let frames_per_format = 20u64;
    let vr_frames_per_camera_frame = 3;
    let mut worker_total = (0u64, 0u64);
    let mut worker_frames = 0u64;
    let mut worker_by_format = Vec::new();

    for (name, format) in [
        ("RGBA32", VRP_PIXEL_FORMAT_RGBA32),
        ("BGRA32", VRP_PIXEL_FORMAT_BGRA32),
        ("GRAY8", VRP_PIXEL_FORMAT_GRAY8),
    ] {
        let frame = common::encode_bottom_up(&rig.grey, format);
        // Warm-up: the pool fills, the worker's buffers grow to their size.
        for _ in 0..3 {
            ts += 33_333;
            assert_eq!(
                common::feed_bottom_up(ctx, &frame, format, ts),
                VrpStatus::Ok
            );
            flush(ctx);
        }
        let mut caller = 0u64;
        let (all_before, bytes_before) = (
            ALLOCATIONS.load(Ordering::Relaxed),
            BYTES.load(Ordering::Relaxed),
        );
        let main_before = this_thread();
        for _ in 0..frames_per_format {
            ts += 33_333;
            let before = this_thread();
            let fed = common::feed_bottom_up(ctx, &frame, format, ts);
            for _ in 0..vr_frames_per_camera_frame {
                let s = unsafe { vrp_get_transform(ctx, &mut pose, &mut generation) };
                assert_eq!(s, VrpStatus::Ok);
            }
            caller += this_thread() - before;
            assert_eq!(fed, VrpStatus::Ok);
            // Outside the counted window: waits for the worker.
            flush(ctx);
        }
        let main = this_thread() - main_before;
        let all = ALLOCATIONS.load(Ordering::Relaxed) - all_before;
        let bytes = BYTES.load(Ordering::Relaxed) - bytes_before;
        let worker = all - main;
        println!(
            "{name}: caller's thread {caller} allocations in {frames_per_format} frames \
             (vrp_feed_frame + {vr_frames_per_camera_frame} vrp_get_transform each); \
             worker {:.1} allocations per frame (other threads, all bytes {:.1} KiB per frame)",
            worker as f64 / frames_per_format as f64,
            bytes as f64 / 1024.0 / frames_per_format as f64
        );
        assert_eq!(
            caller, 0,
            "{name}: vrp_feed_frame/vrp_get_transform allocated on the caller's thread after warm-up"
        );
        worker_by_format.push((name, worker));
        worker_total.0 += worker;
        worker_total.1 += bytes;
        worker_frames += frames_per_format;
    }
    // Feeding faster than the worker detects: the queue drops the oldest
    // frames, and their buffers must go back to the pool, not be freed. The
    // first burst grows the pool to the buffers a burst keeps in flight
    // (queue + worker + the one being converted), so it is warm-up too.
    let frame = common::encode_bottom_up(&rig.grey, VRP_PIXEL_FORMAT_RGBA32);
    let burst = |ts: &mut i64| {
        let before = this_thread();
        for _ in 0..50 {
            *ts += 33_333;
            let s = common::feed_bottom_up(ctx, &frame, VRP_PIXEL_FORMAT_RGBA32, *ts);
            assert_eq!(s, VrpStatus::Ok);
        }
        let caller = this_thread() - before;
        flush(ctx);
        caller
    };
    let first = burst(&mut ts);
    let second = burst(&mut ts);
    println!(
        "RGBA32 back to back (50 frames, most dropped): caller's thread {first} allocations \
         in the first burst (the pool growing), {second} in the second"
    );
    assert!(
        first <= 3,
        "a burst allocated more buffers than it keeps in flight"
    );
    assert_eq!(
        second, 0,
        "feeding faster than the worker allocated after warm-up"
    );

    println!(
        "worker: {:.1} Rust-heap allocations per frame on average",
        worker_total.0 as f64 / worker_frames as f64
    );

    // Where the worker's allocations come from, over one frame.
    let frame = common::encode_bottom_up(&rig.grey, VRP_PIXEL_FORMAT_RGBA32);
    ts += 33_333;
    TRACE.store(true, Ordering::Relaxed);
    assert_eq!(
        common::feed_bottom_up(ctx, &frame, VRP_PIXEL_FORMAT_RGBA32, ts),
        VrpStatus::Ok
    );
    flush(ctx);
    TRACE.store(false, Ordering::Relaxed);
    let origins = ORIGINS.lock().unwrap().take().unwrap_or_default();
    let mut origins: Vec<(String, u64)> = origins.into_iter().collect();
    origins.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    println!("worker allocations of one frame by origin (binding <- innermost vrparity function):");
    for (origin, n) in origins {
        println!("  {n:5}  {origin}");
    }
    for (name, worker) in worker_by_format {
        assert_eq!(
            worker, 0,
            "{name}: the detection worker allocated {worker} times in {frames_per_format} frames \
             after warm-up (origins above)"
        );
    }
    drop(rig);
    collecting_calibrations();
}

/// Samples a calibration may take in the collecting part: more than it is
/// fed, so none ends (converges, fails, formats a message) while measured.
const COLLECTING_SAMPLE_COUNT: u32 = 200;
/// Frames fed to each calibration of the collecting part.
const COLLECTING_FRAMES: usize = 25;
/// Convergence checks start at this many samples.
const COLLECTING_MIN_SAMPLES: u32 = 8;

/// The worker while calibrations collect, on the tilted-table scene (the
/// level check finds the 1.5° tilt and levels with gravity): each frame is
/// paired on the worker with the VR pose at its time (fed before it) and,
/// from the eighth sample on, runs a convergence check over all samples;
/// targets of 0 keep every calibration collecting. The first calibration on
/// the context is the warm-up (detection buffers); it and the second run
/// without accelerometer readings (levelling asked for, not possible), the
/// third with them, fed from the caller's thread (the first feed grows the
/// ring there).
fn collecting_calibrations() {
    let mut looped = common::Looped::new(Scenario::TiltedTable, 10, VRP_PIXEL_FORMAT_GRAY8);
    let ctx = common::configured_context(&looped.sim, Some(COLLECTING_SAMPLE_COUNT));
    let mut settings = std::mem::MaybeUninit::<VrpSessionSettings>::uninit();
    assert_eq!(
        unsafe { vrp_get_session_settings(ctx, settings.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let settings = VrpSessionSettings {
        target_position_std_error_mm: 0.0,
        target_yaw_std_error_deg: 0.0,
        min_samples: COLLECTING_MIN_SAMPLES,
        timeout_us: 3_600_000_000,
        level_with_gravity: 1,
        ..unsafe { settings.assume_init() }
    };
    assert_eq!(
        unsafe { vrp_set_session_settings(ctx, &settings) },
        VrpStatus::Ok
    );
    let mut stream = Stream {
        frame: 0,
        t_vr_us: 0,
        t_accel_us: 0,
    };
    let mut per_calibration = Vec::new();
    for (name, accel) in [
        ("first calibration (warm-up), no accelerometer", false),
        (
            "second calibration, no accelerometer (levelling not possible)",
            false,
        ),
        ("third calibration, accelerometer fed (levelled)", true),
    ] {
        // Only the two after the warm-up are traced (the trace costs a backtrace per allocation).
        let traced = !per_calibration.is_empty();
        TRACE.store(traced, Ordering::Relaxed);
        let worker = run_calibration(ctx, &mut looped, &mut stream, accel);
        TRACE.store(false, Ordering::Relaxed);
        let total: u64 = worker.iter().sum();
        println!(
            "collecting, {name}: worker {:.1} allocations per frame over {COLLECTING_FRAMES} frames \
             (per frame: {worker:?})",
            total as f64 / COLLECTING_FRAMES as f64
        );
        if !traced {
            // The warm-up is the detection's (the context's first frames): the
            // calibration's buffers were reserved at begin, so its convergence
            // checks allocate nothing even in the first calibration.
            let checks = &worker[COLLECTING_MIN_SAMPLES as usize..];
            assert!(
                checks.iter().all(|&n| n == 0),
                "{name}: the worker allocated during the convergence checks: {worker:?}"
            );
        }
        per_calibration.push((name, traced, total));
    }
    unsafe { vrp_context_destroy(ctx) };
    let origins = ORIGINS.lock().unwrap().take().unwrap_or_default();
    let mut origins: Vec<(String, u64)> = origins.into_iter().collect();
    origins.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    println!("worker allocations while collecting, after the warm-up, by origin:");
    for (origin, n) in &origins {
        println!("  {n:5}  {origin}");
    }
    for (name, traced, total) in per_calibration {
        if traced {
            assert_eq!(
                total, 0,
                "{name}: the detection worker allocated {total} times in {COLLECTING_FRAMES} frames \
                 while the calibration collected (origins above)"
            );
        }
    }
}

/// Where the fed stream is: next frame, next VR pose, next accelerometer reading.
struct Stream {
    frame: usize,
    t_vr_us: i64,
    t_accel_us: i64,
}

/// One calibration of [`COLLECTING_FRAMES`] frames, cancelled at the end;
/// returns the worker's allocations for each frame.
fn run_calibration(
    ctx: *mut VrpContext,
    looped: &mut common::Looped,
    stream: &mut Stream,
    accel: bool,
) -> Vec<u64> {
    assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
    let mut worker = Vec::new();
    for _ in 0..COLLECTING_FRAMES {
        let ts = stream.frame as i64 * looped.frame_interval_us;
        if accel {
            let readings: Vec<VrpAccelSample> = looped
                .sim
                .rig
                .accel_samples(stream.t_accel_us, ts)
                .iter()
                .map(|r| VrpAccelSample {
                    timestamp_us: r.timestamp_us,
                    x: r.camera_cv.x,
                    y: r.camera_cv.y,
                    z: r.camera_cv.z,
                })
                .collect();
            let s = unsafe { vrp_feed_accel(ctx, readings.as_ptr(), readings.len()) };
            assert_eq!(s, VrpStatus::Ok);
        }
        stream.t_accel_us = ts + 1;
        // VR poses past the frame first, so the worker pairs it at once.
        looped.feed_vr_poses(ctx, &mut stream.t_vr_us, ts + VR_INTERVAL_US);
        let (ts, pixels) = looped.frame(stream.frame);
        stream.frame += 1;
        let (all_before, main_before) = (ALLOCATIONS.load(Ordering::Relaxed), this_thread());
        assert_eq!(
            common::feed_bottom_up(ctx, pixels, looped.format, ts),
            VrpStatus::Ok
        );
        flush(ctx);
        let all = ALLOCATIONS.load(Ordering::Relaxed) - all_before;
        worker.push(all - (this_thread() - main_before));
    }
    let mut info = std::mem::MaybeUninit::<VrpStatusInfo>::uninit();
    assert_eq!(
        unsafe { vrp_calibration_status(ctx, info.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let info = unsafe { info.assume_init() };
    let mut details = std::mem::MaybeUninit::<VrpStatusDetails>::uninit();
    assert_eq!(
        unsafe { vrp_calibration_status_details(ctx, details.as_mut_ptr()) },
        VrpStatus::Ok
    );
    let details = unsafe { details.assume_init() };
    println!(
        "  {} samples of {COLLECTING_FRAMES} frames, {} without a VR pose, rejected {:?}",
        info.samples_collected, info.samples_without_vr_pose, details.rejected
    );
    assert_eq!(info.state, VrpSessionState::Collecting, "still collecting");
    assert!(
        info.samples_collected as usize >= COLLECTING_FRAMES * 2 / 3,
        "most frames became samples (a few miss the small head marker)"
    );
    assert_eq!(unsafe { vrp_calibration_cancel(ctx) }, VrpStatus::Ok);
    worker
}
