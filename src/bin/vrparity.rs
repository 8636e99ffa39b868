//! The vrparity command line: `demo` runs the simulated rig end to end.

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;
use vrparity::calibration::{CalibrationSession, Method};
use vrparity::geometry::{yaw_of, Pose};
use vrparity::synth::rig::{PoseNoise, SimRig};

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

#[derive(Subcommand)]
enum Command {
    /// Simulate the rig (camera, table marker, head marker, offset tracking space) and calibrate it.
    Demo {
        /// Random seed of the simulated rig.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Samples averaged per calibration.
        #[arg(long, default_value_t = 90)]
        samples: usize,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Demo { seed, samples } => demo(seed, samples),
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

fn progress_bar(label: &str, fraction: f64) {
    let width = 30;
    let filled = (fraction.clamp(0.0, 1.0) * width as f64).round() as usize;
    eprint!(
        "\r  {label:<28} [{}{}] {:3.0}%",
        "#".repeat(filled),
        "-".repeat(width - filled),
        fraction * 100.0
    );
    let _ = std::io::stderr().flush();
    if fraction >= 1.0 {
        eprintln!();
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

/// Runs one calibration through the same session the plugin uses, feeding VR
/// poses and marker observations frame by frame.
fn run(rig: &SimRig, method: Method, samples: usize, label: &str) -> Result<Row, String> {
    let mut rig = rig.clone();
    rig.config.method = method;
    rig.config.sample_count = samples;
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
    let (head, yaw, tilt) = rig.errors(&r.world_from_rig, t);
    Ok(Row {
        method,
        estimate: r.world_from_rig,
        head_error_mm: head * 1e3,
        yaw_error_deg: yaw.to_degrees(),
        tilt_deg: tilt,
        used: r.quality.samples_used,
        rejected: r.quality.samples_rejected,
    })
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
    println!("report                        method      head error   yaw error   floor tilt   samples (rejected)");
    for (name, rows) in &all {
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
    println!("\nworld-yaw restricts the correction about world +Y: the floor never tilts.");
    println!("paper restricts about the head marker's own Y axis: a pitched head tilts the floor.");
    Ok(())
}
