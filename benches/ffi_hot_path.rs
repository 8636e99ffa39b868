//! The plugin's hot path as the game calls it (issue 7, benchmarks 1 and 2):
//!
//! * `vrp_get_transform` per call, uncontended and while the detection worker
//!   is busy (another thread keeps feeding frames, so `FrameProcessor::process`
//!   runs back to back). Target ≤ 50 ns, never blocking.
//! * `vrp_feed_frame` on the caller's thread, 1280x720 bottom-up (negative
//!   stride, as Unity gives it) in RGBA32, BGRA32 and GRAY8, beside a plain
//!   `copy_from_slice` of the same bytes in the same run. Target ≤ 1.5x the
//!   copy for RGBA32.
//!
//!     cargo bench --bench ffi_hot_path
//!
//! The ratios are printed at the end (criterion prints the times). See
//! docs/performance.md for the figures and the machine.

use criterion::{criterion_group, Criterion, Throughput};
use std::hint::black_box;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use vrparity::camera::{FrameLayout, GrayImage, PixelFormat};
use vrparity::ffi::*;

mod common;
use common::{calibrated_context, encode_bottom_up, feed_bottom_up, identity_pose, Calibrated};

/// Mean time per iteration of each benchmark, for the ratios at the end.
static MEANS: Mutex<Vec<(String, f64)>> = Mutex::new(Vec::new());

/// Times `f` the way the ratios need it: mean ns per call over `iters` calls,
/// best of `rounds` (the least disturbed by the other processes).
fn best_mean_ns(rounds: usize, iters: u64, mut f: impl FnMut()) -> f64 {
    (0..rounds)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..iters {
                f();
            }
            start.elapsed().as_nanos() as f64 / iters as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// `cargo bench` passes `--bench`; without it (`cargo test --all-targets`)
/// this is a smoke run: criterion runs each benchmark once, and so few calls
/// are timed here that the figures mean nothing.
fn reps(n: usize) -> usize {
    if std::env::args().any(|a| a == "--bench") {
        n
    } else {
        n.min(3)
    }
}

/// The `q` quantile of sorted `t`.
fn pct(t: &[f64], q: f64) -> f64 {
    t[((t.len() - 1) as f64 * q).round() as usize]
}

fn record(name: &str, ns: f64) {
    MEANS.lock().unwrap().push((name.to_owned(), ns));
}

/// Keeps the detection worker busy: feeds the rendered frame whenever fewer
/// than two frames are pending, so the worker always has the next one ready
/// and this thread sleeps most of the time (it must not take the core the
/// measured thread runs on).
struct BusyWorker {
    stop: Arc<AtomicBool>,
    fed: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BusyWorker {
    fn start(ctx: *mut VrpContext, grey: &GrayImage, first_timestamp_us: i64) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let fed = Arc::new(AtomicU64::new(0));
        let pixels = grey.pixels.clone();
        let ctx = ctx as usize;
        let thread = {
            let (stop, fed) = (stop.clone(), fed.clone());
            std::thread::spawn(move || {
                let ctx = ctx as *mut VrpContext;
                let mut ts = first_timestamp_us;
                while !stop.load(Ordering::Relaxed) {
                    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
                    assert_eq!(
                        unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) },
                        VrpStatus::Ok
                    );
                    if unsafe { stats.assume_init() }.frames_pending < 2 {
                        let s = unsafe {
                            vrp_feed_frame(
                                ctx,
                                pixels.as_ptr(),
                                common::WIDTH,
                                common::HEIGHT,
                                common::WIDTH as i32,
                                VRP_PIXEL_FORMAT_GRAY8,
                                ts,
                            )
                        };
                        assert_eq!(s, VrpStatus::Ok);
                        ts += 33_333;
                        fed.fetch_add(1, Ordering::Relaxed);
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
        };
        BusyWorker {
            stop,
            fed,
            thread: Some(thread),
        }
    }

    fn stop(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().expect("feeder thread");
        }
        self.fed.load(Ordering::Relaxed)
    }
}

fn processed(ctx: *mut VrpContext) -> u64 {
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    assert_eq!(
        unsafe { vrp_frame_stats(ctx, stats.as_mut_ptr()) },
        VrpStatus::Ok
    );
    unsafe { stats.assume_init() }.frames_processed
}

fn get_transform(c: &mut Criterion, rig: &Calibrated) {
    let ctx = rig.ctx;
    let mut pose = identity_pose();
    let mut generation = 0u64;
    let mut call = || {
        let s = unsafe { vrp_get_transform(black_box(ctx), &mut pose, &mut generation) };
        black_box((s, &pose, generation));
        s
    };
    assert_eq!(call(), VrpStatus::Ok);

    let mut group = c.benchmark_group("get_transform");
    group.measurement_time(Duration::from_secs(3));
    assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
    group.bench_function("worker_idle", |b| b.iter(&mut call));
    record(
        "get_transform/worker_idle",
        best_mean_ns(5, reps(2_000_000) as u64, || {
            call();
        }),
    );

    let before = processed(ctx);
    let busy = BusyWorker::start(ctx, &rig.grey, rig.next_timestamp_us);
    // Let the worker get going before measuring.
    std::thread::sleep(Duration::from_millis(300));
    group.bench_function("worker_busy", |b| b.iter(&mut call));
    let mut not_ok = 0u64;
    let busy_ns = best_mean_ns(5, reps(2_000_000) as u64, || {
        if call() != VrpStatus::Ok {
            not_ok += 1;
        }
    });
    record("get_transform/worker_busy", busy_ns);
    // Batches of 1000 timed calls: a call that blocked on the worker would
    // show as batches of the order of a detection (milliseconds) in the high
    // percentiles; a rare single spike is this thread being descheduled.
    let mut batches: Vec<f64> = (0..reps(5_000))
        .map(|_| {
            let start = Instant::now();
            for _ in 0..1_000 {
                call();
            }
            start.elapsed().as_nanos() as f64 / 1_000.0
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    let fed = busy.stop();
    assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
    let frames = processed(ctx) - before;
    group.finish();
    println!(
        "get_transform with the worker busy: {frames} frames detected meanwhile ({fed} fed), \
         {not_ok} calls not OK; ns per call in batches of 1000: median {:.1}, p99 {:.1}, \
         p99.9 {:.1}, max {:.1}",
        pct(&batches, 0.5),
        pct(&batches, 0.99),
        pct(&batches, 0.999),
        pct(&batches, 1.0)
    );
}

fn feed_frame(c: &mut Criterion, rig: &Calibrated) {
    let ctx = rig.ctx;
    let mut group = c.benchmark_group("feed_frame_1280x720_bottom_up");
    group.sample_size(40);
    group.measurement_time(Duration::from_secs(4));
    let mut ts = rig.next_timestamp_us + 1_000_000_000;
    for (name, format, core_format) in [
        ("RGBA32", VRP_PIXEL_FORMAT_RGBA32, PixelFormat::Rgba32),
        ("BGRA32", VRP_PIXEL_FORMAT_BGRA32, PixelFormat::Bgra32),
        ("GRAY8", VRP_PIXEL_FORMAT_GRAY8, PixelFormat::Gray8),
    ] {
        let frame = encode_bottom_up(&rig.grey, format);
        group.throughput(Throughput::Bytes(frame.len() as u64));
        let mut copy = vec![0u8; frame.len()];
        let mut memcpy = || {
            copy.copy_from_slice(black_box(&frame));
            black_box(&copy);
        };
        group.bench_function(format!("{name}/memcpy"), |b| b.iter(&mut memcpy));
        let mut feed = || {
            ts += 33_333;
            assert_eq!(
                feed_bottom_up(ctx, black_box(&frame), format, ts),
                VrpStatus::Ok
            );
        };
        group.bench_function(format!("{name}/vrp_feed_frame"), |b| b.iter(&mut feed));
        // The conversion alone, without the queue and the argument checks.
        let layout = FrameLayout {
            width: common::WIDTH,
            height: common::HEIGHT,
            stride_bytes: -((frame.len() / common::HEIGHT as usize) as i64),
            format: core_format,
        };
        let mut grey = GrayImage::new(common::WIDTH, common::HEIGHT);
        let mut convert = || {
            grey.convert_from(&layout, black_box(&frame))
                .expect("convert");
            black_box(&grey);
        };
        group.bench_function(format!("{name}/convert_from"), |b| b.iter(&mut convert));

        // Interleaved single calls for the ratios, so that all three see the
        // same load; the median and the minimum (the least disturbed call).
        let mut times = [Vec::new(), Vec::new(), Vec::new()];
        for _ in 0..reps(300) {
            for (t, f) in
                times
                    .iter_mut()
                    .zip([&mut memcpy as &mut dyn FnMut(), &mut feed, &mut convert])
            {
                let start = Instant::now();
                f();
                t.push(start.elapsed().as_nanos() as f64);
            }
        }
        // Back to back, as criterion calls it: the worker cannot keep up, so
        // most frames are dropped (their buffers go back to the pool). The
        // copy alongside shows which part of the tail is descheduling.
        for (what, f) in [
            ("memcpy", &mut memcpy as &mut dyn FnMut()),
            ("vrp_feed_frame", &mut feed),
        ] {
            let mut t: Vec<f64> = (0..reps(300))
                .map(|_| {
                    let start = Instant::now();
                    f();
                    start.elapsed().as_nanos() as f64
                })
                .collect();
            let mean = t.iter().sum::<f64>() / t.len() as f64;
            t.sort_by(f64::total_cmp);
            println!(
                "{name} {what} back to back: median {:.3} ms, mean {:.3} ms, p90 {:.3} ms, \
                 p99 {:.3} ms, max {:.3} ms",
                pct(&t, 0.5) / 1e6,
                mean / 1e6,
                pct(&t, 0.9) / 1e6,
                pct(&t, 0.99) / 1e6,
                pct(&t, 1.0) / 1e6
            );
        }
        for (t, what) in times
            .iter_mut()
            .zip(["memcpy", "vrp_feed_frame", "convert_from"])
        {
            t.sort_by(f64::total_cmp);
            record(&format!("feed/{name}/{what}/median"), t[t.len() / 2]);
            record(&format!("feed/{name}/{what}/min"), t[0]);
        }
    }
    group.finish();
}

fn hot_path(c: &mut Criterion) {
    let rig = calibrated_context();
    get_transform(c, &rig);
    feed_frame(c, &rig);
}

criterion_group!(benches, hot_path);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    let means = MEANS.lock().unwrap();
    let get = |name: &str| {
        means
            .iter()
            .find(|(n, _)| n == name)
            .map(|&(_, v)| v)
            .unwrap_or(f64::NAN)
    };
    if means.is_empty() {
        return;
    }
    println!("\nSummary:");
    let idle = get("get_transform/worker_idle");
    let busy = get("get_transform/worker_busy");
    println!(
        "  vrp_get_transform (best mean of 5 x 2M calls): idle {idle:.1} ns, worker busy {busy:.1} ns (busy/idle {:.2}, target <= 50 ns)",
        busy / idle
    );
    for name in ["RGBA32", "BGRA32", "GRAY8"] {
        for stat in ["median", "min"] {
            let m = get(&format!("feed/{name}/memcpy/{stat}"));
            let f = get(&format!("feed/{name}/vrp_feed_frame/{stat}"));
            let k = get(&format!("feed/{name}/convert_from/{stat}"));
            println!(
                "  {name} ({stat} of 300): memcpy {:.3} ms, vrp_feed_frame {:.3} ms ({:.2}x memcpy), convert_from {:.3} ms ({:.2}x)",
                m / 1e6,
                f / 1e6,
                f / m,
                k / 1e6,
                k / m
            );
        }
    }
}
