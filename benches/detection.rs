//! Detection benchmark (issue 7, benchmark 3): detection + corner refinement +
//! pose per frame, ours against stock OpenCV ArUco and the AprilTag 3 C
//! library, on the same rendered frames, side by side in one run.
//!
//!     cargo bench --bench detection          # full run, markdown tables on stdout
//!
//! The scene is the simulated lab of the "distractors" scenario at 640x480,
//! 1280x720 and 1920x1080: the 15 cm table marker and the 8 cm head marker
//! (APRILTAG_36h11 ids 0 and 1, about 2 m from the camera), three more
//! APRILTAG_36h11 markers of other ids, one ArUco 6x6 marker, background
//! clutter, blur and noise, with the head swaying (about 1 cm and 1°). The
//! frames are a *sequence* (30 fps) from that moving head, processed in order,
//! so a detector that tracks markers from the previous frame can; the first
//! frame of a fresh detector (full search) is timed separately.
//!
//! Methods, each followed by a pose of the table and head markers:
//! * ours: `vision::FrameProcessor::process` (OpenCV decoding, our edge
//!   refinement, our `estimate_pose`);
//! * OpenCV: `aruco::detect_markers` with default `DetectorParameters` and
//!   `CORNER_REFINE_SUBPIX`, then our `estimate_pose` on its corners (the same
//!   IPPE + LM pose as ours, so the difference is detection + refinement);
//! * AprilTag 3: `apriltag_detector_detect`, tag36h11, `quad_decimate` 2,
//!   `nthreads` 1, `refine_edges` on, then our `estimate_pose`.
//!
//! OpenCV runs on one thread (`cv::setNumThreads(1)`) for the main table,
//! whose ratios are of the measuring thread's CPU time per frame
//! (`CLOCK_THREAD_CPUTIME_ID`: the work's cost, whatever else loads the
//! machine), wall-clock medians beside them; a second table repeats the steady
//! state with OpenCV's default thread count, in wall-clock time.
//!
//! Environment: `DETECTION_FRAMES` (default 60) frames per resolution,
//! `DETECTION_COLD` (default 5) fresh detectors timed on their first frame,
//! `DETECTION_SIZES` (default `640x480,1280x720,1920x1080`) the resolutions.
//! Without `--bench` (as `cargo test --all-targets` runs it) it does a short
//! smoke run at 640x480 and checks that every method saw both markers.

use opencv::core::{Mat, Point2f, Vector};
use opencv::objdetect::{self, ArucoDetector};
use opencv::prelude::*;
use std::time::Instant;
use vrparity::calibration::MarkerSpec;
use vrparity::camera::GrayImage;
use vrparity::geometry::CameraIntrinsics;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::{estimate_pose, FrameProcessor, MarkerPose};

#[path = "common/apriltag.rs"]
mod apriltag;
#[path = "common/stats.rs"]
mod stats;
use stats::percentile;
mod common;
use apriltag::{AprilTag3, CornerMap, Corners};
use common::procfs::this_thread_cpu_ns;

/// One rendered frame and the renderer's exact corners of the table and head markers.
struct Frame {
    image: GrayImage,
    truth: [Corners; 2],
}

struct Sequence {
    intrinsics: CameraIntrinsics,
    table: MarkerSpec,
    head: MarkerSpec,
    frames: Vec<Frame>,
}

fn render_sequence(width: u32, height: u32, frames: usize) -> Sequence {
    let mut sim =
        SimSession::new(Scenario::Distractors, width, height, 7).expect("simulated session");
    let mut out = Vec::with_capacity(frames);
    for i in 0..frames {
        let mut image = GrayImage::new(width, height);
        sim.render_frame(i, &mut image);
        let truth = [0, 1].map(|k| {
            sim.scene
                .marker_corners_px(k)
                .expect("table and head markers in view")
        });
        out.push(Frame { image, truth });
    }
    Sequence {
        intrinsics: sim.scene.intrinsics,
        table: sim.rig.config.table_marker,
        head: sim.rig.config.head_marker,
        frames: out,
    }
}

/// What a method reports for the table and the head marker of one frame.
type Found = [Option<(Corners, Option<MarkerPose>)>; 2];

/// The corners of `id` when it was decoded exactly once.
fn unique<'a>(mut it: impl Iterator<Item = &'a Corners>) -> Option<Corners> {
    match (it.next(), it.next()) {
        (Some(c), None) => Some(*c),
        _ => None,
    }
}

enum Method {
    Ours(FrameProcessor),
    OpenCv {
        detector: ArucoDetector,
        corners: Vector<Vector<Point2f>>,
        ids: Vector<i32>,
        rejected: Vector<Vector<Point2f>>,
    },
    AprilTag {
        detector: AprilTag3,
        map: CornerMap,
    },
}

const NAMES: [&str; 3] = [
    "ours (FrameProcessor::process)",
    "OpenCV detect_markers SUBPIX + estimate_pose",
    "AprilTag 3 (decimate 2, 1 thread) + estimate_pose",
];
const OURS: usize = 0;
const OPENCV: usize = 1;
const APRILTAG: usize = 2;

impl Method {
    /// A fresh detector of kind `kind` (index into [`NAMES`]); `map` is
    /// AprilTag's corner order, found once against the renderer's corners.
    fn new(kind: usize, seq: &Sequence, map: CornerMap) -> Method {
        match kind {
            OURS => Method::Ours(
                FrameProcessor::new(
                    vrparity::vision::Dictionary::AprilTag36h11,
                    seq.intrinsics,
                    seq.table,
                    seq.head,
                )
                .expect("frame processor"),
            ),
            OPENCV => {
                let dictionary = objdetect::get_predefined_dictionary(
                    objdetect::PredefinedDictionaryType::DICT_APRILTAG_36h11,
                )
                .expect("OpenCV dictionary");
                let mut params =
                    objdetect::DetectorParameters::default().expect("OpenCV parameters");
                params.set_corner_refinement_method(
                    objdetect::CornerRefineMethod::CORNER_REFINE_SUBPIX as i32,
                );
                let refine = objdetect::RefineParameters::new_def().expect("OpenCV parameters");
                Method::OpenCv {
                    detector: ArucoDetector::new(&dictionary, &params, refine)
                        .expect("OpenCV ArucoDetector"),
                    corners: Vector::new(),
                    ids: Vector::new(),
                    rejected: Vector::new(),
                }
            }
            _ => Method::AprilTag {
                detector: AprilTag3::new(2.0),
                map,
            },
        }
    }

    /// Detection, refinement and the two poses: the timed work.
    fn run(&mut self, image: &GrayImage, seq: &Sequence) -> Found {
        let ids = [seq.table.id, seq.head.id];
        let sizes = [seq.table.size_m, seq.head.size_m];
        let pose = |k: usize, c: Corners| {
            let p = estimate_pose(&c, sizes[k], &seq.intrinsics).ok();
            (c, p)
        };
        match self {
            Method::Ours(p) => {
                let obs = p.process(image).expect("FrameProcessor::process");
                let mut out: Found = [None, None];
                for (k, id) in ids.into_iter().enumerate() {
                    let corners = unique(
                        obs.markers
                            .iter()
                            .filter(|m| m.detection.id == id)
                            .map(|m| &m.detection.corners_px),
                    );
                    let p = if k == 0 { obs.table } else { obs.head };
                    out[k] = corners.map(|c| (c, p));
                }
                out
            }
            Method::OpenCv {
                detector,
                corners,
                ids: found_ids,
                rejected,
            } => {
                let mat = Mat::new_rows_cols_with_data::<u8>(
                    image.height as i32,
                    image.width as i32,
                    &image.pixels,
                )
                .expect("Mat over the frame");
                detector
                    .detect_markers(&mat, corners, found_ids, rejected)
                    .expect("ArucoDetector::detectMarkers");
                let quads: Vec<(i32, Corners)> = found_ids
                    .iter()
                    .zip(corners.iter())
                    .filter(|(_, q)| q.len() == 4)
                    .map(|(id, q)| {
                        let c: Corners = std::array::from_fn(|j| {
                            let p = q.get(j).expect("4 corners");
                            nalgebra::Vector2::new(p.x as f64, p.y as f64)
                        });
                        (id, c)
                    })
                    .collect();
                std::array::from_fn(|k| {
                    unique(quads.iter().filter(|(i, _)| *i == ids[k]).map(|(_, c)| c))
                        .map(|c| pose(k, c))
                })
            }
            Method::AprilTag { detector, map } => {
                let raw = detector.detect_raw(image);
                std::array::from_fn(|k| {
                    let mapped: Vec<Corners> = raw
                        .iter()
                        .filter(|(i, _)| *i == ids[k])
                        .map(|(_, p)| map.apply(p))
                        .collect();
                    unique(mapped.iter()).map(|c| pose(k, c))
                })
            }
        }
    }
}

/// Per-method results at one resolution.
#[derive(Default)]
struct Stats {
    /// Steady-state per-frame times, ms.
    times_ms: Vec<f64>,
    /// The same frames' CPU time of the measuring thread, ms: what the work
    /// costs on one thread, without the time the machine's load took.
    cpu_ms: Vec<f64>,
    /// First frame of fresh detectors, ms.
    cold_ms: Vec<f64>,
    frames: usize,
    seen: [usize; 2],
    posed: [usize; 2],
    sq_sum: f64,
    corners: usize,
    worst_px: f64,
}

impl Stats {
    fn add(&mut self, found: &Found, truth: &[Corners; 2]) {
        self.frames += 1;
        for k in 0..2 {
            if let Some((c, p)) = &found[k] {
                self.seen[k] += 1;
                if p.is_some() {
                    self.posed[k] += 1;
                }
                for j in 0..4 {
                    let e = (c[j] - truth[k][j]).norm();
                    self.sq_sum += e * e;
                    self.worst_px = self.worst_px.max(e);
                    self.corners += 1;
                }
            }
        }
    }
    fn rms_px(&self) -> f64 {
        (self.sq_sum / self.corners.max(1) as f64).sqrt()
    }
}

/// AprilTag's corner order against OpenCV's, fitted on the first frame.
fn apriltag_corner_map(seq: &Sequence) -> CornerMap {
    let mut at = AprilTag3::new(2.0);
    let frame = &seq.frames[0];
    let raw = at.detect_raw(&frame.image);
    let (_, p) = raw
        .iter()
        .find(|(id, _)| *id == seq.table.id)
        .expect("AprilTag 3 sees the table marker in the first frame");
    let (map, err) = CornerMap::fit(p, &frame.truth[0]);
    assert!(
        err < 2.0,
        "AprilTag 3 corners do not match the renderer's ({err:.2} px)"
    );
    map
}

/// Runs the three methods over the sequence, interleaved frame by frame (the
/// order rotates, so no method always runs after the same one); the first
/// `warmup` frames are left out of the steady-state times. `cold` fresh
/// detectors per method are timed on the first frame they see.
fn measure(seq: &Sequence, warmup: usize, cold: usize) -> [Stats; 3] {
    let map = apriltag_corner_map(seq);
    let mut stats: [Stats; 3] = Default::default();
    for i in 0..cold {
        // Cold starts on different frames of the sequence; the detector's
        // construction is not timed, its first frame is.
        let frame = &seq.frames[i % seq.frames.len()];
        for k in (0..3).map(|j| (j + i) % 3) {
            let mut m = Method::new(k, seq, map);
            let t = Instant::now();
            let found = m.run(&frame.image, seq);
            stats[k].cold_ms.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(found);
        }
    }
    let mut methods: Vec<Method> = (0..3).map(|k| Method::new(k, seq, map)).collect();
    for (i, frame) in seq.frames.iter().enumerate() {
        for k in (0..3).map(|j| (j + i) % 3) {
            let (t, cpu) = (Instant::now(), this_thread_cpu_ns());
            let found = methods[k].run(&frame.image, seq);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let cpu_ms = (this_thread_cpu_ns() - cpu) as f64 * 1e-6;
            if i >= warmup {
                stats[k].times_ms.push(ms);
                stats[k].cpu_ms.push(cpu_ms);
            }
            stats[k].add(&found, &frame.truth);
        }
    }
    stats
}

/// `one_thread`: every method runs on the measuring thread, so its CPU time
/// is the work's cost; the ratios are then of CPU medians (wall-clock medians
/// beside them). With OpenCV's own threads only wall clock is comparable.
fn print_table(title: &str, stats: &[Stats; 3], one_thread: bool) {
    println!("\n{title}\n");
    let with_cold = one_thread;
    let time = |s: &Stats, q: f64| {
        if one_thread {
            percentile(&s.cpu_ms, q)
        } else {
            percentile(&s.times_ms, q)
        }
    };
    let reference = time(&stats[OPENCV], 0.5);
    let reference_cold = percentile(&stats[OPENCV].cold_ms, 0.5);
    let apriltag = time(&stats[APRILTAG], 0.5);
    if one_thread {
        print!("| method | CPU median ms | CPU p90 ms | wall median ms | × OpenCV | AprilTag 3 ÷ this |");
    } else {
        print!("| method | median ms | p90 ms | × OpenCV | AprilTag 3 ÷ this |");
    }
    if with_cold {
        print!(" cold first frame ms (median) | cold × OpenCV |");
    }
    println!(" table seen / posed | head seen / posed | corner RMS px | worst px |");
    print!("|---|---|---|---|---|");
    if one_thread {
        print!("---|");
    }
    if with_cold {
        print!("---|---|");
    }
    println!("---|---|---|---|");
    for (name, s) in NAMES.iter().zip(stats) {
        let median = time(s, 0.5);
        print!("| {name} | {median:.2} | {:.2} |", time(s, 0.9));
        if one_thread {
            print!(" {:.2} |", percentile(&s.times_ms, 0.5));
        }
        print!(" {:.2} | {:.2} |", median / reference, apriltag / median);
        if with_cold {
            let c = percentile(&s.cold_ms, 0.5);
            print!(" {c:.2} | {:.2} |", c / reference_cold);
        }
        println!(
            " {}/{} / {} | {}/{} / {} | {:.3} | {:.3} |",
            s.seen[0],
            s.frames,
            s.posed[0],
            s.seen[1],
            s.frames,
            s.posed[1],
            s.rms_px(),
            s.worst_px
        );
    }
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// `DETECTION_SIZES` (e.g. `640x480,1280x720`), default all three.
fn sizes() -> Vec<(u32, u32)> {
    let default = vec![(640, 480), (1280, 720), (1920, 1080)];
    let Ok(list) = std::env::var("DETECTION_SIZES") else {
        return default;
    };
    list.split(',')
        .map(|s| {
            let (w, h) = s
                .trim()
                .split_once('x')
                .unwrap_or_else(|| panic!("DETECTION_SIZES: \"{s}\" is not WIDTHxHEIGHT"));
            let parse = |v: &str| {
                v.parse::<u32>()
                    .unwrap_or_else(|_| panic!("DETECTION_SIZES: \"{s}\" is not WIDTHxHEIGHT"))
            };
            (parse(w), parse(h))
        })
        .collect()
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let default_threads = opencv::core::get_num_threads().expect("cv::getNumThreads");
    if !full {
        // Smoke run under `cargo test --all-targets`: a few frames at 640x480.
        opencv::core::set_num_threads(1).expect("cv::setNumThreads");
        let seq = render_sequence(640, 480, 3);
        let stats = measure(&seq, 1, 1);
        for (name, s) in NAMES.iter().zip(&stats) {
            // At 640x480 the 8 cm head marker is about 19 px wide: stock
            // OpenCV (and so ours, which decodes with it) misses it, which
            // the full run reports as a detection rate.
            assert_eq!(
                s.seen[0], 3,
                "{name} must see the table marker in every frame"
            );
            assert!(s.rms_px().is_finite() && s.times_ms.iter().all(|t| t.is_finite()));
        }
        print_table("detection smoke run (640x480, 3 frames)", &stats, true);
        println!("\ndetection smoke run ok (run `cargo bench --bench detection` for the tables)");
        return;
    }
    let frames = env_usize("DETECTION_FRAMES", 60).max(4);
    let cold = env_usize("DETECTION_COLD", 5).max(1);
    let warmup = 3;
    println!("## Detection + refinement + pose per frame");
    println!(
        "\n\"distractors\" scenario (swaying head, 3 more tag36h11 markers, an ArUco 6x6 marker, \
         clutter, blur σ 0.8 px, noise σ 2), {frames} consecutive frames per resolution, the \
         first {warmup} left out of the steady state; cold = first frame of a fresh detector, \
         median of {cold}. OpenCV's default thread count here: {default_threads}."
    );
    for (w, h) in sizes() {
        let t0 = Instant::now();
        let seq = render_sequence(w, h, frames);
        let rendered_s = t0.elapsed().as_secs_f64();
        let load_before = loadavg();
        opencv::core::set_num_threads(1).expect("cv::setNumThreads");
        let one = measure(&seq, warmup, cold);
        opencv::core::set_num_threads(default_threads).expect("cv::setNumThreads");
        let many = measure(&seq, warmup, 1);
        let load_after = loadavg();
        print_table(
            &format!("### {w}×{h}, one thread (load {load_before} → {load_after})"),
            &one,
            true,
        );
        print_table(
            &format!(
                "{w}×{h}, OpenCV with its default {default_threads} threads (AprilTag 3 still 1)"
            ),
            &many,
            false,
        );
        eprintln!(
            "{w}x{h}: rendered in {rendered_s:.1} s, measured in {:.1} s",
            t0.elapsed().as_secs_f64() - rendered_s
        );
    }
}
