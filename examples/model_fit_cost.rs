//! CPU cost of the model fit (`vision::template`) in the frame processor: the
//! rendered "distractors" lab (30 frames of a moving head), processed 20×
//! with the model refinement on and off, CPU ms per frame for each.
//!
//!     cargo run --release --example model_fit_cost -- [sizes] [repeats]
//!
//! `sizes` defaults to `640x480,1280x720,1920x1080`, `repeats` to 20. The time
//! is the process's CPU time (user + system, `/proc/self/stat`) around the
//! processing loop only, with OpenCV on one thread, so that it is the work's
//! cost whatever else loads the machine. `MODEL_FIT_CORNERS=FILE` writes every
//! model-refined corner of the run (the first repeat, all sizes) to FILE with
//! all its digits, for comparing two builds' results.

use std::fmt::Write as _;
use vrparity::camera::GrayImage;
use vrparity::geometry::CameraIntrinsics;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::{Dictionary, FrameProcessor};

/// The process's user + system CPU time so far, ms (`/proc/self/stat`
/// fields 14 and 15, in clock ticks of 10 ms on Linux).
fn process_cpu_ms() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    // The command name (field 2) is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')').expect("stat format") + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields[i - 3].parse::<f64>().expect("stat field");
    (ticks(14) + ticks(15)) * 10.0
}

struct Run {
    cpu_ms_per_frame: f64,
    markers: usize,
    model_refined: u64,
    model_failed: u64,
}

fn run(
    sim: &SimSession,
    frames: &[GrayImage],
    repeats: usize,
    model: bool,
    corners: &mut String,
) -> Run {
    let (w, h) = (frames[0].width, frames[0].height);
    let mut p = FrameProcessor::new(
        Dictionary::AprilTag36h11,
        CameraIntrinsics::d435i_like(w, h),
        sim.rig.config.table_marker,
        sim.rig.config.head_marker,
    )
    .expect("frame processor");
    p.detector_mut().set_model_refinement(model);
    let mut markers = 0;
    let start = process_cpu_ms();
    for rep in 0..repeats {
        for (i, f) in frames.iter().enumerate() {
            let o = p.process(f).expect("process");
            markers += o.markers.len();
            if rep == 0 && model {
                for m in o.markers.iter().filter(|m| m.detection.model_refined) {
                    let d = &m.detection;
                    let _ = write!(corners, "{w}x{h} frame {i} id {}:", d.id);
                    for c in &d.corners_px {
                        let _ = write!(corners, " {:e} {:e}", c.x, c.y);
                    }
                    corners.push('\n');
                }
            }
        }
    }
    let cpu = process_cpu_ms() - start;
    let counts = p.detector_mut().search_counts();
    Run {
        cpu_ms_per_frame: cpu / (repeats * frames.len()) as f64,
        markers,
        model_refined: counts.model_refined,
        model_failed: counts.model_failed,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sizes = args
        .first()
        .map(String::as_str)
        .unwrap_or("640x480,1280x720,1920x1080");
    let repeats: usize = args.get(1).map_or(20, |r| r.parse().expect("repeats"));
    vrparity::vision::set_opencv_threads(1).expect("cv::setNumThreads");
    let mut corners = String::new();
    println!("| size | model on, CPU ms/frame | model off | on − off | fits (failed) |");
    println!("|---|---|---|---|---|");
    for size in sizes.split(',') {
        let (w, h) = size.split_once('x').expect("size as WxH");
        let (w, h): (u32, u32) = (w.parse().expect("width"), h.parse().expect("height"));
        let mut sim = SimSession::new(Scenario::Distractors, w, h, 7).expect("simulated session");
        let frames: Vec<GrayImage> = (0..30)
            .map(|i| {
                let mut image = GrayImage::new(w, h);
                sim.render_frame(i, &mut image);
                image
            })
            .collect();
        let on = run(&sim, &frames, repeats, true, &mut corners);
        let off = run(&sim, &frames, repeats, false, &mut corners);
        assert_eq!(on.markers, off.markers, "the fit changed what was found");
        println!(
            "| {w}x{h} | {:.2} | {:.2} | {:.2} | {} ({}) |",
            on.cpu_ms_per_frame,
            off.cpu_ms_per_frame,
            on.cpu_ms_per_frame - off.cpu_ms_per_frame,
            on.model_refined,
            on.model_failed
        );
    }
    if let Ok(path) = std::env::var("MODEL_FIT_CORNERS") {
        std::fs::write(&path, corners).expect("write the corners");
    }
}
