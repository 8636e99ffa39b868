//! End-to-end stream benchmark (issue 7, benchmark 4): the plugin fed a
//! 30 fps 1280x720 camera stream in real time through the C ABI, as the game
//! does, with a calibration always running. Reports the CPU share of one core
//! of the whole process, of the detection worker thread and of the feeding
//! thread, and the frames dropped.
//!
//!     cargo bench --bench stream                     # 20 s of stream
//!     STREAM_SECONDS=60 cargo bench --bench stream
//!
//! The feeding thread plays a rendered "distractors" sequence (swaying head,
//! other markers, clutter; 1 s forwards then backwards, so the motion stays
//! continuous) as RGBA32 rows bottom-up (`vrp_feed_frame`, negative stride,
//! as Unity gives it), each frame at its time on a 33.3 ms grid, with the VR
//! poses (90 Hz, `vrp_feed_vr_pose`) up to the frame, a
//! `vrp_calibration_begin` after every frame (BUSY while one is collecting:
//! a new one starts as soon as the last converged) and a `vrp_get_transform`.
//! The first second is warm-up; the figures cover the rest. CPU times come
//! from /proc: the process's utime + stime (10 ms ticks) and each thread's
//! scheduler run time (`/proc/self/task/<tid>/schedstat`, ns).
//!
//! Without `--bench` (as `cargo test --all-targets` runs it): 2 s of stream.

use std::time::{Duration, Instant};
use vrparity::ffi::*;
use vrparity::synth::session::{Scenario, VR_INTERVAL_US};

mod common;
use common::{configured_context, feed_bottom_up, frame_stats, identity_pose, procfs, Looped};

struct Window {
    wall_s: f64,
    process_cpu_s: f64,
    worker_cpu_ns: u64,
    feeder_cpu_ns: u64,
    stats: VrpFrameStats,
    threads: Vec<(u32, String, u64)>,
}

fn snapshot(ctx: *mut VrpContext, worker: u32, start: Instant) -> Window {
    Window {
        wall_s: start.elapsed().as_secs_f64(),
        process_cpu_s: procfs::process_cpu_s(),
        worker_cpu_ns: procfs::thread_cpu_ns(worker),
        feeder_cpu_ns: procfs::this_thread_cpu_ns(),
        stats: frame_stats(ctx),
        threads: procfs::threads(),
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let seconds: f64 = std::env::var("STREAM_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if full { 20.0 } else { 2.0 });
    let looped = Looped::new(Scenario::Distractors, 31, VRP_PIXEL_FORMAT_RGBA32);
    println!("## End-to-end stream, 1280x720 RGBA32 bottom-up at 30 fps, real time");
    // The worker sets OpenCV to one thread when it starts
    // (`vision::set_opencv_threads(1)`), so this is how the plugin runs.
    run(
        &looped,
        seconds,
        "as the plugin runs: the detection worker with OpenCV on one thread",
    );
}

fn run(looped: &Looped, seconds: f64, title: &str) {
    let warmup_s = 1.0f64.min(seconds / 4.0);
    let ctx = configured_context(&looped.sim, None);
    let interval = Duration::from_micros(looped.frame_interval_us as u64);
    let frames = (seconds * 1e6 / looped.frame_interval_us as f64).round() as usize;
    let warmup_frames = (warmup_s * 1e6 / looped.frame_interval_us as f64).round() as usize;

    let load_before = procfs::loadavg();
    let mut t_vr = 0;
    let mut begun = 0u32;
    let mut pose = identity_pose();
    let mut generation = 0u64;
    let mut generation_at_warmup = 0u64;
    let mut late_frames = 0usize;
    let start = Instant::now();
    let mut first: Option<Window> = None;
    // The worker starts with the first frame fed.
    let mut worker = 0;
    for k in 0..frames {
        let due = start + interval * k as u32;
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        } else if now - due > interval / 2 {
            late_frames += 1;
        }
        if k == warmup_frames {
            worker = procfs::thread_named("vrparity-detect").expect("the detection worker thread");
            first = Some(snapshot(ctx, worker, start));
            generation_at_warmup = generation;
        }
        let (ts, pixels) = looped.frame(k);
        looped.feed_vr_poses(ctx, &mut t_vr, ts + VR_INTERVAL_US);
        assert_eq!(
            feed_bottom_up(ctx, pixels, looped.format, ts),
            VrpStatus::Ok
        );
        match unsafe { vrp_calibration_begin(ctx) } {
            VrpStatus::Ok => begun += 1,
            VrpStatus::Busy => {}
            s => panic!("vrp_calibration_begin: {s:?}"),
        }
        let s = unsafe { vrp_get_transform(ctx, &mut pose, &mut generation) };
        assert!(matches!(s, VrpStatus::Ok | VrpStatus::NoResult), "{s:?}");
    }
    // The end of the last frame's interval closes the window.
    let end_due = start + interval * frames as u32;
    if let Some(d) = end_due.checked_duration_since(Instant::now()) {
        std::thread::sleep(d);
    }
    let last = snapshot(ctx, worker, start);
    let load_after = procfs::loadavg();
    let first = first.expect("a warm-up snapshot");

    let wall = last.wall_s - first.wall_s;
    let share = |cpu_s: f64| 100.0 * cpu_s / wall;
    let worker_s = (last.worker_cpu_ns - first.worker_cpu_ns) as f64 * 1e-9;
    let feeder_s = (last.feeder_cpu_ns - first.feeder_cpu_ns) as f64 * 1e-9;
    let process_s = last.process_cpu_s - first.process_cpu_s;
    let received = last.stats.frames_received - first.stats.frames_received;
    let processed = last.stats.frames_processed - first.stats.frames_processed;
    let dropped = last.stats.frames_dropped - first.stats.frames_dropped;
    let usable = last.stats.frames_usable - first.stats.frames_usable;
    let converged = generation - generation_at_warmup;

    println!("\n### {title}");
    println!(
        "\n{wall:.1} s measured after {warmup_s:.1} s of warm-up (load {load_before} → {load_after}); \
         {received} frames fed ({:.2} fps), {late_frames} fed more than half an interval late.\n",
        received as f64 / wall
    );
    println!("| | CPU s | share of one core |");
    println!("|---|---|---|");
    println!(
        "| whole process | {process_s:.2} | {:.1} % |",
        share(process_s)
    );
    println!(
        "| detection worker (`vrparity-detect`) | {worker_s:.2} | {:.1} % ({:.2} ms per processed frame) |",
        share(worker_s),
        worker_s * 1e3 / processed.max(1) as f64
    );
    println!(
        "| feeding thread (feed_frame, VR poses, begin, get_transform) | {feeder_s:.2} | {:.1} % ({:.3} ms per frame) |",
        share(feeder_s),
        feeder_s * 1e3 / received.max(1) as f64
    );
    // Every other thread that ran in the window: OpenCV's pool threads
    // (started by the worker, so also named "vrparity-detect"), the allocator's…
    let me = procfs::this_thread_id();
    for (tid, comm, ns) in &last.threads {
        let before = first
            .threads
            .iter()
            .find(|(t, _, _)| t == tid)
            .map_or(0, |(_, _, n)| *n);
        let s = (ns - before) as f64 * 1e-9;
        if *tid != worker && *tid != me && s > 0.0 {
            let what = if comm == "vrparity-detect" {
                "OpenCV pool thread started by the worker"
            } else {
                "other thread"
            };
            println!("| {what} ({tid} `{comm}`) | {s:.2} | {:.1} % |", share(s));
        }
    }
    println!(
        "\nframes: {received} received, {processed} processed, **{dropped} dropped**, {usable} usable, \
         {} detection errors; calibrations begun {begun} (whole run), converged {converged} in the window.",
        last.stats.detection_errors - first.stats.detection_errors
    );
    assert!(
        process_s.is_finite() && worker_s > 0.0,
        "CPU time readings must be positive"
    );
    assert!(processed > 0, "the worker processed no frame");
    unsafe { vrp_context_destroy(ctx) };
}
