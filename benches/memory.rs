//! Memory benchmark (issue 7, benchmark 6): peak RSS and its growth over a
//! 10-minute replay, and heap allocations per frame after warm-up, through
//! the C ABI with its detection worker.
//!
//!     cargo bench --bench memory                     # 18,000 frames = 10 min of 30 fps stream
//!     MEMORY_FRAMES=3600 cargo bench --bench memory  # shorter
//!
//! The feeding thread plays a rendered "distractors" sequence at 1280x720
//! (swaying head, other markers, clutter; 1 s forwards then backwards) as
//! fast as the worker takes it: a frame is fed (GRAY8 rows bottom-up; the
//! conversion of the other formats allocates nothing either, see
//! tests/hot_path_allocations.rs) whenever fewer than two are pending, so
//! none is dropped, with the VR poses of its stream time, a
//! `vrp_calibration_begin` after each frame (a new calibration starts as soon
//! as the last converged) and a `vrp_get_transform`. From 1:00 to 1:05 of
//! stream time the context also records the session (`vrp_record_start` into
//! a temporary folder, removed at the end).
//!
//! Every 300 frames (10 s of stream): VmRSS and VmHWM (/proc/self/status),
//! the bytes glibc's malloc has handed out and not taken back (`mallinfo2`:
//! `uordblks + hblkhd`; this includes OpenCV's C++ allocations, which bypass
//! Rust's allocator), and the Rust-heap allocations (a counting global
//! allocator in this binary) of the feeding thread and of the other threads
//! (the detection worker, and the recorder's writer while it runs).
//!
//! Without `--bench` (as `cargo test --all-targets` runs it): 240 frames.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use vrparity::ffi::*;
use vrparity::synth::session::{Scenario, VR_INTERVAL_US};

mod common;
use common::{configured_context, feed_bottom_up, frame_stats, identity_pose, procfs, Looped};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised, no destructor: touching it never allocates.
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count(size: usize) {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(size as u64, Ordering::Relaxed);
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

#[global_allocator]
static GLOBAL: common::CountingAllocator = common::CountingAllocator { on_alloc: count };

/// glibc's `struct mallinfo2` (malloc.h, glibc ≥ 2.33).
#[repr(C)]
struct MallInfo2 {
    arena: usize,
    ordblks: usize,
    smblks: usize,
    hblks: usize,
    hblkhd: usize,
    usmblks: usize,
    fsmblks: usize,
    uordblks: usize,
    fordblks: usize,
    keepcost: usize,
}

extern "C" {
    fn mallinfo2() -> MallInfo2;
}

/// Bytes malloc has handed out and not taken back, all arenas, KiB.
fn malloc_in_use_kib() -> u64 {
    // SAFETY: a plain glibc query returning a struct by value.
    let m = unsafe { mallinfo2() };
    ((m.uordblks + m.hblkhd) / 1024) as u64
}

#[derive(Clone, Copy)]
struct Sample {
    frame: usize,
    rss_kib: u64,
    hwm_kib: u64,
    malloc_kib: u64,
    /// Rust-heap allocations so far: the feeding thread's and everyone's.
    main_allocations: u64,
    all_allocations: u64,
    processed: u64,
    recording: bool,
}

fn sample(ctx: *mut VrpContext, frame: usize, recording: bool) -> Sample {
    let (rss_kib, hwm_kib) = procfs::rss_kib();
    Sample {
        frame,
        rss_kib,
        hwm_kib,
        malloc_kib: malloc_in_use_kib(),
        main_allocations: THREAD_ALLOCATIONS.with(|c| c.get()),
        all_allocations: ALLOCATIONS.load(Ordering::Relaxed),
        processed: frame_stats(ctx).frames_processed,
        recording,
    }
}

/// Least-squares slope of `y` against `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (sxy, sxx) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if sxx > 0.0 {
        sxy / sxx
    } else {
        f64::NAN
    }
}

/// Rust-heap allocations the feeding thread made inside `f`, added to `*total`.
fn counted<T>(total: &mut u64, f: impl FnOnce() -> T) -> T {
    let before = THREAD_ALLOCATIONS.with(|c| c.get());
    let out = f();
    *total += THREAD_ALLOCATIONS.with(|c| c.get()) - before;
    out
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let frames: usize = std::env::var("MEMORY_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if full { 18_000 } else { 240 });
    let every = if full { 300 } else { 30 };
    // Stream minute 1 (or a quarter of a short run) is the warm-up reference.
    let reference_frame = (1800).min(frames / 4 / every * every);
    let record = reference_frame..reference_frame + if full { 150 } else { 30 };

    let (rss_start, _) = procfs::rss_kib();
    let looped = Looped::new(Scenario::Distractors, 31, VRP_PIXEL_FORMAT_GRAY8);
    let (rss_frames, _) = procfs::rss_kib();
    let ctx = configured_context(&looped.sim, None);
    let folder = std::env::temp_dir().join(format!("vrparity-memory-bench-{}", std::process::id()));
    let folder_c = std::ffi::CString::new(folder.to_str().expect("UTF-8 temp dir")).expect("path");

    let load_before = procfs::loadavg();
    let start = Instant::now();
    let mut samples = vec![sample(ctx, 0, false)];
    let mut t_vr = 0;
    let mut pose = identity_pose();
    let mut generation = 0u64;
    let mut recording = false;
    // Feeding-thread allocations by call, after the reference frame, outside recording.
    let mut by_call = [0u64; 5];
    let mut by_call_frames = 0u64;
    for k in 0..frames {
        let counting = k >= reference_frame && !recording && !record.contains(&k);
        let mut calls = [0u64; 5];
        if k == record.start {
            assert_eq!(
                unsafe { vrp_record_start(ctx, folder_c.as_ptr()) },
                VrpStatus::Ok
            );
            recording = true;
        } else if k == record.end {
            assert_eq!(unsafe { vrp_record_stop(ctx) }, VrpStatus::Ok);
            recording = false;
        }
        while counted(&mut calls[4], || frame_stats(ctx)).frames_pending >= 2 {
            std::thread::sleep(Duration::from_micros(200));
        }
        let (ts, pixels) = looped.frame(k);
        counted(&mut calls[0], || {
            looped.feed_vr_poses(ctx, &mut t_vr, ts + VR_INTERVAL_US)
        });
        let s = counted(&mut calls[1], || {
            feed_bottom_up(ctx, pixels, looped.format, ts)
        });
        assert_eq!(s, VrpStatus::Ok);
        let s = counted(&mut calls[2], || unsafe { vrp_calibration_begin(ctx) });
        assert!(matches!(s, VrpStatus::Ok | VrpStatus::Busy), "{s:?}");
        let s = counted(&mut calls[3], || unsafe {
            vrp_get_transform(ctx, &mut pose, &mut generation)
        });
        assert!(matches!(s, VrpStatus::Ok | VrpStatus::NoResult), "{s:?}");
        if counting {
            by_call_frames += 1;
            for (t, c) in by_call.iter_mut().zip(calls) {
                *t += c;
            }
        }
        if (k + 1) % every == 0 {
            // Frames still pending are counted in the next window.
            samples.push(sample(
                ctx,
                k + 1,
                recording || record.contains(&(k + 1 - every)),
            ));
            if (k + 1) % (every * 10) == 0 {
                let s = samples[samples.len() - 1];
                eprintln!(
                    "frame {}: VmRSS {:.1} MiB, {:.0} s",
                    k + 1,
                    s.rss_kib as f64 / 1024.0,
                    start.elapsed().as_secs_f64()
                );
            }
        }
    }
    assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
    let stats = frame_stats(ctx);
    let elapsed = start.elapsed().as_secs_f64();
    let load_after = procfs::loadavg();
    unsafe { vrp_context_destroy(ctx) };
    let _ = std::fs::remove_dir_all(&folder);

    let last = *samples.last().expect("samples");
    let reference = samples
        .iter()
        .find(|s| s.frame == reference_frame)
        .copied()
        .unwrap_or(samples[0]);
    let minutes = |frame: usize| frame as f64 / 30.0 / 60.0;
    let after: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.frame >= reference_frame)
        .collect();
    let rss_slope = slope(
        &after
            .iter()
            .map(|s| (minutes(s.frame), s.rss_kib as f64))
            .collect::<Vec<_>>(),
    );
    let malloc_slope = slope(
        &after
            .iter()
            .map(|s| (minutes(s.frame), s.malloc_kib as f64))
            .collect::<Vec<_>>(),
    );
    // Allocations per processed frame in each window after the reference, outside recording.
    let mut main_per_frame = Vec::new();
    let mut others_per_frame = Vec::new();
    // The same windows' worker (and other threads') allocations, in all.
    let (mut others_total, mut others_frames) = (0u64, 0u64);
    for w in samples.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a.frame < reference_frame || b.recording {
            continue;
        }
        let fed = (b.frame - a.frame) as f64;
        let processed = (b.processed - a.processed).max(1) as f64;
        let main = (b.main_allocations - a.main_allocations) as f64;
        let all = (b.all_allocations - a.all_allocations) as f64;
        main_per_frame.push(main / fed);
        others_per_frame.push((all - main) / processed);
        others_total +=
            (b.all_allocations - a.all_allocations) - (b.main_allocations - a.main_allocations);
        others_frames += b.processed - a.processed;
    }
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;

    println!(
        "## Memory over a {:.1}-minute replay (1280x720, stream time)",
        minutes(frames)
    );
    println!(
        "\n{frames} frames in {elapsed:.0} s ({:.1} fps, load {load_before} → {load_after}); \
         {} processed, {} dropped, {} usable; {generation} calibrations converged; \
         recording during frames {}..{}.\n",
        frames as f64 / elapsed,
        stats.frames_processed,
        stats.frames_dropped,
        stats.frames_usable,
        record.start,
        record.end
    );
    println!(
        "RSS before rendering {:.1} MiB, with the {} rendered frames held by the bench {:.1} MiB.\n",
        rss_start as f64 / 1024.0,
        looped.frames.len(),
        rss_frames as f64 / 1024.0
    );
    println!("| | at start | after {:.1} min (reference) | at the end ({:.1} min) | end − reference | slope after the reference, KiB per min of stream |", minutes(reference_frame), minutes(frames));
    println!("|---|---|---|---|---|---|");
    let mib = |k: u64| k as f64 / 1024.0;
    println!(
        "| VmRSS MiB | {:.1} | {:.1} | {:.1} | {:+.2} | {rss_slope:+.1} |",
        mib(samples[0].rss_kib),
        mib(reference.rss_kib),
        mib(last.rss_kib),
        mib(last.rss_kib) - mib(reference.rss_kib)
    );
    println!(
        "| malloc in use MiB (Rust + C++) | {:.1} | {:.1} | {:.1} | {:+.2} | {malloc_slope:+.1} |",
        mib(samples[0].malloc_kib),
        mib(reference.malloc_kib),
        mib(last.malloc_kib),
        mib(last.malloc_kib) - mib(reference.malloc_kib)
    );
    // The same after the recording window, whose writer thread and buffers
    // raise the RSS once.
    let settled: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.frame >= record.end + every)
        .collect();
    if let (Some(a), Some(b)) = (settled.first(), settled.last()) {
        let points = |f: &dyn Fn(&Sample) -> u64| {
            settled
                .iter()
                .map(|s| (minutes(s.frame), f(s) as f64))
                .collect::<Vec<_>>()
        };
        let (lo, hi) = settled.iter().fold((u64::MAX, 0), |(lo, hi), s| {
            (lo.min(s.rss_kib), hi.max(s.rss_kib))
        });
        println!(
            "\nAfter the recording window (from {:.2} min, {} samples): VmRSS {:.1} → {:.1} MiB \
             (range {:.1}–{:.1}), slope {:+.1} KiB/min; malloc in use {:.1} → {:.1} MiB, slope {:+.1} KiB/min.",
            minutes(a.frame),
            settled.len(),
            mib(a.rss_kib),
            mib(b.rss_kib),
            mib(lo),
            mib(hi),
            slope(&points(&|s| s.rss_kib)),
            mib(a.malloc_kib),
            mib(b.malloc_kib),
            slope(&points(&|s| s.malloc_kib)),
        );
    }
    println!(
        "\nPeak RSS (VmHWM) {:.1} MiB; highest VmRSS sampled {:.1} MiB.\n",
        mib(last.hwm_kib),
        mib(samples.iter().map(|s| s.rss_kib).max().unwrap_or(0))
    );
    let (m_lo, m_hi) = range(&main_per_frame);
    let (o_lo, o_hi) = range(&others_per_frame);
    println!(
        "Rust-heap allocations per frame after the reference ({} windows of {every} frames, recording windows left out): \
         feeding thread mean {:.2} (range {m_lo:.2}–{m_hi:.2}); worker and other threads mean {:.1} (range {o_lo:.1}–{o_hi:.1}) per processed frame, \
         {others_total} in all over {others_frames} processed frames. Total Rust bytes allocated {:.1} MiB.",
        main_per_frame.len(),
        mean(&main_per_frame),
        mean(&others_per_frame),
        BYTES.load(Ordering::Relaxed) as f64 / 1048576.0
    );
    let per = |i: usize| by_call[i] as f64 / by_call_frames.max(1) as f64;
    println!(
        "\nFeeding thread, allocations per frame by call ({by_call_frames} frames): \
         3 × vrp_feed_vr_pose {:.2}, vrp_feed_frame {:.2}, vrp_calibration_begin {:.2} \
         (BUSY on most frames), vrp_get_transform {:.2}, vrp_frame_stats polls {:.2}.",
        per(0),
        per(1),
        per(2),
        per(3),
        per(4)
    );
    println!("\nSamples (frame, VmRSS MiB, malloc in use MiB):");
    let step = (samples.len() / 12).max(1);
    let line: Vec<String> = samples
        .iter()
        .step_by(step)
        .chain(std::iter::once(&last))
        .map(|s| format!("{} {:.1} {:.1}", s.frame, mib(s.rss_kib), mib(s.malloc_kib)))
        .collect();
    println!("{}", line.join("; "));
    assert_eq!(
        stats.frames_dropped, 0,
        "the feeder waits: no frame may be dropped"
    );
    assert_eq!(
        stats.frames_processed as usize, frames,
        "every frame processed"
    );
}
