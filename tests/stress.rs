//! Stress and fault tests of issue 16: concurrent saves through the ABI from
//! two contexts, kill -9 during saves, destroy with a huge frame in
//! detection, and many threads feeding and reading one context. The figures
//! they print are in docs/reliability.md.

use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::ptr::null_mut;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use vrparity::calibration::SavedCalibration;
use vrparity::camera::GrayImage;
use vrparity::ffi::*;
use vrparity::geometry::CameraIntrinsics;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};

/// A raw context pointer shared by the threads of one test: every exported
/// function but destroy may be called from any thread (the header's contract).
#[derive(Clone, Copy)]
struct Ctx(*mut VrpContext);
unsafe impl Send for Ctx {}
unsafe impl Sync for Ctx {}

impl Ctx {
    /// A method, not `.0`: closures then capture the whole `Ctx` (which is
    /// Send), not just its raw-pointer field.
    fn get(self) -> *mut VrpContext {
        self.0
    }
}

fn new_context() -> Ctx {
    let mut ctx = null_mut();
    assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
    Ctx(ctx)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vrparity-stress-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn c_path(p: &Path) -> CString {
    CString::new(p.to_str().unwrap()).unwrap()
}

/// A calibration result in the context, so that saves carry one.
fn load_a_result(ctx: Ctx, dir: &Path) {
    let mut rig = vrparity::synth::rig::SimRig::lab(3);
    rig.config.sample_count = 10;
    let mut s = vrparity::calibration::CalibrationSession::new(rig.config.clone());
    s.begin().unwrap();
    for i in 0..10 {
        let f = rig.frame(i, 0);
        s.feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .unwrap();
        s.feed_observation(
            f.timestamp_us,
            f.camera_from_table_marker,
            f.camera_from_head_marker,
        )
        .unwrap();
    }
    let seed = dir.join("seed.json");
    s.to_saved().save(&seed).unwrap();
    assert_eq!(
        unsafe { vrp_load(ctx.get(), c_path(&seed).as_ptr()) },
        VrpStatus::Ok
    );
}

/// Finding 1: two threads saving one path on one context lost ~40 % of the
/// saves and a loader saw thousands of truncated files; two contexts worse.
/// Two contexts, two saving threads each, a loading thread: 0 failures.
#[test]
fn concurrent_abi_saves_from_two_contexts_never_fail() {
    let dir = temp_dir("abi-saves");
    let path = dir.join("calibration.json");
    let contexts = [new_context(), new_context()];
    for &ctx in &contexts {
        load_a_result(ctx, &dir);
    }
    let file = c_path(&path);
    assert_eq!(
        unsafe { vrp_save(contexts[0].0, file.as_ptr()) },
        VrpStatus::Ok
    );
    let done = AtomicBool::new(false);
    let (failed_saves, bad_loads) = (AtomicU64::new(0), AtomicU64::new(0));
    std::thread::scope(|scope| {
        let loader = scope.spawn(|| {
            while !done.load(Ordering::Relaxed) {
                if let Err(e) = SavedCalibration::load(&path) {
                    eprintln!("load: {e}");
                    bad_loads.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
        let savers: Vec<_> = contexts
            .iter()
            .flat_map(|&ctx| [ctx, ctx])
            .map(|ctx| {
                let (file, failed) = (&file, &failed_saves);
                scope.spawn(move || {
                    for _ in 0..250 {
                        if unsafe { vrp_save(ctx.get(), file.as_ptr()) } != VrpStatus::Ok {
                            failed.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                })
            })
            .collect();
        for s in savers {
            s.join().unwrap();
        }
        done.store(true, Ordering::Relaxed);
        loader.join().unwrap();
    });
    assert_eq!(failed_saves.load(Ordering::Relaxed), 0);
    assert_eq!(bad_loads.load(Ordering::Relaxed), 0);
    for ctx in contexts {
        unsafe { vrp_context_destroy(ctx.get()) };
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The child of `kill_during_saves_leaves_the_old_or_the_new_file`: saves
/// forever from two threads (two contexts) until killed.
fn save_until_killed(path: &Path) -> ! {
    let dir = path.parent().unwrap();
    let contexts = [new_context(), new_context()];
    for &ctx in &contexts {
        load_a_result(ctx, dir);
    }
    let file = c_path(path);
    let threads: Vec<_> = contexts
        .into_iter()
        .map(|ctx| {
            let file = file.clone();
            std::thread::spawn(move || loop {
                assert_eq!(unsafe { vrp_save(ctx.get(), file.as_ptr()) }, VrpStatus::Ok);
            })
        })
        .collect();
    println!("saving");
    for t in threads {
        let _ = t.join();
    }
    std::process::exit(1)
}

/// Finding 1: kill -9 while two threads saved left the file at 0 bytes in 3
/// of 50 runs. 50 kills at varied moments: every file loads, old or new.
#[cfg(unix)]
#[test]
fn kill_during_saves_leaves_the_old_or_the_new_file() {
    use std::io::BufRead;
    if let Ok(path) = std::env::var("VRPARITY_STRESS_SAVE_CHILD") {
        save_until_killed(Path::new(&path));
    }
    let dir = temp_dir("kill");
    let path = dir.join("calibration.json");
    // The old calibration every kill must leave (or a whole new one).
    let ctx = new_context();
    load_a_result(ctx, &dir);
    assert_eq!(
        unsafe { vrp_save(ctx.get(), c_path(&path).as_ptr()) },
        VrpStatus::Ok
    );
    unsafe { vrp_context_destroy(ctx.get()) };
    for run in 0..50u64 {
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "kill_during_saves_leaves_the_old_or_the_new_file",
                "--nocapture",
            ])
            .env("VRPARITY_STRESS_SAVE_CHILD", &path)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until it saves, then kill it at a varied moment (0-19 ms later).
        let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
        assert!(
            lines.any(|l| l.is_ok_and(|l| l.contains("saving"))),
            "run {run}: the child never saved"
        );
        std::thread::sleep(Duration::from_micros(run * 397 % 20_000));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let loaded = SavedCalibration::load(&path);
        assert!(loaded.is_ok(), "run {run}: {:?}", loaded.err());
        assert!(loaded.unwrap().result.is_some(), "run {run}");
    }
    // Temporary files of killed saves may remain (never the destination's name).
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name();
        let name = name.to_string_lossy();
        assert!(name.ends_with(".json") || name.ends_with(".tmp~"), "{name}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Finding 7: destroy waited for the frame in detection, ~1 s at 16384²,
/// on the Editor's main thread. Destroy with such a frame in flight returns
/// within its 50 ms wait; asserted at 100 ms (the target) so that a
/// loaded machine's scheduling does not fail the test.
#[test]
fn destroy_with_a_16384_frame_in_detection_is_quick() {
    let side = VRP_MAX_FRAME_SIDE;
    let ctx = new_context();
    let k = CameraIntrinsics::d435i_like(side, side);
    let camera = VrpCameraConfig::from_intrinsics(&k, VRP_DICTIONARY_APRILTAG_36H11);
    assert_eq!(unsafe { vrp_set_camera(ctx.get(), &camera) }, VrpStatus::Ok);
    // Flat grey: thresholding a 16384² frame alone takes most of a second,
    // without the many candidates (and memory) a textured frame would add.
    let n = side as usize;
    let pixels = vec![128u8; n * n];
    let status = unsafe {
        vrp_feed_frame(
            ctx.get(),
            pixels.as_ptr(),
            side,
            side,
            side as i32,
            VRP_PIXEL_FORMAT_GRAY8,
            0,
        )
    };
    assert_eq!(status, VrpStatus::Ok);
    drop(pixels);
    // The worker has taken the frame once the queue is empty but a frame is pending.
    assert_eq!(
        unsafe { vrp_flush(ctx.get(), 20) },
        VrpStatus::Timeout,
        "detection of 16384² is slow"
    );
    let start = Instant::now();
    unsafe { vrp_context_destroy(ctx.get()) };
    let took = start.elapsed();
    println!(
        "destroy with a {side}² frame in detection: {:.1} ms",
        took.as_secs_f64() * 1e3
    );
    assert!(took < Duration::from_millis(100), "destroy took {took:?}");
}

fn rss_kib(field: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// Nine threads on one context: three feed frames, one VR poses, two read
/// the transform, one the status and detections, one saves and loads, one
/// recalibrates. Every status is a documented one, the transform is never
/// torn, memory stays flat. `VRPARITY_STRESS_SECONDS` (default 5; the
/// figures in docs/reliability.md are from 30).
#[test]
fn many_threads_feeding_and_reading_one_context() {
    let seconds: u64 = std::env::var("VRPARITY_STRESS_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let dir = temp_dir("threads");
    let mut sim = SimSession::new(Scenario::Sway, 640, 480, 5).unwrap();
    let mut frame = GrayImage::new(640, 480);
    sim.render_frame(0, &mut frame);
    let ctx = new_context();
    let config = VrpConfig {
        sample_count: 20,
        ..VrpConfig::from_core(&sim.rig.config)
    };
    assert_eq!(unsafe { vrp_set_config(ctx.get(), &config) }, VrpStatus::Ok);
    let camera =
        VrpCameraConfig::from_intrinsics(&sim.scene.intrinsics, VRP_DICTIONARY_APRILTAG_36H11);
    assert_eq!(unsafe { vrp_set_camera(ctx.get(), &camera) }, VrpStatus::Ok);

    let deadline = Instant::now() + Duration::from_secs(seconds);
    let clock = AtomicU64::new(1_000_000);
    let transform_calls = AtomicU64::new(0);
    let slowest_ns = AtomicU64::new(0);
    let unexpected = std::sync::Mutex::new(Vec::<String>::new());
    let check = |what: &str, s: VrpStatus, allowed: &[VrpStatus]| {
        if s != VrpStatus::Ok && !allowed.contains(&s) {
            unexpected.lock().unwrap().push(format!("{what}: {s:?}"));
        }
    };
    let rss_start = std::sync::Mutex::new(0u64);
    std::thread::scope(|scope| {
        for _ in 0..3 {
            scope.spawn(|| {
                while Instant::now() < deadline {
                    let t = clock.fetch_add(33_333, Ordering::Relaxed) as i64;
                    let s = unsafe {
                        vrp_feed_frame(
                            ctx.get(),
                            frame.pixels.as_ptr(),
                            640,
                            480,
                            640,
                            VRP_PIXEL_FORMAT_GRAY8,
                            t,
                        )
                    };
                    check("vrp_feed_frame", s, &[]);
                    std::thread::sleep(Duration::from_millis(10));
                }
            });
        }
        scope.spawn(|| {
            let mut t = 0i64;
            while Instant::now() < deadline {
                t = t.max(clock.load(Ordering::Relaxed) as i64 + 200_000);
                let vr = sim.vr_pose(t);
                let rig = VrpPose::from_core(&vr.world_from_rig);
                let eye = VrpPose::from_core(&vr.rig_from_center_eye);
                let s = unsafe { vrp_feed_vr_pose(ctx.get(), t, &rig, &eye) };
                check("vrp_feed_vr_pose", s, &[VrpStatus::CalibrationFailed]);
                t += VR_INTERVAL_US;
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        for _ in 0..2 {
            scope.spawn(|| {
                let mut pose = std::mem::MaybeUninit::<VrpPose>::uninit();
                let mut generation = 0u64;
                while Instant::now() < deadline {
                    let start = Instant::now();
                    let s =
                        unsafe { vrp_get_transform(ctx.get(), pose.as_mut_ptr(), &mut generation) };
                    let ns = start.elapsed().as_nanos() as u64;
                    slowest_ns.fetch_max(ns, Ordering::Relaxed);
                    transform_calls.fetch_add(1, Ordering::Relaxed);
                    check("vrp_get_transform", s, &[VrpStatus::NoResult]);
                    if s == VrpStatus::Ok {
                        let q = unsafe { pose.assume_init() }.rotation;
                        let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
                        if (norm - 1.0).abs() > 1e-3 {
                            unexpected
                                .lock()
                                .unwrap()
                                .push(format!("torn transform, |q| = {norm}"));
                        }
                    }
                }
            });
        }
        scope.spawn(|| {
            let mut info = std::mem::MaybeUninit::<VrpStatusInfo>::uninit();
            let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
            // Plain data: all zeros is a valid value.
            let mut buf = vec![unsafe { std::mem::zeroed::<VrpDetection>() }; 8];
            while Instant::now() < deadline {
                check(
                    "vrp_calibration_status",
                    unsafe { vrp_calibration_status(ctx.get(), info.as_mut_ptr()) },
                    &[],
                );
                check(
                    "vrp_frame_stats",
                    unsafe { vrp_frame_stats(ctx.get(), stats.as_mut_ptr()) },
                    &[],
                );
                let (mut n, mut ts) = (0usize, 0i64);
                let s = unsafe {
                    vrp_get_detections(ctx.get(), buf.as_mut_ptr(), buf.len(), &mut n, &mut ts)
                };
                // NO_RESULT until the first frame is processed.
                check(
                    "vrp_get_detections",
                    s,
                    &[VrpStatus::BufferTooSmall, VrpStatus::NoResult],
                );
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        scope.spawn(|| {
            let file = c_path(&dir.join("calibration.json"));
            while Instant::now() < deadline {
                check(
                    "vrp_save",
                    unsafe { vrp_save(ctx.get(), file.as_ptr()) },
                    &[],
                );
                // BUSY while collecting is documented.
                check(
                    "vrp_load",
                    unsafe { vrp_load(ctx.get(), file.as_ptr()) },
                    &[VrpStatus::Busy],
                );
                std::thread::sleep(Duration::from_millis(20));
            }
        });
        scope.spawn(|| {
            std::thread::sleep(Duration::from_millis(500));
            *rss_start.lock().unwrap() = rss_kib("VmRSS:");
            while Instant::now() < deadline {
                check(
                    "vrp_calibration_begin",
                    unsafe { vrp_calibration_begin(ctx.get()) },
                    &[VrpStatus::Busy],
                );
                std::thread::sleep(Duration::from_millis(700));
                check(
                    "vrp_calibration_cancel",
                    unsafe { vrp_calibration_cancel(ctx.get()) },
                    &[],
                );
            }
        });
    });
    let (rss_end, hwm) = (rss_kib("VmRSS:"), rss_kib("VmHWM:"));
    let mut stats = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
    unsafe { vrp_frame_stats(ctx.get(), stats.as_mut_ptr()) };
    let stats = unsafe { stats.assume_init() };
    unsafe { vrp_context_destroy(ctx.get()) };
    let rss_start = *rss_start.lock().unwrap();
    println!(
        "{seconds} s, 9 threads: {} vrp_get_transform calls, slowest {:.1} µs; frames received {} processed {} dropped {}; RSS {} MiB after 0.5 s, {} MiB at the end, peak {} MiB",
        transform_calls.load(Ordering::Relaxed),
        slowest_ns.load(Ordering::Relaxed) as f64 / 1e3,
        stats.frames_received,
        stats.frames_processed,
        stats.frames_dropped,
        rss_start / 1024,
        rss_end / 1024,
        hwm / 1024
    );
    let unexpected = unexpected.into_inner().unwrap();
    assert!(
        unexpected.is_empty(),
        "{} unexpected: {:?}",
        unexpected.len(),
        &unexpected[..unexpected.len().min(10)]
    );
    assert!(stats.frames_processed > 0);
    // Flat: the pools and queues are bounded (generous: other tests run in this process).
    assert!(
        rss_end < rss_start + 200 * 1024,
        "RSS grew from {rss_start} to {rss_end} KiB"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
