//! Coverage of the reported standard errors (issue 13): over many simulated
//! sessions from our renderer (random rigs and camera placements, still /
//! sway / pitched / step / fast heads, 480p–1080p, noise and blur varied),
//! the true error must lie within 1, 2 and 3 reported standard errors about
//! as often as a Gaussian promises (68.3 / 95.4 / 99.7 %), for the yaw and for
//! each world axis of the head position, with no one-sided bias.
//!
//! `COVERAGE_SESSIONS` (default 200) sets the number of sessions; the table
//! in docs/accuracy.md was made with `cargo test --release --test coverage
//! -- --nocapture`. Diagnostics: `COVERAGE_VERBOSE` prints each session's
//! outcome (with the camera yaw error its table marker gives),
//! `COVERAGE_ONLY=<scenario or session number>` runs only those sessions,
//! `COVERAGE_CORNERS` prints the table marker's corner errors per frame and
//! `COVERAGE_DUMP=<path prefix>` writes each session's first frame as PNG.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use vrparity::calibration::{CalibrationResult, CalibrationSession, Convergence, SessionState};
use vrparity::camera::GrayImage;
use vrparity::geometry::yaw_of;
use vrparity::synth::rig::look_at;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};
use vrparity::vision::FrameProcessor;

/// One simulated session's outcome.
struct Outcome {
    scenario: Scenario,
    width: u32,
    /// True error / reported standard error: yaw, then x, y, z of the head position.
    yaw_z: Option<f64>,
    position_z: Option<[f64; 3]>,
    yaw_error_deg: f64,
    /// Frames (and seconds at 30 fps) the default stopping rule needed; `None`: it did not stop early.
    converged_after_frames: Option<usize>,
    frames: usize,
    usable: usize,
}

const SCENARIOS: [Scenario; 5] = [
    Scenario::Still,
    Scenario::Sway,
    Scenario::Pitched,
    Scenario::Step,
    Scenario::Fast,
];

/// Short sessions: enough to carry each scenario's story (the step and the
/// fast motion start after a still part), as few frames as that allows.
fn frames_of(s: Scenario) -> usize {
    match s {
        Scenario::Step => 45,
        Scenario::Fast => 66,
        _ => 20,
    }
}

fn scenario_of(k: u64) -> Scenario {
    SCENARIOS[k as usize % SCENARIOS.len()]
}

fn run_one(k: u64) -> Outcome {
    let mut rng = rand::rngs::StdRng::seed_from_u64(0xc0ffee ^ k);
    let scenario = scenario_of(k);
    // Mostly small frames (the detection is the cost), some large ones.
    let (width, height) = match rng.gen_range(0..10) {
        0..=5 => (640, 480),
        6..=7 => (960, 540),
        8 => (1280, 720),
        _ => (1920, 1080),
    };
    let mut sim = SimSession::new(scenario, width, height, 1000 + k).expect("session");
    sim.scene.noise_sigma = rng.gen_range(1.0..4.0);
    sim.scene.blur_sigma_px = rng.gen_range(0.5..1.3);
    // The camera somewhere on its tripod: the markers seen from varied angles
    // and distances, so that no one view's systematic error dominates.
    let eye = Vector3::new(
        rng.gen_range(-0.4..0.4),
        rng.gen_range(1.0..1.4),
        rng.gen_range(-2.3..-1.7),
    );
    let target = Vector3::new(rng.gen_range(-0.1..0.1), 1.1, 0.3);
    if std::env::var("COVERAGE_FIXED_CAMERA").is_err() {
        sim.rig.world_from_camera = look_at(eye, target);
        sim.scene.world_from_camera = sim.rig.world_from_camera;
    }

    let c = sim.rig.config.clone();
    let mut processor = FrameProcessor::new(
        sim.dictionary,
        sim.scene.intrinsics,
        c.table_marker,
        c.head_marker,
    )
    .expect("processor");
    let frames = frames_of(scenario);
    // All frames, targets never met: the standard errors of the whole session.
    let mut all = sim.rig.config.clone();
    // One more than the frames: the limit (and its verdict) never comes.
    all.sample_count = frames + 1;
    all.convergence = Convergence {
        target_position_std_error_mm: 0.0,
        target_yaw_std_error_deg: 0.0,
        min_samples: 2,
        timeout_us: vrparity::calibration::MAX_TIMEOUT_US,
    };
    let mut full = CalibrationSession::new(all);
    full.begin().unwrap();
    // The default stopping rule, on the same observations.
    let mut default = sim.rig.config.clone();
    default.sample_count = frames;
    let mut early = CalibrationSession::new(default);
    early.begin().unwrap();

    let mut image = GrayImage::new(width, height);
    let mut next_vr = 0i64;
    let (mut usable, mut converged_after) = (0, None);
    // Diagnostics (COVERAGE_VERBOSE): the camera's world yaw error that the
    // table marker's pose gives, per frame (it is shared by every sample).
    let mut table_yaw_errors = vec![];
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        while next_vr <= ts + VR_INTERVAL_US {
            let vr = sim.vr_pose(next_vr);
            for s in [&mut full, &mut early] {
                s.feed_vr_pose(vr.timestamp_us, vr.world_from_rig, vr.rig_from_center_eye)
                    .unwrap();
            }
            next_vr += VR_INTERVAL_US;
        }
        let obs = processor.process(&image).expect("detection");
        if let Some(t) = &obs.table {
            let est = c.world_from_table_marker * t.camera_from_marker.inverse();
            let e = est.rotation * sim.rig.world_from_camera.rotation.inverse();
            table_yaw_errors.push(yaw_of(&e).map_or(f64::NAN, f64::to_degrees));
        }
        if let (0, Ok(path)) = (i, std::env::var("COVERAGE_DUMP")) {
            vrparity::camera::write_png(&image, format!("{path}-{k}.png")).unwrap();
            eprintln!(
                "session {k}: blur {:.2} noise {:.2}",
                sim.scene.blur_sigma_px, sim.scene.noise_sigma
            );
        }
        if std::env::var("COVERAGE_CORNERS").is_ok() {
            if let (Some(m), Some(truth)) = (
                obs.markers.iter().find(|m| m.detection.id == obs.table_id),
                sim.scene.marker_corners_px(0),
            ) {
                let d = &m.detection;
                let err: Vec<String> = (0..4)
                    .map(|j| {
                        let e = d.corners_px[j] - truth[j];
                        format!("({:+.3},{:+.3})", e.x, e.y)
                    })
                    .collect();
                eprintln!(
                    "    frame {i}: table model {} edge {} corners {:?} errors {}",
                    d.model_refined,
                    d.edge_refined,
                    truth.map(|c| (c.x.round(), c.y.round())),
                    err.join(" ")
                );
            }
        }
        match obs.sample_poses() {
            Ok((table, head)) => {
                usable += 1;
                full.feed_marker_poses(ts, table, head).unwrap();
                let done = early.feed_marker_poses(ts, table, head).unwrap();
                if done.is_some()
                    && early.state() == SessionState::Converged
                    && converged_after.is_none()
                {
                    converged_after = Some(i + 1);
                }
            }
            Err(reason) => {
                full.reject_frame(ts, reason);
                early.reject_frame(ts, reason);
            }
        }
    }
    let result: Option<CalibrationResult> = full.finish_now().or(full.result().copied());
    let mut out = Outcome {
        scenario,
        width,
        yaw_z: None,
        position_z: None,
        yaw_error_deg: f64::NAN,
        converged_after_frames: converged_after,
        frames,
        usable,
    };
    if std::env::var("COVERAGE_VERBOSE").is_ok() {
        eprintln!(
            "session {k} {} {width}: {usable}/{frames} usable, state {:?}, rejected {:?}, se {:?}",
            scenario.name(),
            full.state(),
            full.status().rejected,
            result.map(|r| (
                r.quality.samples_used,
                r.quality.yaw_std_error_deg,
                r.quality.position_std_error_mm,
                r.quality.corner_noise_px
            ))
        );
    }
    let Some(r) = result else { return out };
    let q = r.quality;
    let truth = sim.rig.world_from_rig_true;
    let yaw_error = yaw_of(&(r.world_from_rig.rotation * truth.rotation.inverse())).unwrap();
    if std::env::var("COVERAGE_VERBOSE").is_ok() {
        let yaw_true =
            yaw_of(&(truth.rotation * sim.rig.world_from_rig_current.rotation.inverse()))
                .unwrap()
                .to_degrees();
        eprintln!(
            "  yaw error {:+.3}° se {:?} dof {:?}; rot {:+.3} pos {:?} (true {:+.3}); spread {:.3}; \
             camera yaw error from the table marker, mean over frames {:+.3}°",
            yaw_error.to_degrees(),
            q.yaw_std_error_deg,
            q.yaw_dof,
            q.yaw_from_rotation_deg,
            q.yaw_from_positions_deg,
            yaw_true,
            q.yaw_spread_deg,
            table_yaw_errors.iter().sum::<f64>() / table_yaw_errors.len().max(1) as f64
        );
    }
    out.yaw_error_deg = yaw_error.to_degrees();
    out.yaw_z = q.yaw_std_error_deg.map(|se| yaw_error.to_degrees() / se);
    // The head position the correction gives: the mean head marker of the
    // samples, in the rig frame, through the estimated and the true rig.
    let samples = full.samples();
    let in_rig: Vector3<f64> = samples
        .iter()
        .map(|s| (s.rig_from_center_eye * c.center_eye_from_head_marker).translation)
        .sum::<Vector3<f64>>()
        / samples.len().max(1) as f64;
    let d = r.world_from_rig.transform_point(&in_rig) - truth.transform_point(&in_rig);
    out.position_z = q
        .position_std_error_world_mm
        .map(|se| [0, 1, 2].map(|a| d[a] * 1e3 / se[a]));
    out
}

fn fraction_within(z: &[f64], k: f64) -> f64 {
    z.iter().filter(|v| v.abs() <= k).count() as f64 / z.len() as f64
}

#[test]
fn reported_standard_errors_cover_the_true_errors() {
    let n: u64 = std::env::var("COVERAGE_SESSIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    // COVERAGE_ONLY=<scenario or session number>: only those sessions (a diagnosis, not the test).
    let only = std::env::var("COVERAGE_ONLY").ok();
    let only = &only;
    let threads = std::thread::available_parallelism()
        .map_or(2, |t| t.get())
        .min(4) as u64;
    let outcomes: Vec<Outcome> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    (t..n)
                        .step_by(threads as usize)
                        .filter(|&k| {
                            only.as_deref()
                                .is_none_or(|o| scenario_of(k).name() == o || o.parse() == Ok(k))
                        })
                        .map(run_one)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let yaw: Vec<f64> = outcomes.iter().filter_map(|o| o.yaw_z).collect();
    let pos: Vec<f64> = outcomes
        .iter()
        .filter_map(|o| o.position_z)
        .flatten()
        .collect();
    let with_se = yaw.len();
    let frames: usize = outcomes.iter().map(|o| o.frames).sum();
    let usable: usize = outcomes.iter().map(|o| o.usable).sum();
    println!("{n} sessions, {with_se} with standard errors; {usable} of {frames} frames usable");
    println!("| | within 1 SE | within 2 SE | within 3 SE | mean error / SE |");
    println!("|---|---|---|---|---|");
    for (name, z) in [("yaw", &yaw), ("head position (per world axis)", &pos)] {
        println!(
            "| {name} | {:.1} % | {:.1} % | {:.1} % | {:+.2} |",
            100.0 * fraction_within(z, 1.0),
            100.0 * fraction_within(z, 2.0),
            100.0 * fraction_within(z, 3.0),
            z.iter().sum::<f64>() / z.len() as f64
        );
    }
    #[derive(Default)]
    struct Row {
        count: usize,
        early: usize,
        frames: Vec<usize>,
        errors: Vec<f64>,
        z: Vec<f64>,
    }
    let mut by_scenario: BTreeMap<&str, Row> = BTreeMap::new();
    for o in &outcomes {
        let e = by_scenario.entry(o.scenario.name()).or_default();
        e.count += 1;
        if let Some(f) = o.converged_after_frames {
            e.early += 1;
            e.frames.push(f);
        }
        if o.yaw_error_deg.is_finite() {
            e.errors.push(o.yaw_error_deg);
        }
        if let Some(z) = o.yaw_z {
            e.z.push(z);
        }
    }
    println!("| scenario | sessions | stopped early (converged) | median frames (s at 30 fps) | mean yaw error ° | yaw within 2 SE |");
    println!("|---|---|---|---|---|---|");
    for (name, mut row) in by_scenario {
        row.frames.sort_unstable();
        let median = row.frames.get(row.frames.len() / 2).copied();
        println!(
            "| {name} | {} | {} | {} | {:+.3} | {:.0} % |",
            row.count,
            row.early,
            median.map_or("–".into(), |m| format!("{m} ({:.2} s)", m as f64 / 30.0)),
            row.errors.iter().sum::<f64>() / row.errors.len().max(1) as f64,
            100.0 * fraction_within(&row.z, 2.0)
        );
    }
    println!(
        "| width | sessions | mean yaw error ° | yaw within 1 / 2 / 3 SE | mean yaw error / SE |"
    );
    println!("|---|---|---|---|---|");
    for w in [640, 960, 1280, 1920] {
        let of: Vec<&Outcome> = outcomes.iter().filter(|o| o.width == w).collect();
        let errors: Vec<f64> = of
            .iter()
            .map(|o| o.yaw_error_deg)
            .filter(|e| e.is_finite())
            .collect();
        let z: Vec<f64> = of.iter().filter_map(|o| o.yaw_z).collect();
        println!(
            "| {w} | {} | {:+.3} | {:.0} / {:.0} / {:.0} % | {:+.2} |",
            of.len(),
            errors.iter().sum::<f64>() / errors.len().max(1) as f64,
            100.0 * fraction_within(&z, 1.0),
            100.0 * fraction_within(&z, 2.0),
            100.0 * fraction_within(&z, 3.0),
            z.iter().sum::<f64>() / z.len().max(1) as f64
        );
    }

    assert!(
        with_se as f64 >= 0.95 * n as f64,
        "{with_se} of {n} sessions have a standard error"
    );
    // Tolerances: about two binomial standard deviations at 200 sessions
    // (3 per session for the position's axes), and a floor for the 3-SE tail.
    for (name, z, tol1, tol2) in [("yaw", &yaw, 0.08, 0.04), ("position", &pos, 0.06, 0.03)] {
        let (f1, f2, f3) = (
            fraction_within(z, 1.0),
            fraction_within(z, 2.0),
            fraction_within(z, 3.0),
        );
        assert!(
            (f1 - 0.683).abs() <= tol1,
            "{name}: {:.1} % within 1 SE",
            100.0 * f1
        );
        assert!(
            (f2 - 0.954).abs() <= tol2,
            "{name}: {:.1} % within 2 SE",
            100.0 * f2
        );
        assert!(f3 >= 0.98, "{name}: {:.1} % within 3 SE", 100.0 * f3);
        // No one-sided bias: the mean of error / SE within 0.25 of 0 (its
        // sampling standard deviation is 1/√n ≈ 0.07 at 200 sessions).
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        assert!(mean.abs() <= 0.25, "{name}: mean error / SE {mean:+.2}");
    }
}
