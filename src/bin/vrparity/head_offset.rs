//! `vrparity head-offset <session>`: measures the head marker's mounting and
//! the camera latency from a recorded session of the head turning and nodding.

use std::io::IsTerminal;
use std::path::Path;
use vrparity::calibration::head_offset::HeadOffsetResult;
use vrparity::camera::RecordedSession;
use vrparity::pipeline::{head_offset_from_session, HeadOffsetFrames};

pub fn run(folder: &Path, max_latency_ms: f64, json: bool) -> Result<(), String> {
    if !(max_latency_ms.is_finite() && (0.0..=2000.0).contains(&max_latency_ms)) {
        return Err(format!(
            "--max-latency-ms {max_latency_ms:?} must be between 0 and 2000"
        ));
    }
    let session = RecordedSession::load(folder)?;
    let long = session.frames.len() > 30 && !json && std::io::stderr().is_terminal();
    let report = head_offset_from_session(&session, (max_latency_ms * 1e3).round() as i64, |f| {
        if long {
            super::progress_bar("detecting", f)
        }
    })?;
    match &report.outcome {
        Ok(r) => {
            if json {
                println!("{}", result_json(r, &report.frames));
            } else {
                print_result(folder, r, &report.frames);
            }
            Ok(())
        }
        Err(e) => {
            if json {
                let value =
                    serde_json::json!({ "failure": e.to_string(), "frames": report.frames });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&value).expect("plain JSON")
                );
            }
            Err(format!("head-offset measurement failed: {e}"))
        }
    }
}

fn result_json(r: &HeadOffsetResult, frames: &HeadOffsetFrames) -> String {
    let value = serde_json::json!({
        "center_eye_from_head_marker": r.center_eye_from_head_marker,
        "center_eye_from_head_marker_std_error": {
            "position_mm": r.position_std_error_mm,
            "rotation_deg": r.rotation_std_error_deg,
        },
        "camera_latency_us": r.camera_latency_us,
        "camera_latency_std_error_us": r.latency_std_error_us,
        "samples_used": r.samples_used,
        "samples_rejected": r.samples_rejected,
        "rejected": r.rejected,
        "alternatives_chosen": r.alternatives_chosen,
        "residual_rms_px": r.residual_rms_px,
        "residual_rms_mm": r.residual_rms_mm,
        "corner_sigma_px": r.corner_sigma_px,
        "condition_number": r.condition_number,
        "motion": r.motion,
        "camera_from_rig": r.camera_from_rig,
        "frames": frames,
    });
    serde_json::to_string_pretty(&value).expect("plain JSON values")
}

fn print_result(folder: &Path, r: &HeadOffsetResult, frames: &HeadOffsetFrames) {
    let p = r.center_eye_from_head_marker.position_array();
    let q = r.center_eye_from_head_marker.rotation_xyzw();
    let [sx, sy, sz] = r.position_std_error_mm;
    let [rx, ry, rz] = r.rotation_std_error_deg;
    println!("session {}", folder.display());
    println!(
        "  frames        {} read, {} with the head marker",
        frames.frames, frames.with_head_marker
    );
    println!(
        "  head marker   position ({:.4}, {:.4}, {:.4}) m  ± ({sx:.2}, {sy:.2}, {sz:.2}) mm",
        p[0], p[1], p[2]
    );
    println!(
        "                rotation ({:.5}, {:.5}, {:.5}, {:.5})  ± ({rx:.3}, {ry:.3}, {rz:.3})° about x, y, z",
        q[0], q[1], q[2], q[3]
    );
    println!(
        "  latency       {:.1} ms ± {:.2} ms",
        r.camera_latency_us as f64 / 1e3,
        r.latency_std_error_us / 1e3
    );
    println!(
        "  samples       {} used, {} rejected ({} outliers, {} without a VR pose, {} degenerate), {} planar flips resolved",
        r.samples_used,
        r.samples_rejected,
        r.rejected.outlier,
        r.rejected.no_vr_pose,
        r.rejected.degenerate,
        r.alternatives_chosen
    );
    println!(
        "  residual      {:.3} px RMS ({:.3} mm on the marker), condition number {:.0}",
        r.residual_rms_px, r.residual_rms_mm, r.condition_number
    );
    println!(
        "  motion        turned {:.0}°, nodded {:.0}° peak to peak",
        r.motion.turn_range_deg, r.motion.nod_range_deg
    );
    println!(
        "  use it        center_eye_from_head_marker and camera_latency_us in the configuration"
    );
}
