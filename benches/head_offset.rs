//! Accuracy of the head-offset procedure (issue 15): the head marker's
//! mounting and the camera latency recovered from rendered sessions, against
//! the motion range, the duration, the resolution and the distance.
//!
//!     cargo bench --bench head_offset         # full run, a markdown table on stdout
//!
//! Each row: `vrparity synth`'s head-offset scenario (head marker mounted off
//! its configured pose, head turning and nodding, camera 45 ms late), rendered
//! at 30 fps, detected with the plugin's `FrameProcessor`, and estimated by
//! `estimate_head_offset`; several seeds (each a different mounting error of
//! up to 2 cm and 5°). Without `--bench` (as `cargo test --all-targets` runs
//! it) a one-session smoke run checks that the numbers are finite.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use vrparity::calibration::head_offset::{estimate_head_offset, HeadOffsetOptions, HeadPose};
use vrparity::camera::GrayImage;
use vrparity::geometry::Pose;
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};
use vrparity::vision::FrameProcessor;

struct Row {
    label: &'static str,
    turn_deg: f64,
    nod_deg: f64,
    seconds: f64,
    width: u32,
    height: u32,
    distance_m: f64,
}

/// A random mounting error: up to 2 cm and 5°.
fn mounting(seed: u64) -> Pose {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let dir = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    let axis = Vector3::new(
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
        rng.gen_range(-1.0..1.0),
    );
    Pose::new(
        UnitQuaternion::from_axis_angle(
            &Unit::new_normalize(axis),
            rng.gen_range(1.0f64..5.0).to_radians(),
        ),
        dir.normalize() * rng.gen_range(0.005..0.02),
    )
}

struct Outcome {
    position_mm: f64,
    rotation_deg: f64,
    latency_ms: f64,
    position_se_mm: f64,
    used: usize,
    frames: usize,
}

fn run(row: &Row, seed: u64) -> Result<Outcome, String> {
    let mut sim = SimSession::new(Scenario::HeadOffset, row.width, row.height, seed)?;
    sim.rig.set_head_offset_motion(
        row.turn_deg.to_radians(),
        row.nod_deg.to_radians(),
        row.distance_m,
    );
    sim.rig.head_mounting = mounting(seed);
    sim.latency_us = 45_000;
    let truth = sim.rig.center_eye_from_real_head_marker();
    let c = sim.rig.config.clone();
    let mut processor = FrameProcessor::new(
        sim.dictionary,
        sim.scene.intrinsics,
        c.table_marker,
        c.head_marker,
    )
    .map_err(|e| e.to_string())?;
    let frames = (row.seconds * 30.0).round() as usize;
    let mut image = GrayImage::new(row.width, row.height);
    let mut views = Vec::new();
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut image);
        processor.begin_frame(ts);
        let o = processor.process(&image).map_err(|e| e.to_string())?;
        views.extend(o.head_marker_view(ts));
    }
    let end_us = frames as i64 * sim.rig.frame_interval_us + sim.latency_us + VR_INTERVAL_US;
    let poses: Vec<HeadPose> = (0..)
        .map(|k| k * VR_INTERVAL_US)
        .take_while(|&t| t <= end_us)
        .map(|t| HeadPose {
            timestamp_us: t,
            rig_from_center_eye: sim.vr_pose(t).rig_from_center_eye,
        })
        .collect();
    let options = HeadOffsetOptions::new(sim.scene.intrinsics, c.head_marker.size_m);
    let r = estimate_head_offset(&views, &poses, &options).map_err(|e| e.to_string())?;
    let se = r.position_std_error_mm;
    Ok(Outcome {
        position_mm: (r.center_eye_from_head_marker.translation - truth.translation).norm() * 1e3,
        rotation_deg: r.center_eye_from_head_marker.angle_to(&truth).to_degrees(),
        latency_ms: (r.camera_latency_us - sim.latency_us).abs() as f64 / 1e3,
        position_se_mm: (se[0] * se[0] + se[1] * se[1] + se[2] * se[2]).sqrt(),
        used: r.samples_used,
        frames,
    })
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let base = |label| Row {
        label,
        turn_deg: 30.0,
        nod_deg: 18.0,
        seconds: 4.0,
        width: 1280,
        height: 720,
        distance_m: 1.2,
    };
    let rows: Vec<Row> = if full {
        vec![
            base("the procedure: ±30° / ±18°, 4 s, 1280×720, 1.2 m"),
            Row {
                turn_deg: 10.0,
                nod_deg: 6.0,
                ..base("range ±10° / ±6°")
            },
            Row {
                turn_deg: 20.0,
                nod_deg: 12.0,
                ..base("range ±20° / ±12°")
            },
            Row {
                turn_deg: 45.0,
                nod_deg: 27.0,
                ..base("range ±45° / ±27°")
            },
            Row {
                seconds: 2.0,
                ..base("duration 2 s")
            },
            Row {
                seconds: 8.0,
                ..base("duration 8 s")
            },
            Row {
                width: 640,
                height: 480,
                ..base("640×480")
            },
            Row {
                width: 1920,
                height: 1080,
                ..base("1920×1080")
            },
            Row {
                distance_m: 2.0,
                ..base("distance 2.0 m")
            },
            Row {
                distance_m: 2.0,
                width: 640,
                height: 480,
                ..base("distance 2.0 m, 640×480")
            },
        ]
    } else {
        vec![Row {
            seconds: 2.0,
            width: 640,
            height: 480,
            ..base("smoke")
        }]
    };
    let seeds: Vec<u64> = if full { (1..=4).collect() } else { vec![1] };
    println!("Head-offset procedure, camera 45 ms late, mounting errors of up to 2 cm / 5° (seeds {seeds:?}).\n");
    println!("| motion, duration, resolution, distance | position error mm (mean / max) | rotation error ° (mean / max) | latency error ms (max) | reported position SE mm (mean) | frames used / rendered |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for row in &rows {
        let outcomes: Vec<Result<Outcome, String>> = seeds.iter().map(|&s| run(row, s)).collect();
        let ok: Vec<&Outcome> = outcomes.iter().filter_map(|o| o.as_ref().ok()).collect();
        let failed: Vec<&String> = outcomes.iter().filter_map(|o| o.as_ref().err()).collect();
        if ok.is_empty() {
            println!("| {} | refused: {} | | | | |", row.label, failed[0]);
            continue;
        }
        let n = ok.len() as f64;
        let mean = |f: &dyn Fn(&Outcome) -> f64| ok.iter().map(|o| f(o)).sum::<f64>() / n;
        let max = |f: &dyn Fn(&Outcome) -> f64| ok.iter().map(|o| f(o)).fold(0.0, f64::max);
        for o in &ok {
            assert!(
                o.position_mm.is_finite() && o.rotation_deg.is_finite() && o.latency_ms.is_finite()
            );
        }
        println!(
            "| {} | {:.3} / {:.3} | {:.4} / {:.4} | {:.2} | {:.3} | {:.0} / {} |{}",
            row.label,
            mean(&|o| o.position_mm),
            max(&|o| o.position_mm),
            mean(&|o| o.rotation_deg),
            max(&|o| o.rotation_deg),
            max(&|o| o.latency_ms),
            mean(&|o| o.position_se_mm),
            mean(&|o| o.used as f64),
            ok[0].frames,
            if failed.is_empty() {
                String::new()
            } else {
                format!(
                    " {} of {} refused: {}",
                    failed.len(),
                    seeds.len(),
                    failed[0]
                )
            }
        );
    }
}
