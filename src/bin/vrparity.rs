//! The vrparity command line: `demo` runs the simulated rig end to end.

// One file per subcommand (DESIGN §8); the older ones still live here.
#[path = "vrparity/head_offset.rs"]
mod head_offset;

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use vrparity::calibration::{CalibrationResult, CalibrationSession, MarkerSpec, Method};
use vrparity::camera::RecordedSession;
use vrparity::geometry::{yaw_of, CameraIntrinsics, Pose};
use vrparity::pipeline::{replay, ReplayOptions, ReplayReport};
use vrparity::synth::rig::{PoseNoise, SimRig};
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::{Dictionary, FrameProcessor};

#[path = "vrparity/watch.rs"]
mod watch;

#[derive(Parser)]
#[command(
    name = "vrparity",
    version,
    about = "Align a VR rig with the real world using fiducial markers"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// How a recorded session is calibrated (`replay`, `report`).
#[derive(clap::Args)]
struct ReplayArgs {
    #[arg(long, default_value = "world-yaw")]
    method: Method,
    /// Most samples per calibration (default: every frame of the session); it
    /// stops earlier once the standard errors meet the targets.
    #[arg(long)]
    samples: Option<usize>,
    /// Camera latency to compensate, milliseconds: a frame stamped t was captured at t − latency.
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Level the real branch with the session's accelerometer (accel.csv): for
    /// a table marker mounted tilted relative to its virtual twin.
    #[arg(long)]
    level_with_gravity: bool,
    /// Samples collected before the calibration may stop at its precision
    /// targets (default 10); the session's frame count uses every frame.
    #[arg(long)]
    min_samples: Option<usize>,
}

impl ReplayArgs {
    fn options(&self) -> Result<ReplayOptions, String> {
        if !(self.latency_ms.is_finite() && (0.0..=2000.0).contains(&self.latency_ms)) {
            return Err(format!(
                "--latency-ms {:?} must be between 0 and 2000",
                self.latency_ms
            ));
        }
        if let Some(n) = self.samples {
            let max = vrparity::calibration::MAX_SAMPLE_COUNT;
            if !(1..=max).contains(&n) {
                return Err(format!("--samples {n} must be between 1 and {max}"));
            }
        }
        if let Some(n) = self.min_samples {
            let max = vrparity::calibration::MAX_SAMPLE_COUNT;
            if !(1..=max).contains(&n) {
                return Err(format!("--min-samples {n} must be between 1 and {max}"));
            }
        }
        Ok(ReplayOptions {
            method: self.method,
            sample_count: self.samples,
            camera_latency_us: (self.latency_ms * 1e3).round() as i64,
            level_with_gravity: self.level_with_gravity,
            min_samples: self.min_samples,
        })
    }
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the rig (camera, table marker, head marker, offset tracking space) and calibrate it.
    Demo {
        /// Random seed of the simulated rig.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Samples averaged per calibration.
        #[arg(long, default_value_t = 30)]
        samples: usize,
        /// Skip rendering and detection: feed noisy marker poses directly.
        #[arg(long)]
        poses: bool,
        /// Camera resolution of the rendered frames (640x480, 1280x720 or 1920x1080).
        #[arg(long, default_value = "1280x720")]
        resolution: String,
    },
    /// Calibrate from a recorded session folder (session.json, frames.csv, vr_poses.csv).
    Replay {
        folder: PathBuf,
        #[command(flatten)]
        options: ReplayArgs,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Measure the head marker's mounting (center_eye_from_head_marker) and the
    /// camera latency from a session of the head turning and nodding in front of the camera.
    HeadOffset {
        folder: PathBuf,
        /// Largest camera latency searched, milliseconds.
        #[arg(long, default_value_t = 300.0)]
        max_latency_ms: f64,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Write a simulated session (rendered frames and VR poses) to a folder.
    Synth {
        /// still, sway, pitched, step, fast, occluded, distractors, latency,
        /// tilted-table, head-offset, recenter, camera-bump or table-moved.
        #[arg(long, default_value = "still")]
        scenario: Scenario,
        #[arg(long)]
        out: PathBuf,
        /// Frames at 30 fps (default: enough for the scenario, 30–90).
        #[arg(long)]
        frames: Option<usize>,
        #[arg(long, default_value_t = 1280)]
        width: u32,
        #[arg(long, default_value_t = 720)]
        height: u32,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Camera latency put into the frame timestamps, milliseconds
        /// (default: the scenario's, 80 for latency, else 0).
        #[arg(long)]
        latency_ms: Option<f64>,
        /// The frame of the event of recenter, camera-bump and table-moved (default 75).
        #[arg(long)]
        at: Option<usize>,
    },
    /// Calibrate on a recorded session's first frames, then watch the rest for
    /// drift (a VR recenter, a bumped camera, a moved table).
    Watch(watch::WatchArgs),
    /// Draw a PNG of a recorded session's calibration: real and virtual head-marker
    /// positions before and after (top-down and side views) and per-sample residuals.
    Report {
        folder: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        options: ReplayArgs,
    },
    /// Detect markers in an image and print them (and their poses) as JSON.
    Detect {
        image: PathBuf,
        /// Camera intrinsics: the `camera` object of session.json, as a file.
        #[arg(long)]
        camera: PathBuf,
        #[arg(long, default_value = "APRILTAG_36h11")]
        dictionary: Dictionary,
        /// Marker sizes for poses, as id:millimetres, e.g. 0:150,1:80.
        #[arg(long, default_value = "0:150,1:80")]
        sizes: String,
        /// Write a PNG with ids, corners and axes drawn.
        #[arg(long)]
        overlay: Option<PathBuf>,
    },
    /// Write a print-ready marker sheet at true scale (SVG or PNG at 300 dpi) with a ruler.
    Markers {
        #[arg(long, default_value = "APRILTAG_36h11")]
        dictionary: Dictionary,
        /// Comma-separated marker ids.
        #[arg(long, default_value = "0,1")]
        ids: String,
        /// Edge of the outer black square, millimetres.
        #[arg(long, default_value_t = 150.0)]
        size_mm: f64,
        /// Output file; .svg or .png.
        #[arg(long)]
        out: PathBuf,
    },
    /// List the connected RealSense cameras: serial, firmware, colour modes and intrinsics.
    Cameras {
        /// Print one JSON array instead of the readable list.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Demo {
            seed,
            samples,
            poses,
            resolution,
        } => {
            if poses {
                demo(seed, samples)
            } else {
                parse_resolution(&resolution).and_then(|(w, h)| demo_rendered(seed, samples, w, h))
            }
        }
        Command::Replay {
            folder,
            options,
            json,
        } => options
            .options()
            .and_then(|o| replay_command(&folder, o, json)),
        Command::HeadOffset {
            folder,
            max_latency_ms,
            json,
        } => head_offset::run(&folder, max_latency_ms, json),
        Command::Synth {
            scenario,
            out,
            frames,
            width,
            height,
            seed,
            latency_ms,
            at,
        } => synth_command(
            scenario,
            &out,
            frames,
            (width, height),
            seed,
            latency_ms,
            at,
        ),
        Command::Watch(args) => watch::watch_command(&args),
        Command::Report {
            folder,
            out,
            options,
        } => options
            .options()
            .and_then(|o| report_command(&folder, &out, o)),
        Command::Detect {
            image,
            camera,
            dictionary,
            sizes,
            overlay,
        } => detect_command(&image, &camera, dictionary, &sizes, overlay.as_deref()),
        Command::Markers {
            dictionary,
            ids,
            size_mm,
            out,
        } => markers_command(dictionary, &ids, size_mm, &out),
        Command::Cameras { json } => cameras_command(json),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vrparity: {e}");
            ExitCode::FAILURE
        }
    }
}

fn describe(p: &Pose) -> String {
    format!(
        "pos ({:+.4}, {:+.4}, {:+.4}) m, yaw {:+8.3}°",
        p.translation.x,
        p.translation.y,
        p.translation.z,
        yaw_of(&p.rotation).map(f64::to_degrees).unwrap_or(f64::NAN)
    )
}

/// One bar on stderr at a time, per label. indicatif draws nothing when stderr
/// is not a terminal, so logs and pipes get no `\r` frames.
fn progress_bar(label: &str, fraction: f64) {
    static BAR: std::sync::Mutex<Option<indicatif::ProgressBar>> = std::sync::Mutex::new(None);
    let mut current = BAR.lock().unwrap_or_else(|e| e.into_inner());
    if current.as_ref().is_some_and(|b| b.message() != label) {
        if let Some(b) = current.take() {
            b.abandon();
        }
    }
    let bar = current.get_or_insert_with(|| {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("  {msg:<28} [{bar:30}] {percent:>3}%")
                .expect("a valid template")
                .progress_chars("#>-"),
        );
        b.set_message(label.to_string());
        b
    });
    bar.set_position((fraction.clamp(0.0, 1.0) * 1000.0).round() as u64);
    if fraction >= 1.0 {
        bar.finish();
        *current = None;
    }
}

struct Row {
    method: Method,
    estimate: Pose,
    head_error_mm: f64,
    yaw_error_deg: f64,
    tilt_deg: f64,
    used: usize,
    rejected: usize,
}

/// The demo compares the methods on the same samples: no early stop, and no
/// failure for samples that disagree (the paper method's often do).
fn compare_on_all_samples(samples: usize) -> vrparity::calibration::Convergence {
    vrparity::calibration::Convergence {
        // The largest targets the configuration accepts: never the reason to stop.
        target_position_std_error_mm: vrparity::calibration::MAX_POSITION_M * 1000.0,
        target_yaw_std_error_deg: 180.0,
        min_samples: samples,
        ..Default::default()
    }
}

impl Row {
    /// `errors`: head-position error (m), yaw error (rad), floor tilt (deg) against the truth.
    fn new(method: Method, r: &CalibrationResult, errors: (f64, f64, f64)) -> Row {
        let (head, yaw, tilt) = errors;
        Row {
            method,
            estimate: r.world_from_rig,
            head_error_mm: head * 1e3,
            yaw_error_deg: yaw.to_degrees(),
            tilt_deg: tilt,
            used: r.quality.samples_used,
            rejected: r.quality.samples_rejected,
        }
    }
}

/// Runs one calibration through the same session the plugin uses, feeding VR
/// poses and marker observations frame by frame.
fn run(rig: &SimRig, method: Method, samples: usize, label: &str) -> Result<Row, String> {
    let mut rig = rig.clone();
    rig.config.method = method;
    rig.config.sample_count = samples;
    rig.config.convergence = compare_on_all_samples(samples);
    let mut session = CalibrationSession::new(rig.config.clone());
    session.begin().map_err(|e| e.to_string())?;
    let mut result = None;
    let mut i = 0;
    while result.is_none() {
        if i > samples * 4 {
            return Err(format!("{label}: no result after {i} frames"));
        }
        let f = rig.frame(i, 0);
        session
            .feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
            .map_err(|e| e.to_string())?;
        result = session
            .feed_observation(
                f.timestamp_us,
                f.camera_from_table_marker,
                f.camera_from_head_marker,
            )
            .map_err(|e| e.to_string())?;
        progress_bar(label, session.status().progress);
        i += 1;
    }
    let r = result.expect("loop ends with a result");
    let t = (i - 1) as f64 * rig.frame_interval_us as f64 * 1e-6;
    Ok(Row::new(method, &r, rig.errors(&r.world_from_rig, t)))
}

fn parse_resolution(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once('x')
        .ok_or_else(|| format!("--resolution '{s}' is not WIDTHxHEIGHT"))?;
    let w: u32 = w
        .parse()
        .map_err(|_| format!("--resolution: bad width '{w}'"))?;
    let h: u32 = h
        .parse()
        .map_err(|_| format!("--resolution: bad height '{h}'"))?;
    vrparity::synth::session::check_frame_size(w, h).map_err(|e| format!("--resolution: {e}"))?;
    Ok((w, h))
}

fn print_report(all: &[(&str, Vec<Row>)]) {
    println!("report                        method      head error   yaw error   floor tilt   samples (rejected)");
    for (name, rows) in all {
        for r in rows {
            println!(
                "  {:<28}{:<12}{:>8.2} mm {:>9.3}° {:>10.3e}°   {:>4} ({})",
                name,
                r.method.name(),
                r.head_error_mm,
                r.yaw_error_deg,
                r.tilt_deg,
                r.used,
                r.rejected
            );
        }
    }
    println!("\nhead error: distance between where the calibrated rig puts the head marker and where it is;");
    println!("yaw error: rotation about the vertical between the calibrated and the true rig;");
    println!("floor tilt: angle between the calibrated and the true rig's up axes.");
    println!("world-yaw restricts the correction about world +Y: the floor never tilts.");
    println!("paper restricts about the head marker's own Y axis: a pitched head tilts the floor.");
}

/// The demo on rendered frames: every frame goes through detection, our corner
/// refinement, IPPE pose and the calibration session, as in the plugin.
fn demo_rendered(seed: u64, samples: usize, width: u32, height: u32) -> Result<(), String> {
    use vrparity::camera::GrayImage;
    use vrparity::pipeline::Pipeline;
    use vrparity::synth::session::VR_INTERVAL_US;
    println!(
        "vrparity demo — simulated rig, rendered {width}x{height} frames through the detector"
    );
    println!(
        "  camera 2 m in front of the table; table marker 15 cm; head marker 8 cm at about 2.6 m"
    );
    println!(
        "  frames rendered exactly (area coverage), blur σ 0.8 px, noise σ 2 grey levels, clutter"
    );
    println!("  {samples} samples per calibration (30 fps camera, 90 Hz VR tracking)\n");
    let mut all = Vec::new();
    for (name, scenario) in [
        ("level head, still", Scenario::Still),
        ("level head, swaying", Scenario::Sway),
        ("head pitched 20°, rolled 5°", Scenario::Pitched),
    ] {
        let mut sim = SimSession::new(scenario, width, height, seed)?;
        println!("scenario: {name}");
        println!("  true rig      {}", describe(&sim.rig.world_from_rig_true));
        println!(
            "  current rig   {}",
            describe(&sim.rig.world_from_rig_current)
        );
        let methods = [Method::WorldYaw, Method::Paper];
        let mut pipelines = methods
            .iter()
            .map(|&method| {
                let mut config = sim.rig.config.clone();
                config.method = method;
                config.sample_count = samples;
                config.convergence = compare_on_all_samples(samples);
                Pipeline::new(config, sim.dictionary, sim.scene.intrinsics)
            })
            .collect::<Result<Vec<_>, String>>()?;
        let mut image = GrayImage::new(width, height);
        let mut vr_t = 0;
        let max_frames = samples * 3;
        for i in 0..max_frames {
            let ts = sim.render_frame(i, &mut image);
            while vr_t <= ts + VR_INTERVAL_US {
                let pose = sim.vr_pose(vr_t);
                for p in &mut pipelines {
                    p.feed_vr_pose(&pose)?;
                }
                vr_t += VR_INTERVAL_US;
            }
            for p in pipelines.iter_mut().filter(|p| p.result().is_none()) {
                p.feed_frame(ts, &image)?;
            }
            progress_bar(name, pipelines[0].status().progress);
            if pipelines.iter().all(|p| p.result().is_some()) {
                break;
            }
        }
        let mut rows = Vec::new();
        for (p, method) in pipelines.into_iter().zip(methods) {
            let report = p.finish(method);
            let r = report.result.ok_or_else(|| {
                format!(
                    "{name}, {method}: {}",
                    report.failure.as_deref().unwrap_or("no result")
                )
            })?;
            println!("  {:<10}    {}", method.name(), describe(&r.world_from_rig));
            rows.push(Row::new(method, &r, sim.errors(&r.world_from_rig)));
        }
        println!();
        all.push((name, rows));
    }
    print_report(&all);
    Ok(())
}

fn demo(seed: u64, samples: usize) -> Result<(), String> {
    println!("vrparity demo — simulated rig (pose-level marker noise)");
    println!("  camera 2 m in front of the table; table marker 15 cm; head marker 8 cm");
    println!(
        "  noise per marker pose: {:.1} mm depth, {:.1} mm lateral, {:.1}° rotation, {:.0}% flipped (IPPE ambiguity)",
        PoseNoise::typical().depth_m * 1e3,
        PoseNoise::typical().lateral_m * 1e3,
        PoseNoise::typical().rotation_rad.to_degrees(),
        PoseNoise::typical().flip_probability * 100.0
    );
    println!("  {samples} samples per calibration (30 fps)\n");
    let mut all = Vec::new();
    for (name, pitch_deg) in [("level head", 0.0), ("head pitched 20°", 20.0)] {
        let mut rig = SimRig::lab(seed);
        rig.noise = PoseNoise::typical();
        rig.head.pitch = f64::to_radians(pitch_deg);
        println!("scenario: {name}");
        println!("  true rig      {}", describe(&rig.world_from_rig_true));
        println!("  current rig   {}", describe(&rig.world_from_rig_current));
        let mut rows = Vec::new();
        for method in [Method::WorldYaw, Method::Paper] {
            rows.push(run(&rig, method, samples, &format!("{name}, {method}"))?);
        }
        for r in &rows {
            println!("  {:<10}    {}", r.method.name(), describe(&r.estimate));
        }
        println!();
        all.push((name, rows));
    }
    print_report(&all);
    Ok(())
}

fn replay_command(
    folder: &std::path::Path,
    options: ReplayOptions,
    json: bool,
) -> Result<(), String> {
    let session = RecordedSession::load(folder)?;
    let long = session.frames.len() > 30 && !json && std::io::stderr().is_terminal();
    let report = replay(&session, options, |f| {
        if long {
            progress_bar("replaying", f)
        }
    })?;
    if json {
        println!("{}", replay_json(&report));
    } else {
        print_replay(folder, &report);
    }
    match report.result {
        Some(_) => Ok(()),
        None => Err(format!(
            "calibration failed: {}",
            report.failure.as_deref().unwrap_or("no usable frames")
        )),
    }
}

fn replay_json(report: &ReplayReport) -> String {
    let q = report.result.map(|r| r.quality);
    let value = serde_json::json!({
        "state": report.status.state,
        "failure_reason": report.status.failure_reason,
        "finish_reason": report.status.finish_reason,
        "precision_not_reached": q.map(|q| q.warnings.precision_not_reached),
        "yaw_std_error_deg": q.and_then(|q| q.yaw_std_error_deg),
        "yaw_ci95_deg": q.and_then(|q| q.yaw_ci95_deg),
        "position_std_error_mm": q.and_then(|q| q.position_std_error_mm),
        "position_ci95_mm": q.and_then(|q| q.position_ci95_mm),
        "rejected": report.status.rejected,
        "method": report.method,
        "world_from_rig": report.result.map(|r| r.world_from_rig),
        "samples_used": q.map_or(0, |q| q.samples_used),
        "samples_rejected": q.map_or(0, |q| q.samples_rejected),
        "quality": q,
        "level": q.map(|q| serde_json::json!({
            "checked": q.level_angle_deg.is_some(),
            "angle_deg": q.level_angle_deg,
            "readings": q.level_readings,
            "levelled_with_gravity": q.levelled_with_gravity,
            "table_marker_tilted": q.warnings.table_marker_tilted,
        })),
        "frames": report.frames,
        "failure": report.failure,
    });
    serde_json::to_string_pretty(&value).expect("plain JSON values")
}

fn print_replay(folder: &std::path::Path, report: &ReplayReport) {
    let f = &report.frames;
    let r = &report.status.rejected;
    println!("session {}", folder.display());
    println!(
        "  frames        {} read, {} with both markers ({} ambiguous, resolved), {} samples",
        f.frames, f.usable, f.ambiguous_pose, report.status.samples_collected
    );
    println!(
        "  rejected      {} table marker not seen, {} head marker not seen, {} duplicate id, {} no VR pose,",
        r.table_marker_not_seen, r.head_marker_not_seen, r.duplicate_id, report.status.samples_without_vr_pose
    );
    println!(
        "                {} reprojection error, {} marker too small, {} ambiguous, {} head moving",
        r.reprojection_error, r.marker_too_small, r.ambiguous, r.head_moving
    );
    match &report.result {
        Some(r) => {
            let q = &r.quality;
            println!("  method        {}", report.method);
            println!("  new rig       {}", describe(&r.world_from_rig));
            println!(
                "  samples       {} used, {} rejected as outliers",
                q.samples_used, q.samples_rejected
            );
            println!("  state         {}", state_sentence(&report.status));
            println!(
                "  position      {} (residual {:.2} mm RMS)",
                plus_minus(
                    q.position_std_error_mm,
                    q.position_ci95_mm,
                    q.position_dof,
                    "mm",
                    2
                ),
                q.position_residual_rms_mm
            );
            println!(
                "  yaw           {} (spread {:.3}°)",
                plus_minus(q.yaw_std_error_deg, q.yaw_ci95_deg, q.yaw_dof, "°", 3),
                q.yaw_spread_deg
            );
            println!(
                "  tilt          discarded {:.3}°, floor tilt {:.1e}°",
                q.discarded_tilt_deg, q.floor_tilt_deg
            );
            match q.level_angle_deg {
                Some(angle) => println!(
                    "  level         table marker {angle:.3}° off gravity ({} accelerometer readings){}",
                    q.level_readings,
                    if q.levelled_with_gravity {
                        "; real branch levelled with gravity"
                    } else {
                        ""
                    }
                ),
                None => println!("  level         not checked (no accelerometer readings)"),
            }
            let w = &q.warnings;
            if w.table_marker_tilted {
                println!(
                    "  WARNING       the table marker is mounted {:.2}° off its virtual twin relative to gravity (≈ {:.0} mm at 1 m): level it, move its twin, or use --level-with-gravity",
                    q.level_angle_deg.unwrap_or(0.0),
                    q.level_angle_deg.unwrap_or(0.0).to_radians().tan() * 1000.0
                );
            }
            if w.levelling_not_applied {
                println!("  WARNING       levelling with gravity was asked for, but there were no accelerometer readings: not levelled");
            }
            if w.large_tilt_discarded {
                println!("  WARNING       the restriction discarded {:.2}° of pitch/roll: is the table marker level with its virtual twin, and the head-marker offset right?", q.discarded_tilt_deg);
            }
            if w.precision_not_reached {
                println!("  WARNING       stopped at the sample limit before reaching the target precision");
            }
            if w.many_outliers {
                println!("  WARNING       more than a quarter of the samples were outliers");
            }
            if w.rotation_yaw_discarded {
                println!(
                    "  WARNING       the head marker's rotation gave a yaw {} off its trajectory's, beyond both errors: the trajectory's yaw was kept",
                    q.yaw_from_positions_deg.map_or("far".into(), |p| format!(
                        "{:.2}°",
                        (q.yaw_from_rotation_deg - p + 540.0).rem_euclid(360.0) - 180.0
                    ))
                );
            }
        }
        None => println!(
            "  no result: {}",
            report.failure.as_deref().unwrap_or("no usable frames")
        ),
    }
}

fn synth_command(
    scenario: Scenario,
    out: &std::path::Path,
    frames: Option<usize>,
    (width, height): (u32, u32),
    seed: u64,
    latency_ms: Option<f64>,
    at: Option<usize>,
) -> Result<(), String> {
    vrparity::synth::session::check_frame_size(width, height).map_err(|e| format!("--{e}"))?;
    // Into an existing session, the old frames beyond the new count would stay behind.
    if std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some()) {
        return Err(format!(
            "{}: the folder exists and is not empty; synth writes a new session into a new or empty folder",
            out.display()
        ));
    }
    let mut sim = SimSession::new(scenario, width, height, seed)?;
    if let Some(ms) = latency_ms {
        if !(ms.is_finite() && (0.0..=10_000.0).contains(&ms)) {
            return Err(format!("--latency-ms {ms:?} must be between 0 and 10000"));
        }
        sim.latency_us = (ms * 1e3).round() as i64;
    }
    let frames = frames.unwrap_or(scenario.default_frames());
    if frames == 0 {
        return Err("--frames must be at least 1".into());
    }
    if let Some(at) = at {
        if !scenario.is_drift() {
            return Err(format!(
                "--at applies to the recenter, camera-bump and table-moved scenarios, not '{scenario}'"
            ));
        }
        if at >= frames {
            return Err(format!(
                "--at {at} must be below the session's {frames} frames"
            ));
        }
        sim.set_event_frame(at);
    }
    sim.write(out, frames)?;
    println!(
        "wrote {} frames of scenario '{}' to {}",
        frames,
        scenario.name(),
        out.display()
    );
    println!("  true rig      {}", describe(&sim.rig.world_from_rig_true));
    println!(
        "  current rig   {}",
        describe(&sim.rig.world_from_rig_current)
    );
    if scenario == Scenario::HeadOffset {
        println!(
            "  head marker   really at {} (session.json has the nominal {}); latency {} ms",
            describe(&sim.rig.center_eye_from_real_head_marker()),
            describe(&sim.rig.config.center_eye_from_head_marker),
            sim.latency_us as f64 / 1e3
        );
    }
    Ok(())
}

fn report_command(
    folder: &std::path::Path,
    out: &std::path::Path,
    options: ReplayOptions,
) -> Result<(), String> {
    let trace = vrparity::report::write_report(folder, out, options)?;
    match trace.result {
        Some(r) => println!(
            "wrote {}: {} samples, residual {:.2} mm RMS",
            out.display(),
            trace.samples.len(),
            r.quality.position_residual_rms_mm
        ),
        // The plot is still written (it shows why), but the exit status is replay's.
        None => {
            return Err(format!(
                "wrote {}, but the calibration failed: {}",
                out.display(),
                trace.failure.as_deref().unwrap_or("no usable frames")
            ))
        }
    }
    Ok(())
}

fn parse_sizes(sizes: &str) -> Result<Vec<MarkerSpec>, String> {
    sizes
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|item| {
            let (id, mm) = item
                .split_once(':')
                .ok_or_else(|| format!("--sizes: '{item}' is not id:millimetres"))?;
            let id: i32 = id
                .trim()
                .parse()
                .map_err(|_| format!("--sizes: bad id '{id}'"))?;
            let mm: f64 = mm
                .trim()
                .parse()
                .map_err(|_| format!("--sizes: bad size '{mm}'"))?;
            if id < 0 {
                return Err(format!("--sizes: id {id} must not be negative"));
            }
            // The calibration's own range for marker sizes: (0, 10) m.
            if !(mm.is_finite() && mm > 0.0 && mm < 10_000.0) {
                return Err(format!(
                    "--sizes: marker {id} size {mm:?} mm must be a number in (0, 10000)"
                ));
            }
            Ok(MarkerSpec {
                id,
                size_m: mm / 1e3,
            })
        })
        .collect::<Result<Vec<MarkerSpec>, String>>()
        .and_then(|specs| {
            for (i, s) in specs.iter().enumerate() {
                if specs[..i].iter().any(|o| o.id == s.id) {
                    return Err(format!("--sizes: id {} is given twice", s.id));
                }
            }
            if specs.is_empty() {
                return Err("--sizes: no id:millimetres given".into());
            }
            Ok(specs)
        })
}

fn detect_command(
    image_path: &std::path::Path,
    camera_path: &std::path::Path,
    dictionary: Dictionary,
    sizes: &str,
    overlay: Option<&std::path::Path>,
) -> Result<(), String> {
    let text = vrparity::calibration::read_text_limited(camera_path, 1 << 20)?;
    let camera: CameraIntrinsics = serde_json::from_str(&text)
        .map_err(|e| format!("{}:{}: {e}", camera_path.display(), e.line()))?;
    camera
        .validate()
        .map_err(|e| format!("{}: {e}", camera_path.display()))?;
    let specs = parse_sizes(sizes)?;
    let image = vrparity::camera::read_image(image_path)?;
    let mut poses_out = Vec::new();
    let mut processor = FrameProcessor::new(
        dictionary,
        camera,
        *specs.first().unwrap_or(&MarkerSpec {
            id: 0,
            size_m: 0.15,
        }),
        *specs.get(1).unwrap_or(&MarkerSpec {
            id: 1,
            size_m: 0.08,
        }),
    )
    .map_err(|e| e.to_string())?;
    // One image, not a stream: every marker refined, and the small-marker pass always.
    processor.detector_mut().set_refine_only_expected(false);
    processor
        .detector_mut()
        .set_small_marker_pass(vrparity::vision::SmallMarkerPass::Always);
    let observation = processor
        .process(&image)
        .map_err(|e| format!("{}: {e}", image_path.display()))?;
    let mut detections = Vec::new();
    for m in &observation.markers {
        let size = specs
            .iter()
            .find(|s| s.id == m.detection.id)
            .map(|s| s.size_m);
        // No pose on corners our refinement could not place (a side hidden).
        let pose = size.filter(|_| m.detection.edge_refined).and_then(|s| {
            vrparity::vision::estimate_pose(&m.detection.corners_px, s, &camera).ok()
        });
        poses_out.push(pose);
        detections.push(m.detection);
        let corners: Vec<[f64; 2]> = m.detection.corners_px.iter().map(|c| [c.x, c.y]).collect();
        println!(
            "{}",
            serde_json::json!({
                "id": m.detection.id,
                "corners_px": corners,
                "edge_refined": m.detection.edge_refined,
                "camera_from_marker": pose.map(|p| p.camera_from_marker),
                "reprojection_error_px": pose.map(|p| p.reprojection_error_px),
                "ambiguous": pose.map(|p| p.ambiguous),
            })
        );
    }
    if let Some(path) = overlay {
        let rgb = vrparity::vision::draw_overlay(&image, &detections, &poses_out, &camera)
            .map_err(|e| e.to_string())?;
        let png = rgb.to_png().map_err(|e| e.to_string())?;
        std::fs::write(path, png).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
        eprintln!("overlay written to {}", path.display());
    }
    Ok(())
}

/// The most markers one `markers` sheet holds.
const MAX_SHEET_IDS: usize = 100;
/// The largest PNG sheet, px (one byte each while drawn, about as much again encoded).
const MAX_SHEET_PIXELS: f64 = 300e6;

fn markers_command(
    dictionary: Dictionary,
    ids: &str,
    size_mm: f64,
    out: &std::path::Path,
) -> Result<(), String> {
    let ids: Vec<i32> = ids
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim()
                .parse()
                .map_err(|_| format!("--ids: '{s}' is not an id"))
        })
        .collect::<Result<_, String>>()?;
    if ids.len() > MAX_SHEET_IDS {
        return Err(format!(
            "--ids: {} markers are more than the {MAX_SHEET_IDS} one sheet holds",
            ids.len()
        ));
    }
    // Printable (a 1 mm marker's cells are a few dots at 300 dpi) and within
    // the calibration's range for marker sizes, below 10 m.
    if !(size_mm.is_finite() && (1.0..10_000.0).contains(&size_mm)) {
        return Err(format!(
            "--size-mm {size_mm:?} must be a number from 1 to below 10000"
        ));
    }
    // An upper estimate of the 300 dpi raster: each tile is the marker, its
    // quiet zone (at most a quarter of it, at least 5 mm) and the label.
    {
        let tile_mm = size_mm * 1.5 + 40.0;
        let px = ids.len() as f64 * tile_mm * tile_mm * (300.0f64 / 25.4).powi(2);
        if out.extension().is_some_and(|e| e == "png") && px > MAX_SHEET_PIXELS {
            return Err(format!(
                "{} markers of {size_mm:?} mm make a PNG of about {:.0} megapixels, more than \
                 the {:.0} allowed: use fewer ids, smaller markers, or .svg",
                ids.len(),
                px / 1e6,
                MAX_SHEET_PIXELS / 1e6
            ));
        }
    }
    // The vision error already says what is wrong; its "invalid input:" prefix is noise here.
    let message = |e: vrparity::vision::VisionError| match e {
        vrparity::vision::VisionError::InvalidInput(m) => m,
        other => other.to_string(),
    };
    let bytes = match out.extension().and_then(|e| e.to_str()) {
        Some("svg") => vrparity::vision::marker_sheet_svg(dictionary, &ids, size_mm)
            .map_err(message)?
            .into_bytes(),
        Some("png") => {
            vrparity::vision::marker_sheet_png(dictionary, &ids, size_mm).map_err(message)?
        }
        _ => {
            return Err(format!(
                "{}: the output must end in .svg or .png",
                out.display()
            ))
        }
    };
    vrparity::camera::recorded::write_atomic(out, &bytes)?;
    println!(
        "wrote {} marker(s) of {} at {size_mm:?} mm to {} — print at 100 % scale and check the ruler",
        ids.len(),
        dictionary,
        out.display()
    );
    Ok(())
}

// `vrparity cameras`: the RealSense devices the plugin's own camera can open.
fn cameras_command(json: bool) -> Result<(), String> {
    let devices = vrparity::camera::realsense_devices().map_err(|e| e.to_string())?;
    if json {
        let list: Vec<_> = devices
            .iter()
            .map(|d| {
                serde_json::json!({
                    "name": d.name, "serial": d.serial, "firmware": d.firmware,
                    "accelerometer": d.has_accelerometer,
                    "color_modes": d.color_modes.iter().map(|m| serde_json::json!({
                        "width": m.mode.width, "height": m.mode.height, "fps": m.mode.fps,
                        "format": m.format, "intrinsics": m.intrinsics,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        println!("{}", serde_json::Value::Array(list));
        return Ok(());
    }
    if devices.is_empty() {
        println!("no RealSense device is connected");
    }
    for d in &devices {
        println!(
            "{}  serial {}  firmware {}{}",
            d.name,
            d.serial,
            d.firmware,
            if d.has_accelerometer {
                "  (accelerometer)"
            } else {
                ""
            }
        );
        println!("  open with: realsense:{}", d.serial);
        for m in &d.color_modes {
            match &m.intrinsics {
                Some(k) => println!(
                    "  colour {:<14} {:<6} fx {:.2} fy {:.2} cx {:.2} cy {:.2} distortion {:?}",
                    m.mode.to_string(),
                    m.format,
                    k.fx,
                    k.fy,
                    k.cx,
                    k.cy,
                    k.distortion
                ),
                None => println!("  colour {:<14} {:<6}", m.mode.to_string(), m.format),
            }
        }
    }
    Ok(())
}

/// "±x unit (95 %), standard error y, ν dof" from the quality report's own
/// numbers, or why there is none.
fn plus_minus(
    std_error: Option<f64>,
    ci95: Option<f64>,
    dof: Option<f64>,
    unit: &str,
    decimals: usize,
) -> String {
    match (std_error, ci95) {
        (Some(se), Some(ci)) => format!(
            "±{ci:.decimals$}{unit} (95 %), standard error {se:.decimals$}{unit}, {:.0} degrees of freedom",
            dof.unwrap_or(f64::NAN)
        ),
        _ => "no standard error: too few samples".to_string(),
    }
}

/// The session's end state in words that do not overstate it.
fn state_sentence(status: &vrparity::calibration::SessionStatus) -> String {
    use vrparity::calibration::{FinishReason, SessionState};
    match (status.state, status.finish_reason) {
        (SessionState::Converged, _) => "converged: the standard errors met the targets".into(),
        (SessionState::Finished, Some(FinishReason::SampleLimit)) => {
            "finished at the sample limit: precision not reached".into()
        }
        (SessionState::Finished, _) => {
            "finished: ended with the recording, precision not reached".into()
        }
        (s, _) => format!("{s:?}").to_lowercase(),
    }
}
