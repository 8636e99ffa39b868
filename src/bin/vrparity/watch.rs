//! `vrparity watch`: the drift watch (issue 17) over a recorded session.

use std::path::PathBuf;
use vrparity::calibration::{Method, WatchSettings};
use vrparity::camera::RecordedSession;
use vrparity::pipeline::{watch_recorded, WatchReport};

#[derive(clap::Args)]
pub struct WatchArgs {
    folder: PathBuf,
    /// Frames calibrated on; the watch runs over the frames after them.
    #[arg(long, default_value_t = 45)]
    calibrate_frames: usize,
    #[arg(long, default_value = "world-yaw")]
    method: Method,
    /// Print one JSON object (first_drift_us, detections, per-frame residuals).
    #[arg(long)]
    json: bool,
}

pub fn watch_command(args: &WatchArgs) -> Result<(), String> {
    let session = RecordedSession::load(&args.folder)?;
    let report = watch_recorded(
        &session,
        args.calibrate_frames,
        args.method,
        WatchSettings::default(),
    )?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
    } else {
        print_report(&args.folder, &report);
    }
    Ok(())
}

fn print_report(folder: &std::path::Path, r: &WatchReport) {
    println!(
        "{}: calibrated on {} frames, watched {} ({} tested, {} without head marker, {} without VR pose)",
        folder.display(),
        r.calibrate_frames,
        r.frames_after_calibration,
        r.status.frames_tested,
        r.frames_without_head_marker,
        r.frames_without_vr_pose
    );
    if r.detections.is_empty() {
        println!("  no drift detected (threshold χ² {:.1})", r.threshold);
    }
    for d in &r.detections {
        println!(
            "  {:>10.3} s  {:?}: {:.1} mm, {:.2}° (χ² {:.0} > {:.0}, since {:.3} s){}",
            d.timestamp_us as f64 * 1e-6,
            d.kind,
            d.offset_norm_mm,
            d.rotation_offset_deg,
            d.statistic,
            d.threshold,
            d.change_start_us as f64 * 1e-6,
            if d.recalibrate {
                " — recalibrate"
            } else {
                " — alignment still holds"
            }
        );
    }
}
