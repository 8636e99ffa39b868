//! Accuracy benchmark (issue 3): rendered frames → corners → marker poses →
//! calibration, for our edge refinement, stock OpenCV refinements and the
//! AprilTag 3 C library, all through the same `estimate_pose`.
//!
//! `cargo bench --bench accuracy` runs the full experiment and prints markdown
//! tables (docs/accuracy.md is written from them). Without `--bench` (as
//! `cargo test --all-targets` runs it) it does a one-frame smoke run.
//! Environment: `ACCURACY_TRIALS` (default 10) independent 30-frame calibrations
//! per case, `ACCURACY_FRAMES` (default 30).

use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use vrparity::calibration::{calibrate, CalibrationConfig, Method, Sample, SampleDetection};
use vrparity::camera::GrayImage;
use vrparity::geometry::CameraIntrinsics;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::{estimate_pose, CornerRefinement, Detector, Dictionary, MarkerPose};

#[path = "common/apriltag.rs"]
mod apriltag;
#[path = "common/stats.rs"]
mod stats;
use apriltag::{AprilTag3, CornerMap, Corners};
use stats::percentile;

/// The Cramér–Rao bound of a straight edge's position in the rendered image
/// model: a step of contrast `contrast` blurred by a Gaussian of σ `blur_px`,
/// integrated over the pixel, with sensor noise σ `noise` (plus 8-bit
/// quantisation). Fisher information per unit of edge length for the edge's
/// normal offset is `contrast² · J / σ²` with `J = ∫ (g ⊗ box)² dx`.
/// Side k of a marker (corner k to corner k+1) and its random line displacement.
struct PerturbedSide {
    normal: Vector2<f64>,
    mid: Vector2<f64>,
    dir: Vector2<f64>,
    /// Normal displacement at the midpoint, px.
    offset: f64,
    /// Rotation about the midpoint, rad.
    angle: f64,
}

#[derive(Debug, Clone, Copy)]
struct EdgeBound {
    /// `contrast² · J / σ²` (per px of edge length, per px²).
    info_per_px: f64,
}

impl EdgeBound {
    fn new(contrast: f64, blur_px: f64, noise: f64) -> Self {
        // Edge-spread derivative: Gaussian ⊗ unit box, integrated numerically.
        let step = 0.002;
        let gauss = |x: f64| {
            (-0.5 * (x / blur_px).powi(2)).exp() / (blur_px * (2.0 * std::f64::consts::PI).sqrt())
        };
        let box_gauss = |x: f64| {
            let n = 200;
            (0..n)
                .map(|i| gauss(x - 0.5 + (i as f64 + 0.5) / n as f64))
                .sum::<f64>()
                / n as f64
        };
        let mut j = 0.0;
        let mut x = -6.0 * blur_px - 1.0;
        while x < 6.0 * blur_px + 1.0 {
            j += box_gauss(x).powi(2) * step;
            x += step;
        }
        let variance = noise * noise + 1.0 / 12.0;
        EdgeBound {
            info_per_px: contrast * contrast * j / variance,
        }
    }

    /// σ of the normal offset at the midpoint (px) and of the angle (rad) of a side of `length_px`.
    fn side_sigmas(&self, length_px: f64) -> (f64, f64) {
        let offset = 1.0 / (self.info_per_px * length_px).sqrt();
        let angle = 1.0 / (self.info_per_px * length_px.powi(3) / 12.0).sqrt();
        (offset, angle)
    }

    /// The analytic corners with each side's line displaced by noise at the bound,
    /// then intersected again (as an outer-edge line-fit detector would).
    fn perturb(&self, truth: &Corners, rng: &mut StdRng) -> Corners {
        let g = Normal::new(0.0, 1.0).expect("unit normal");
        let sides: [PerturbedSide; 4] = std::array::from_fn(|k| {
            let (a, b) = (truth[k], truth[(k + 1) % 4]);
            let dir = (b - a).normalize();
            let (so, sa) = self.side_sigmas((b - a).norm());
            PerturbedSide {
                normal: Vector2::new(-dir.y, dir.x),
                mid: (a + b) / 2.0,
                dir,
                offset: so * g.sample(rng),
                angle: sa * g.sample(rng),
            }
        });
        std::array::from_fn(|k| {
            // Corner k lies on sides k−1 and k; the line displacement at a point
            // at arc position s from a side's midpoint is offset + s·angle.
            let mut m = nalgebra::Matrix2::zeros();
            let mut rhs = Vector2::zeros();
            for (row, j) in [(k + 3) % 4, k].into_iter().enumerate() {
                let side = &sides[j];
                let s_along = (truth[k] - side.mid).dot(&side.dir);
                m[(row, 0)] = side.normal.x;
                m[(row, 1)] = side.normal.y;
                rhs[row] = side.offset + s_along * side.angle;
            }
            truth[k] + m.try_inverse().map_or(Vector2::zeros(), |inv| inv * rhs)
        })
    }
}

enum Kind {
    OpenCv(Box<Detector>),
    /// The analytic corners, exact (`bound = None`) or with line noise at the bound.
    Oracle {
        bound: Option<EdgeBound>,
        rng: Box<StdRng>,
    },
    AprilTag3 {
        detector: AprilTag3,
        map: Option<CornerMap>,
    },
}

struct CornerSource {
    name: String,
    kind: Kind,
}

impl CornerSource {
    fn opencv(r: CornerRefinement, intrinsics: &CameraIntrinsics) -> Self {
        let mut d = Detector::with_refinement(Dictionary::default(), r).expect("OpenCV detector");
        d.set_intrinsics(Some(*intrinsics));
        let name = match r {
            CornerRefinement::Edge => "ours".to_string(),
            _ => format!("OpenCV {}", &r.name()["opencv-".len()..].to_uppercase()),
        };
        CornerSource {
            name,
            kind: Kind::OpenCv(Box::new(d)),
        }
    }

    fn apriltag3(decimate: f32) -> Self {
        CornerSource {
            name: format!("AprilTag 3 (decimate {decimate})"),
            kind: Kind::AprilTag3 {
                detector: AprilTag3::new(decimate),
                map: None,
            },
        }
    }

    fn oracle(bound: Option<EdgeBound>) -> Self {
        CornerSource {
            name: if bound.is_some() {
                "analytic corners + edge-CRLB noise".into()
            } else {
                "analytic corners (exact)".into()
            },
            kind: Kind::Oracle {
                bound,
                rng: Box::new(StdRng::seed_from_u64(0x5eed)),
            },
        }
    }

    /// Corners of markers `ids` (None when not seen or seen twice).
    fn detect(
        &mut self,
        image: &GrayImage,
        ids: [i32; 2],
        truth: [&Corners; 2],
    ) -> [Option<Corners>; 2] {
        let found: Vec<(i32, Corners)> = match &mut self.kind {
            Kind::Oracle { bound, rng } => (0..2)
                .map(|k| {
                    let c = match bound {
                        Some(b) => b.perturb(truth[k], rng),
                        None => *truth[k],
                    };
                    (ids[k], c)
                })
                .collect(),
            Kind::OpenCv(d) => d
                .detect(image)
                .expect("OpenCV detection")
                .into_iter()
                .map(|m| (m.id, m.corners_px))
                .collect(),
            Kind::AprilTag3 { detector, map } => {
                let raw = detector.detect_raw(image);
                if map.is_none() {
                    // The first sighting fixes the order, checked against the truth.
                    if let Some((_, p)) = raw.iter().find(|(id, _)| *id == ids[0]) {
                        let (m, err) = CornerMap::fit(p, truth[0]);
                        assert!(
                            err < 2.0,
                            "AprilTag 3 corners do not match the analytic ones ({err:.2} px)"
                        );
                        eprintln!(
                            "AprilTag 3 corner order: OpenCV [TL, TR, BR, BL] = AprilTag p[{}, {}, {}, {}] (max error {err:.3} px)",
                            m.index(0), m.index(1), m.index(2), m.index(3)
                        );
                        *map = Some(m);
                    }
                }
                match map {
                    Some(m) => raw.iter().map(|(id, p)| (*id, m.apply(p))).collect(),
                    None => Vec::new(),
                }
            }
        };
        ids.map(|id| {
            let mut it = found.iter().filter(|(i, _)| *i == id);
            match (it.next(), it.next()) {
                (Some((_, c)), None) => Some(*c),
                _ => None,
            }
        })
    }
}

/// Signed error along the outward normals of the two sides meeting at each
/// corner (positive = outwards), and the squared corner distances.
fn corner_errors(found: &Corners, truth: &Corners) -> ([f64; 4], [f64; 4]) {
    let centre = truth.iter().sum::<Vector2<f64>>() / 4.0;
    let mut bias = [0.0; 4];
    let mut sq = [0.0; 4];
    for k in 0..4 {
        let e = found[k] - truth[k];
        let mut b = 0.0;
        for j in [(k + 3) % 4, (k + 1) % 4] {
            let side = truth[j] - truth[k];
            let mut n = Vector2::new(side.y, -side.x).normalize();
            if n.dot(&(truth[k] - centre)) < 0.0 {
                n = -n;
            }
            b += n.dot(&e) / 2.0;
        }
        bias[k] = b;
        sq[k] = e.norm_squared();
    }
    (bias, sq)
}

#[derive(Default)]
struct CornerStats {
    /// Sum of the image-space error vectors (a constant shift shows here).
    vector_sum: Vector2<f64>,
    bias_sum: f64,
    sq_sum: f64,
    n: usize,
}

impl CornerStats {
    fn add(&mut self, found: &Corners, truth: &Corners) {
        let (b, s) = corner_errors(found, truth);
        self.bias_sum += b.iter().sum::<f64>();
        for k in 0..4 {
            self.vector_sum += found[k] - truth[k];
        }
        self.sq_sum += s.iter().sum::<f64>();
        self.n += 4;
    }
    fn bias(&self) -> f64 {
        self.bias_sum / self.n.max(1) as f64
    }
    fn mean_vector(&self) -> f64 {
        self.vector_sum.norm() / self.n.max(1) as f64
    }
    fn rms(&self) -> f64 {
        (self.sq_sum / self.n.max(1) as f64).sqrt()
    }
}

/// Errors of one calibration: head-marker position (m), yaw (rad), floor tilt (deg).
#[derive(Debug, Clone, Copy)]
struct CalError {
    position_m: f64,
    yaw_rad: f64,
    tilt_deg: f64,
}

#[derive(Default)]
struct MethodResult {
    frames: usize,
    seen: usize,
    ambiguous: usize,
    table_corners: CornerStats,
    head_corners: CornerStats,
    per_frame: Vec<CalError>,
    per_run: Vec<CalError>,
    failures: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Case {
    /// Seed paper, Figure 7: two 15 cm markers at 2 m, offset (0.2, 0.2, 0.105) m.
    Figure7,
    Lab(Scenario),
}

impl Case {
    fn name(self) -> String {
        match self {
            Case::Figure7 => "Figure 7 replica (two 15 cm markers, 2 m)".into(),
            Case::Lab(Scenario::Pitched) => {
                "lab: 8 cm head marker, head pitched 20° and rolled 5°".into()
            }
            Case::Lab(s) => format!("lab: 8 cm head marker, head {}", s.name()),
        }
    }
}

/// The simulated session of a case; `seed` varies the rig offsets and the noise.
fn make_session(case: Case, width: u32, height: u32, seed: u64) -> SimSession {
    match case {
        Case::Lab(s) => SimSession::new(s, width, height, seed).expect("lab session"),
        Case::Figure7 => SimSession::figure_seven(width, height, seed).expect("Figure 7 session"),
    }
}

fn make_sample(timestamp_us: i64, table: &MarkerPose, head: &MarkerPose, s: &SimSession) -> Sample {
    let vr = s.vr_pose(timestamp_us);
    Sample {
        timestamp_us,
        camera_from_table_marker: table.camera_from_marker,
        camera_from_head_marker: head.camera_from_marker,
        // As `FrameObservation::sample_poses`: every pose carries its
        // alternative, which `calibrate` resolves.
        camera_from_table_marker_alt: table.alternative_camera_from_marker,
        camera_from_head_marker_alt: head.alternative_camera_from_marker,
        world_from_rig: vr.world_from_rig,
        rig_from_center_eye: vr.rig_from_center_eye,
        table_noise: table.noise,
        head_noise: head.noise,
        table_noise_alt: table.alternative_noise,
        head_noise_alt: head.alternative_noise,
        detection: SampleDetection {
            table_reprojection_px: [
                table.reprojection_error_px,
                table.alternative_reprojection_error_px,
            ],
            head_reprojection_px: [
                head.reprojection_error_px,
                head.alternative_reprojection_error_px,
            ],
            head_width_px: 0.0,
        },
    }
}

fn cal_error(config: &CalibrationConfig, samples: &[Sample], s: &SimSession) -> Option<CalError> {
    let result = calibrate(config, samples).ok()?;
    let (p, y, t) = s.errors(&result.world_from_rig);
    Some(CalError {
        position_m: p,
        yaw_rad: y,
        tilt_deg: t,
    })
}

fn methods(intrinsics: &CameraIntrinsics, bound: EdgeBound) -> Vec<CornerSource> {
    vec![
        CornerSource::oracle(None),
        CornerSource::oracle(Some(bound)),
        CornerSource::opencv(CornerRefinement::Edge, intrinsics),
        CornerSource::opencv(CornerRefinement::OpenCvNone, intrinsics),
        CornerSource::opencv(CornerRefinement::OpenCvSubpix, intrinsics),
        CornerSource::opencv(CornerRefinement::OpenCvContour, intrinsics),
        CornerSource::opencv(CornerRefinement::OpenCvAprilTag, intrinsics),
        CornerSource::apriltag3(2.0),
        CornerSource::apriltag3(1.0),
    ]
}

/// Runs `trials` independent sessions of `frames` frames each.
fn run_case(
    case: Case,
    width: u32,
    height: u32,
    trials: usize,
    frames: usize,
) -> Vec<(String, MethodResult)> {
    let intrinsics = CameraIntrinsics::d435i_like(width, height);
    let probe = make_session(case, width, height, 0);
    let exposure = probe.scene.exposure;
    let bound = EdgeBound::new(
        exposure.grey(1.0) - exposure.grey(0.0),
        probe.scene.blur_sigma_px,
        probe.scene.noise_sigma,
    );
    let mut ms = methods(&intrinsics, bound);
    let mut results: Vec<MethodResult> = ms.iter().map(|_| MethodResult::default()).collect();
    let mut image = GrayImage::new(width, height);
    for trial in 0..trials {
        let seed = 1000 + 7919 * trial as u64 + width as u64;
        let mut s = make_session(case, width, height, seed);
        let mut config = s.rig.config.clone();
        config.method = Method::WorldYaw;
        let ids = [config.table_marker.id, config.head_marker.id];
        let sizes = [config.table_marker.size_m, config.head_marker.size_m];
        let mut samples: Vec<Vec<Sample>> = ms.iter().map(|_| Vec::new()).collect();
        for i in 0..frames {
            let ts = s.render_frame(i, &mut image);
            let truth = [
                s.scene.marker_corners_px(0).expect("table marker in view"),
                s.scene.marker_corners_px(1).expect("head marker in view"),
            ];
            for ((m, r), smp) in ms.iter_mut().zip(&mut results).zip(&mut samples) {
                r.frames += 1;
                let found = m.detect(&image, ids, [&truth[0], &truth[1]]);
                if let Some(c) = &found[0] {
                    r.table_corners.add(c, &truth[0]);
                }
                if let Some(c) = &found[1] {
                    r.head_corners.add(c, &truth[1]);
                }
                let poses: Vec<Option<MarkerPose>> = (0..2)
                    .map(|k| found[k].and_then(|c| estimate_pose(&c, sizes[k], &intrinsics).ok()))
                    .collect();
                if let (Some(t), Some(h)) = (&poses[0], &poses[1]) {
                    r.seen += 1;
                    if t.ambiguous || h.ambiguous {
                        r.ambiguous += 1;
                    }
                    let sample = make_sample(ts, t, h, &s);
                    match cal_error(&config, std::slice::from_ref(&sample), &s) {
                        Some(e) => r.per_frame.push(e),
                        None => r.failures += 1,
                    }
                    smp.push(sample);
                }
            }
        }
        for (r, smp) in results.iter_mut().zip(&samples) {
            if smp.is_empty() {
                continue;
            }
            match cal_error(&config, smp, &s) {
                Some(e) => r.per_run.push(e),
                None => r.failures += 1,
            }
        }
    }
    ms.into_iter().map(|m| m.name).zip(results).collect()
}

fn median_p95(v: &[f64]) -> (f64, f64) {
    (percentile(v, 0.5), percentile(v, 0.95))
}

/// Marker distances, side lengths and the edge bound of a case, in words.
fn geometry_note(case: Case, width: u32, height: u32) -> String {
    let mut s = make_session(case, width, height, 0);
    let rig = &s.rig;
    s.scene.markers[1].world_from_marker = rig.world_from_rig_true
        * rig.rig_from_center_eye(0.0)
        * rig.config.center_eye_from_head_marker;
    let exposure = s.scene.exposure;
    let contrast = exposure.grey(1.0) - exposure.grey(0.0);
    let bound = EdgeBound::new(contrast, s.scene.blur_sigma_px, s.scene.noise_sigma);
    let mut parts = Vec::new();
    for (i, name) in [(0, "table marker (A)"), (1, "head marker (B)")] {
        let distance = s.scene.camera_from_marker(i).translation.norm();
        let side = s.scene.marker_corners_px(i).map_or(f64::NAN, |c| {
            (0..4).map(|k| (c[(k + 1) % 4] - c[k]).norm()).sum::<f64>() / 4.0
        });
        let (offset, angle) = bound.side_sigmas(side);
        parts.push(format!(
            "{name} {:.0} cm at {distance:.2} m, sides ≈ {side:.1} px, edge CRLB σ offset {offset:.4} px / angle {:.3} mrad",
            s.scene.markers[i].size_m * 100.0,
            angle * 1e3
        ));
    }
    format!(
        "{} (contrast {contrast:.0} grey levels, blur σ {} px, noise σ {}).",
        parts.join("; "),
        s.scene.blur_sigma_px,
        s.scene.noise_sigma
    )
}

fn print_tables(
    note: &str,
    title: &str,
    width: u32,
    height: u32,
    trials: usize,
    frames: usize,
    results: &[(String, MethodResult)],
) {
    let f = CameraIntrinsics::d435i_like(width, height).fx;
    println!("\n### {title}, {width}×{height} (fx = {f})\n");
    println!("{note}\n");
    println!(
        "{trials} sessions × {frames} frames. Per frame: calibration from that frame alone; \
         {frames}-frame: one calibration per session. Errors: median / 95th percentile.\n"
    );
    println!("| detector | frames with both markers | ambiguous | per-frame position (mm) | per-frame yaw (°) | {frames}-frame position (mm) | {frames}-frame yaw (°) | max floor tilt (°) |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, r) in results {
        let pf_p: Vec<f64> = r.per_frame.iter().map(|e| e.position_m * 1e3).collect();
        let pf_y: Vec<f64> = r.per_frame.iter().map(|e| e.yaw_rad.to_degrees()).collect();
        let pr_p: Vec<f64> = r.per_run.iter().map(|e| e.position_m * 1e3).collect();
        let pr_y: Vec<f64> = r.per_run.iter().map(|e| e.yaw_rad.to_degrees()).collect();
        let tilt = r
            .per_frame
            .iter()
            .chain(&r.per_run)
            .map(|e| e.tilt_deg)
            .fold(f64::NAN, f64::max);
        let (a, b) = median_p95(&pf_p);
        let (c, d) = median_p95(&pf_y);
        let (e, g) = median_p95(&pr_p);
        let (h, i) = median_p95(&pr_y);
        println!(
            "| {name} | {}/{} | {} | {a:.2} / {b:.2} | {c:.3} / {d:.3} | {e:.2} / {g:.2} | {h:.3} / {i:.3} | {tilt:.1e} |",
            r.seen, r.frames, r.ambiguous
        );
        if r.failures > 0 {
            eprintln!("{name}: {} calibrations failed", r.failures);
        }
    }
    println!("\nCorner error against the analytic corners (bias along the outward normal: negative = inwards; RMS of the corner distance), px:\n");
    println!("| detector | table bias | table mean error vector | table RMS | head bias | head mean error vector | head RMS |");
    println!("|---|---|---|---|---|---|---|");
    for (name, r) in results {
        println!(
            "| {name} | {:+.3} | {:.3} | {:.3} | {:+.3} | {:.3} | {:.3} |",
            r.table_corners.bias(),
            r.table_corners.mean_vector(),
            r.table_corners.rms(),
            r.head_corners.bias(),
            r.head_corners.mean_vector(),
            r.head_corners.rms()
        );
    }
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    if !full {
        // Smoke run under `cargo test --all-targets`: one frame, one resolution.
        let results = run_case(Case::Figure7, 640, 480, 1, 1);
        for (name, r) in &results {
            if name.starts_with("ours") {
                assert_eq!(r.seen, 1, "{name} must see both markers");
            }
            for e in r.per_frame.iter().chain(&r.per_run) {
                assert!(
                    e.position_m.is_finite() && e.yaw_rad.is_finite() && e.tilt_deg.is_finite(),
                    "{name}: non-finite error {e:?}"
                );
            }
        }
        println!("accuracy smoke run ok (run `cargo bench --bench accuracy` for the tables)");
        return;
    }
    let trials = env_usize("ACCURACY_TRIALS", 10);
    let frames = env_usize("ACCURACY_FRAMES", 30);
    let cases: Vec<(Case, u32, u32)> = vec![
        (Case::Figure7, 640, 480),
        (Case::Figure7, 1280, 720),
        (Case::Figure7, 1920, 1080),
        (Case::Lab(Scenario::Still), 1280, 720),
        (Case::Lab(Scenario::Pitched), 1280, 720),
        // The small head marker at the lowest resolution: how the figures scale.
        (Case::Lab(Scenario::Still), 640, 480),
        (Case::Lab(Scenario::Pitched), 640, 480),
    ];
    // ACCURACY_WIDTH: only the cases at this image width (a quicker re-run).
    let only_width = env_usize("ACCURACY_WIDTH", 0) as u32;
    println!("## Accuracy (world-yaw method)");
    for (case, w, h) in cases {
        if only_width != 0 && w != only_width {
            continue;
        }
        let t0 = std::time::Instant::now();
        let results = run_case(case, w, h, trials, frames);
        print_tables(
            &geometry_note(case, w, h),
            &case.name(),
            w,
            h,
            trials,
            frames,
            &results,
        );
        eprintln!(
            "{} {w}x{h}: {:.1} s",
            case.name(),
            t0.elapsed().as_secs_f64()
        );
    }
}
