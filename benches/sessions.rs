//! Session benchmark (issue 4 targets, issue 7 benchmark 5): frames and
//! processing time from the first frame to a converged calibration, and the
//! accuracy reached, per scenario.
//!
//! The processing (VR poses and frames into `pipeline::Pipeline`, which
//! detects on the calling thread) is timed three ways: wall time, the CPU time
//! of the calling thread, and the CPU time of all the process's threads
//! (OpenCV's pool threads work for it too), both from the scheduler's
//! accounting (`/proc/self/task/*/schedstat`). Rendering is not counted.
//!
//!     cargo bench --bench sessions            # full run, markdown tables on stdout
//!
//! A second table times the convergence checks alone: a session fed the
//! (noisy) marker poses of a simulated rig directly, no rendering or
//! detection, with targets of 0 so that every sample from `min_samples` on
//! runs a check, to the sample limit.
//!
//! Without `--bench` (as `cargo test --all-targets` runs it) it does a one-seed
//! smoke run of two scenarios and checks that the numbers are finite.

use std::time::{Duration, Instant};
use vrparity::calibration::{CalibrationSession, Method};
use vrparity::camera::GrayImage;
use vrparity::geometry::median_of;
use vrparity::pipeline::Pipeline;
use vrparity::synth::rig::{PoseNoise, SimRig};
use vrparity::synth::session::{Scenario, SimSession, LATENCY_SCENARIO_US, VR_INTERVAL_US};

mod common;
use common::procfs;

/// CPU time of all live threads of the process, ns.
/// CPU time of the other threads of the process (OpenCV's pool), ns. They
/// are asleep between frames, so their scheduler figures are up to date.
fn other_threads_cpu_ns(this_tid: u32) -> u64 {
    procfs::threads()
        .iter()
        .filter(|(tid, _, _)| *tid != this_tid)
        .map(|(_, _, ns)| ns)
        .sum()
}

fn this_tid() -> u32 {
    std::fs::read_link("/proc/thread-self")
        .ok()
        .and_then(|p| p.file_name()?.to_str()?.parse().ok())
        .expect("/proc/thread-self")
}

struct Run {
    frames_to_result: usize,
    converged: bool,
    processing: Duration,
    /// CPU time of the processing: the calling thread's, and all threads'.
    thread_cpu_ns: u64,
    process_cpu_ns: u64,
    head_error_mm: f64,
    yaw_error_deg: f64,
    tilt_deg: f64,
    rejected_moving: u64,
}

fn run(scenario: Scenario, seed: u64, level_with_gravity: bool) -> Result<Run, String> {
    let (w, h) = (1280, 720);
    let mut sim = SimSession::new(scenario, w, h, seed)?;
    let mut config = sim.rig.config.clone();
    config.sample_count = scenario.default_frames();
    if scenario == Scenario::Latency {
        config.camera_latency_us = LATENCY_SCENARIO_US;
    }
    config.level_with_gravity = level_with_gravity;
    let accel = if level_with_gravity {
        sim.accel_readings(scenario.default_frames())
    } else {
        Vec::new()
    };
    let mut pipeline = Pipeline::new(config, sim.dictionary, sim.scene.intrinsics)?;
    let mut image = GrayImage::new(w, h);
    let mut vr_t = 0;
    let mut processing = Duration::ZERO;
    let (mut thread_cpu_ns, mut process_cpu_ns) = (0, 0);
    let frames = scenario.default_frames();
    let mut fed = 0;
    let tid = this_tid();
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        // Innermost the calling thread's reading, so it does not count the
        // (much longer) reading of every thread's figures.
        let others_before = other_threads_cpu_ns(tid);
        let thread_before = procfs::this_thread_cpu_ns();
        let start = Instant::now();
        // The accelerometer readings up to this frame, as a source delivers them.
        let upto = accel.partition_point(|a| a.timestamp_us <= ts);
        let from = accel.partition_point(|a| a.timestamp_us <= ts - sim.rig.frame_interval_us);
        if upto > from {
            pipeline.feed_accel(&accel[from..upto])?;
        }
        while vr_t <= ts + VR_INTERVAL_US {
            pipeline.feed_vr_pose(&sim.vr_pose(vr_t))?;
            vr_t += VR_INTERVAL_US;
        }
        pipeline.feed_frame(ts, &image)?;
        processing += start.elapsed();
        let thread_ns = procfs::this_thread_cpu_ns() - thread_before;
        thread_cpu_ns += thread_ns;
        process_cpu_ns += thread_ns + other_threads_cpu_ns(tid).saturating_sub(others_before);
        fed = i + 1;
        if pipeline.result().is_some() {
            break;
        }
    }
    let converged = pipeline.result().is_some();
    let rejected_moving = pipeline.status().rejected.head_moving;
    let report = pipeline.finish(sim.rig.config.method);
    let r = report.result.ok_or_else(|| {
        format!(
            "{}: {}",
            scenario.name(),
            report.failure.unwrap_or_default()
        )
    })?;
    let (head, yaw, tilt) = sim.errors(&r.world_from_rig);
    Ok(Run {
        frames_to_result: fed,
        converged,
        processing,
        thread_cpu_ns,
        process_cpu_ns,
        head_error_mm: head * 1e3,
        yaw_error_deg: yaw.to_degrees(),
        tilt_deg: tilt,
        rejected_moving,
    })
}

/// CPU time (µs, calling thread) of each of `reps` calibrations of `samples`
/// exact-but-noisy samples, every one from the 10th on a convergence check.
fn checks_alone(method: Method, samples: usize, levelled: bool, reps: usize) -> Vec<f64> {
    let mut rig = SimRig::lab(5);
    rig.noise = PoseNoise::typical();
    rig.set_table_tilt_deg(1.0);
    let frames: Vec<_> = (0..samples).map(|i| rig.frame(i, 0)).collect();
    let span_us = frames.last().map_or(0, |f| f.timestamp_us);
    let accel = rig.accel_samples(0, span_us);
    let mut config = rig.config.clone();
    config.sample_count = samples;
    config.method = method;
    config.level_with_gravity = levelled;
    config.convergence.target_position_std_error_mm = 0.0;
    config.convergence.target_yaw_std_error_deg = 0.0;
    config.convergence.min_samples = 10;
    let mut session = CalibrationSession::new(config);
    (0..reps)
        .map(|rep| {
            // Each calibration on its own stretch of the clock, with its readings.
            let offset_us = rep as i64 * 100_000_000;
            if levelled {
                let mut readings = accel.clone();
                for r in &mut readings {
                    r.timestamp_us += offset_us;
                }
                session.feed_accel(&readings).expect("finite readings");
            }
            session.begin().expect("valid configuration");
            let before = procfs::this_thread_cpu_ns();
            for f in &frames {
                let t = f.timestamp_us + offset_us;
                session
                    .feed_vr_pose(t, f.world_from_rig, f.rig_from_center_eye)
                    .expect("finite VR pose");
                session
                    .feed_observation(t, f.camera_from_table_marker, f.camera_from_head_marker)
                    .expect("finite marker poses");
            }
            let us = (procfs::this_thread_cpu_ns() - before) as f64 * 1e-3;
            assert_eq!(session.samples().len(), samples, "every sample taken");
            us
        })
        .collect()
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let (scenarios, seeds): (Vec<Scenario>, Vec<u64>) = if full {
        (
            Scenario::ALL
                .into_iter()
                .filter(|s| !s.is_drift())
                .collect(),
            (1..=5).collect(),
        )
    } else {
        (vec![Scenario::Still, Scenario::TiltedTable], vec![1])
    };
    // Every scenario as it comes, and the tilted table once more levelled
    // with the accelerometer (`level_with_gravity`).
    let runs_of = scenarios.iter().map(|&s| (s, false)).chain(
        scenarios
            .contains(&Scenario::TiltedTable)
            .then_some((Scenario::TiltedTable, true)),
    );
    println!(
        "OpenCV threads: {} (its default). Load {}.\n",
        opencv::core::get_num_threads().unwrap_or(0),
        procfs::loadavg()
    );
    println!("| scenario | targets met early | frames to result (median / max) | processing wall ms (median) | CPU ms, calling thread (median / max) | CPU ms, all threads (median / max) | CPU ms per frame, all threads (median) | head error mm (median / max) | yaw error ° (median / max) | floor tilt ° (max) | head-moving rejections |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for (scenario, levelled) in runs_of {
        let runs: Vec<Run> = seeds
            .iter()
            .map(|&s| run(scenario, s, levelled).unwrap_or_else(|e| panic!("{e}")))
            .collect();
        let col = |f: &dyn Fn(&Run) -> f64| runs.iter().map(f).collect::<Vec<f64>>();
        let frames = col(&|r| r.frames_to_result as f64);
        let ms = col(&|r| r.processing.as_secs_f64() * 1e3);
        let thread_ms = col(&|r| r.thread_cpu_ns as f64 * 1e-6);
        let process_ms = col(&|r| r.process_cpu_ns as f64 * 1e-6);
        let per_frame = col(&|r| r.process_cpu_ns as f64 * 1e-6 / r.frames_to_result as f64);
        let head = col(&|r| r.head_error_mm);
        let yaw = col(&|r| r.yaw_error_deg);
        let tilt = col(&|r| r.tilt_deg).into_iter().fold(0.0, f64::max);
        assert!(head.iter().chain(&yaw).all(|v| v.is_finite()));
        assert!(
            thread_ms.iter().all(|&v| v > 0.0),
            "the processing must show CPU time"
        );
        let max = |v: &[f64]| v.iter().copied().fold(f64::MIN, f64::max);
        println!(
            "| {} | {}/{} | {:.0} / {:.0} | {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.1} | {:.2} / {:.2} | {:.3} / {:.3} | {:.1e} | {} |",
            if levelled {
                format!("{}, levelled with gravity", scenario.name())
            } else {
                scenario.name().to_string()
            },
            runs.iter().filter(|r| r.converged).count(),
            runs.len(),
            median_of(&frames),
            max(&frames),
            median_of(&ms),
            median_of(&thread_ms),
            max(&thread_ms),
            median_of(&process_ms),
            max(&process_ms),
            median_of(&per_frame),
            median_of(&head),
            max(&head),
            median_of(&yaw),
            max(&yaw),
            tilt,
            runs.iter().map(|r| r.rejected_moving).sum::<u64>(),
        );
    }

    println!(
        "\nConvergence checks alone (exact-but-noisy poses of a simulated rig, no detection; \
         targets 0, so samples 10 to the limit each run one). Load {}.\n",
        procfs::loadavg()
    );
    println!(
        "| calibration | checks | CPU µs per calibration (median / min) | µs per check (median) |"
    );
    println!("| --- | --- | --- | --- |");
    let cases: &[(&str, Method, usize, bool, usize)] = if full {
        &[
            ("world-yaw, 30 samples", Method::WorldYaw, 30, false, 200),
            (
                "world-yaw, 30 samples, levelled with gravity",
                Method::WorldYaw,
                30,
                true,
                200,
            ),
            ("paper, 30 samples", Method::Paper, 30, false, 200),
            ("world-yaw, 300 samples", Method::WorldYaw, 300, false, 20),
        ]
    } else {
        &[("world-yaw, 30 samples", Method::WorldYaw, 30, true, 5)]
    };
    for &(name, method, samples, levelled, reps) in cases {
        let us = checks_alone(method, samples, levelled, reps);
        assert!(us.iter().all(|v| v.is_finite() && *v > 0.0));
        let checks = samples - 10 + 1;
        let min = us.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "| {name} | {checks} | {:.0} / {min:.0} | {:.1} |",
            median_of(&us),
            median_of(&us) / checks as f64
        );
    }
}
