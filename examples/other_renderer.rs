//! The lab sessions through a second, independent image formation: what our
//! own renderer (`synth::render`) may be kinder about. The geometry (rig, head
//! motion, markers, VR poses) is the simulated session's; only the pixels
//! differ:
//!
//! * each pixel is 4 × 4 point samples of the scene, found by casting the
//!   sample's ray onto each marker's plane (no analytic edge coverage);
//! * the optics' blur (Gaussian, σ in image pixels) is applied to the samples
//!   *before* they are integrated over the pixel's area (ours blurs after);
//! * the camera's output is gamma-encoded (sRGB-like, 1/2.2), as a colour
//!   camera's is, not linear; white prints at 80 % and black at 6 %;
//! * light falls off by 15 % across the image, and the table marker lies at a
//!   dark table edge that touches its quiet zone on one side;
//! * noise σ 2 grey levels, then optionally JPEG (OTHER_JPEG=quality);
//! * the scene's occluders (the `occluded` scenario's hand) hide what is
//!   behind them near the markers; no background clutter.
//!
//! Each session is written with the plugin's own `SessionWriter` and replayed
//! through `pipeline::replay`, as `vrparity replay` does; errors against the
//! true rig as in `scripts/measure-sessions.py`.
//!
//!     cargo run --release --example other_renderer [-- SCENARIO...]
//!
//! SCENARIO: a `vrparity synth` scenario (default still, sway, pitched), or
//! `figure7`: the seed paper's Figure 7 (two 15 cm markers at 2 m, 30 frames;
//! position error at marker B, as `benches/accuracy.rs` reports it).
//!
//! Environment: OTHER_RES (e.g. 1280x720; default all three), OTHER_SEEDS
//! (default 3), OTHER_GAMMA (default 2.2; 1 = linear), OTHER_JPEG, OTHER_BLUR
//! (σ px, default 0.8), OTHER_NOISE (default 2), OTHER_WATCH=FRAME (issue 17:
//! 150-frame sessions with the scenario's event at FRAME, calibrated on the
//! first 45 frames and watched, e.g. `-- recenter sway` for a recenter and a
//! control), OTHER_KEEP=1 (leave the rendered sessions on disk for `vrparity
//! replay`), OTHER_FRAMES=N (session length), OTHER_STOP=1 (stop at the
//! precision targets as the plugin does, instead of using every frame). Lab
//! rows give the position error of the rig's origin, then a line with the
//! misalignment at the head and at the table marker.

use nalgebra::{Vector2, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use vrparity::calibration::{Method, WatchSettings};
use vrparity::camera::{jpeg_roundtrip, GrayImage, RecordedSession, SessionWriter};
use vrparity::geometry::cv_to_unity_vector;
use vrparity::pipeline::{replay, watch_recorded, ReplayOptions};
use vrparity::synth::session::{Scenario, SimSession, VR_INTERVAL_US};
use vrparity::synth::Scene;
use vrparity::vision::Detector;

const WHITE: f64 = 0.80;
const BLACK: f64 = 0.06;
const TABLE_EDGE: f64 = 0.10;

struct Settings {
    gamma: f64,
    blur_px: f64,
    noise: f64,
    jpeg: Option<u8>,
    /// Fall-off of the light across the image (0.15).
    light_falloff: f64,
    /// Whether the table marker lies at a dark table edge.
    table_edge: bool,
    /// Point samples per pixel and axis.
    supersample: usize,
    /// Whether each sample is placed at random within its sub-cell.
    jitter: bool,
}

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Reflectance of the scene along the ray through pixel position `px`
/// (OpenCV convention: integer coordinates are pixel centres).
fn reflectance(
    scene: &Scene,
    marker_from_camera: &[vrparity::geometry::Pose],
    px: Vector2<f64>,
    background: f64,
    table_edge: bool,
) -> f64 {
    let ray_cv = scene.intrinsics.unproject_cv(&px);
    let ray = cv_to_unity_vector(&ray_cv);
    let mut nearest = (f64::INFINITY, background);
    for (i, m) in scene.markers.iter().enumerate() {
        let marker_from_camera = &marker_from_camera[i];
        let o = marker_from_camera.transform_point(&Vector3::zeros());
        let d = marker_from_camera.rotation * ray;
        if d.z.abs() < 1e-12 {
            continue;
        }
        let t = -o.z / d.z;
        if t <= 0.0 || t >= nearest.0 {
            continue;
        }
        let p = o + d * t;
        let n = m.pattern.cells as f64;
        let cell = m.size_m / n;
        // Cells from the black square's top-left corner, rightwards and down.
        let a = (p.x + m.size_m / 2.0) / cell;
        let b = (m.size_m / 2.0 - p.y) / cell;
        let q = m.quiet_zone_cells;
        let s = q + m.surround_cells;
        let level = if (0.0..n).contains(&a) && (0.0..n).contains(&b) {
            if m.pattern.is_white(a as usize, b as usize) {
                WHITE
            } else {
                BLACK
            }
        } else if a >= -q && a < n + q && b >= -q && b < n + q {
            WHITE
        } else if a >= -s && a < n + s && b >= -s && b < n + s {
            m.surround_level
        } else if table_edge
            && i == 0
            && b >= n + q
            && b < n + q + 6.0
            && a >= -q - 6.0
            && a < n + q + 6.0
        {
            // The table marker: a dark table edge touching its quiet zone below.
            TABLE_EDGE
        } else {
            continue;
        };
        nearest = (t, level);
    }
    nearest.1
}

/// Whether image point `p` lies inside `polygon` (even–odd rule): the
/// scene's occluders (a hand over the head marker), drawn over everything.
fn inside(polygon: &[Vector2<f64>], p: Vector2<f64>) -> bool {
    let mut odd = false;
    for (i, a) in polygon.iter().enumerate() {
        let b = polygon[(i + 1) % polygon.len()];
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y) {
            odd = !odd;
        }
    }
    odd
}

fn render(scene: &Scene, settings: &Settings, rng: &mut StdRng) -> GrayImage {
    let (w, h) = (
        scene.intrinsics.width as usize,
        scene.intrinsics.height as usize,
    );
    let background = |x: f64, y: f64| {
        0.45 + 0.08 * (x * 0.013).sin() * (y * 0.021).cos() + 0.04 * (x * 0.002 + y * 0.003).sin()
    };
    let light = |x: f64, _y: f64| 1.0 - settings.light_falloff * x / w as f64;
    let mut linear: Vec<f64> = (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            background(x, y)
        })
        .collect();
    // Supersampled, blurred and integrated only around the markers: the
    // background elsewhere is smooth, so blur and area change nothing there.
    let ss = settings.supersample;
    let marker_from_camera: Vec<_> = (0..scene.markers.len())
        .map(|i| scene.camera_from_marker(i).inverse())
        .collect();
    let margin = (4.0 * settings.blur_px).ceil() as i64 + 8;
    for i in 0..scene.markers.len() {
        let m = &scene.markers[i];
        let grow =
            1.0 + 2.0 * (m.quiet_zone_cells + m.surround_cells + 6.0) / m.pattern.cells as f64;
        let mut grown = m.clone();
        grown.size_m *= grow;
        let mut probe = scene.clone();
        probe.markers = vec![grown];
        probe.world_from_camera = scene.world_from_camera;
        let Some(c) = probe.marker_corners_px(0) else {
            continue;
        };
        let x0 = (c.iter().map(|p| p.x).fold(f64::INFINITY, f64::min) as i64 - margin).max(0);
        let x1 = (c.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max) as i64 + margin)
            .min(w as i64 - 1);
        let y0 = (c.iter().map(|p| p.y).fold(f64::INFINITY, f64::min) as i64 - margin).max(0);
        let y1 = (c.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max) as i64 + margin)
            .min(h as i64 - 1);
        if x1 <= x0 || y1 <= y0 {
            continue;
        }
        let (rw, rh) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
        let (sw, sh) = (rw * ss, rh * ss);
        let mut samples = vec![0.0; sw * sh];
        for sy in 0..sh {
            for sx in 0..sw {
                // Stratified: one sample at a random place in each sub-cell,
                // so the pixel grid leaves no regular staircase on the edges.
                let (jx, jy) = if settings.jitter {
                    (rng.gen::<f64>(), rng.gen::<f64>())
                } else {
                    (0.5, 0.5)
                };
                let px = Vector2::new(
                    x0 as f64 + (sx as f64 + jx) / ss as f64 - 0.5,
                    y0 as f64 + (sy as f64 + jy) / ss as f64 - 0.5,
                );
                let occluder = scene
                    .occluders
                    .iter()
                    .find(|o| inside(&o.polygon, px))
                    .map(|o| o.level);
                samples[sy * sw + sx] = occluder.unwrap_or_else(|| {
                    reflectance(
                        scene,
                        &marker_from_camera,
                        px,
                        background(px.x, px.y),
                        settings.table_edge,
                    )
                });
            }
        }
        let samples = blur(&samples, sw, sh, settings.blur_px * ss as f64);
        for ry in 0..rh {
            for rx in 0..rw {
                let mut sum = 0.0;
                for dy in 0..ss {
                    let row = (ry * ss + dy) * sw + rx * ss;
                    sum += samples[row..row + ss].iter().sum::<f64>();
                }
                // Only the inner part: the region's border saw the blur cut off.
                let (x, y) = (x0 as usize + rx, y0 as usize + ry);
                let inner = rx as i64 >= margin / 2
                    && ry as i64 >= margin / 2
                    && (rw - rx) as i64 > margin / 2
                    && (rh - ry) as i64 > margin / 2;
                if inner || x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                    linear[y * w + x] = sum / (ss * ss) as f64;
                }
            }
        }
    }
    let noise = Normal::new(0.0, settings.noise.max(1e-9)).unwrap();
    let pixels = linear
        .iter()
        .enumerate()
        .map(|(k, &r)| {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            let e = (r * light(x, y)).clamp(0.0, 1.0).powf(1.0 / settings.gamma);
            (255.0 * e + noise.sample(rng)).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    let image = GrayImage {
        width: w as u32,
        height: h as u32,
        pixels,
    };
    match settings.jpeg {
        Some(q) => jpeg_roundtrip(&image, q).expect("JPEG"),
        None => image,
    }
}

/// Corner errors against the analytic corners over a session, per marker and
/// renderer (this one / ours): the mean along the outward diagonal (negative:
/// the square looks smaller), the mean error vector's length and the RMS.
#[derive(Default)]
struct CornerStats {
    /// [renderer][marker]
    sums: [[Sums; 2]; 2],
    missed: [[usize; 2]; 2],
}

/// Sums over corners of the error along the outward diagonal, the error
/// vector and its square.
#[derive(Default, Clone, Copy)]
struct Sums {
    outward: f64,
    vector: Vector2<f64>,
    squared: f64,
    count: usize,
}

impl CornerStats {
    fn print(&self, label: &str) {
        let mut line = format!("{label}:");
        for (r, name) in ["this", "ours"].iter().enumerate() {
            for m in 0..2 {
                let Sums {
                    outward: o,
                    vector: v,
                    squared: q,
                    count: n,
                } = self.sums[r][m];
                let n = n.max(1) as f64;
                line += &format!(
                    " {name}/{}: out {:+.3} vec {:.3} rms {:.3} (missed {})",
                    ["table", "head"][m],
                    o / n,
                    (v / n).norm(),
                    (q / n).sqrt(),
                    self.missed[r][m]
                );
            }
        }
        println!("{line}");
    }
}

fn corner_stats(sim: &SimSession, image: &GrayImage, ours: &GrayImage, stats: &mut CornerStats) {
    for (r, img) in [image, ours].into_iter().enumerate() {
        let mut detector = Detector::new(sim.dictionary).expect("detector");
        let found = detector.detect(img).expect("detect");
        for m in 0..2 {
            let truth = sim.scene.marker_corners_px(m).expect("corners");
            let c = truth.iter().sum::<Vector2<f64>>() / 4.0;
            let best = found.iter().filter(|d| d.edge_refined).min_by(|a, b| {
                let ca = a.corners_px.iter().sum::<Vector2<f64>>() / 4.0;
                let cb = b.corners_px.iter().sum::<Vector2<f64>>() / 4.0;
                (ca - c).norm().total_cmp(&(cb - c).norm())
            });
            let Some(d) =
                best.filter(|d| (d.corners_px.iter().sum::<Vector2<f64>>() / 4.0 - c).norm() < 5.0)
            else {
                stats.missed[r][m] += 1;
                continue;
            };
            for (corner, t) in d.corners_px.iter().zip(&truth) {
                let e = corner - t;
                let s = &mut stats.sums[r][m];
                s.outward += e.dot(&(t - c).normalize());
                s.vector += e;
                s.squared += e.norm_squared();
                s.count += 1;
            }
        }
    }
}

/// Separable Gaussian blur (σ in samples), edges clamped.
fn blur(v: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    if sigma <= 0.0 {
        return v.to_vec();
    }
    let r = (3.5 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f64 = k.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut s = 0.0;
                for (j, kj) in k.iter().enumerate() {
                    let o = j as i64 - r;
                    let (xx, yy) = if horizontal {
                        ((x + o).clamp(0, w as i64 - 1), y)
                    } else {
                        (x, (y + o).clamp(0, h as i64 - 1))
                    };
                    s += kj * src[yy as usize * w + xx as usize];
                }
                out[y as usize * w + x as usize] = s / norm;
            }
        }
        out
    };
    pass(&pass(v, true), false)
}

/// Frames of a watch session (issue 17's "Done when": 150, calibrated on the first 45).
const WATCH_FRAMES: usize = 150;
const WATCH_CALIBRATE_FRAMES: usize = 45;

/// Renders `frames` frames of `sim` through this image formation and writes
/// them, with the VR poses, as a session in `folder`. With `corners_only`
/// it prints the corner errors instead and writes nothing (returns false).
fn write_session(
    sim: &mut SimSession,
    frames: usize,
    settings: &Settings,
    seed: u64,
    folder: &std::path::Path,
    corners_only: bool,
) -> bool {
    let (w, h) = (sim.scene.intrinsics.width, sim.scene.intrinsics.height);
    let _ = std::fs::remove_dir_all(folder);
    let mut writer =
        (!corners_only).then(|| SessionWriter::create(folder, &sim.info()).expect("writer"));
    let end_us = frames as i64 * sim.rig.frame_interval_us + sim.latency_us + VR_INTERVAL_US;
    if let Some(writer) = writer.as_mut() {
        let mut t = 0;
        while t <= end_us {
            writer.add_vr_pose(&sim.vr_pose(t));
            t += VR_INTERVAL_US;
        }
    }
    let mut ours = GrayImage::new(w, h);
    let mut stats = CornerStats::default();
    let mut rng = StdRng::seed_from_u64(seed ^ 0x07e7);
    for i in 0..frames {
        let ts = sim.render_frame(i, &mut ours);
        let image = render(&sim.scene, settings, &mut rng);
        match writer.as_mut() {
            Some(writer) => writer.add_frame(ts, &image).expect("frame"),
            None => corner_stats(sim, &image, &ours, &mut stats),
        }
    }
    match writer {
        Some(writer) => {
            writer.finish().expect("finish");
            true
        }
        None => {
            let name = sim.scenario.name();
            stats.print(&format!("{name} {w}x{h} seed {seed}"));
            false
        }
    }
}

/// Issue 17's check on this image formation: calibrates on the first 45
/// frames, watches the rest, prints one table row.
fn print_watch(folder: &std::path::Path, seed: u64, event_frame: usize, sim: &SimSession) {
    let (w, h) = (sim.scene.intrinsics.width, sim.scene.intrinsics.height);
    let name = sim.scenario.name();
    let session = RecordedSession::load(folder).expect("load");
    let report = watch_recorded(
        &session,
        WATCH_CALIBRATE_FRAMES,
        Method::WorldYaw,
        WatchSettings::default(),
    )
    .expect("watch");
    let frame_of = |t: i64| {
        session
            .frames
            .iter()
            .position(|f| f.timestamp_us >= t)
            .map_or("?".to_string(), |i| i.to_string())
    };
    let event = if sim.scenario.is_drift() {
        event_frame.to_string()
    } else {
        "none".into()
    };
    let detections: Vec<String> = report
        .detections
        .iter()
        .map(|d| {
            format!(
                "frame {} ({:?}, {:.1} mm, {:.2}°, χ² {:.0})",
                frame_of(d.timestamp_us),
                d.kind,
                d.offset_norm_mm,
                d.rotation_offset_deg,
                d.statistic
            )
        })
        .collect();
    println!(
        "| {w}x{h} | {name} | {seed} | {event} | {} | {} | {}/{} |",
        report.first_drift_us.map_or("none".into(), frame_of),
        if detections.is_empty() {
            "—".into()
        } else {
            detections.join("; ")
        },
        report.status.frames_tested,
        report.frames_after_calibration
    );
}

fn main() {
    let scenarios: Vec<String> = std::env::args().skip(1).collect();
    let scenarios = if scenarios.is_empty() {
        vec!["still".into(), "sway".into(), "pitched".into()]
    } else {
        scenarios
    };
    let resolutions: Vec<(u32, u32)> = match std::env::var("OTHER_RES") {
        Ok(r) => r
            .split(',')
            .map(|s| {
                let (w, h) = s.split_once('x').expect("OTHER_RES like 1280x720");
                (w.parse().unwrap(), h.parse().unwrap())
            })
            .collect(),
        Err(_) => vec![(640, 480), (1280, 720), (1920, 1080)],
    };
    let seeds = env_f64("OTHER_SEEDS", 3.0) as u64;
    let settings = Settings {
        gamma: env_f64("OTHER_GAMMA", 2.2),
        blur_px: env_f64("OTHER_BLUR", 0.8),
        noise: env_f64("OTHER_NOISE", 2.0),
        jpeg: std::env::var("OTHER_JPEG")
            .ok()
            .and_then(|q| q.parse().ok()),
        light_falloff: env_f64("OTHER_LIGHT", 0.15),
        table_edge: env_f64("OTHER_TABLE_EDGE", 1.0) != 0.0,
        supersample: env_f64("OTHER_SS", 4.0) as usize,
        jitter: env_f64("OTHER_JITTER", 1.0) != 0.0,
    };
    let corners_only = std::env::var_os("OTHER_CORNERS").is_some();
    // OTHER_KEEP=1: leave the rendered sessions on disk (for `vrparity replay`).
    let keep = std::env::var_os("OTHER_KEEP").is_some();
    // OTHER_FRAMES=N: sessions of N frames; OTHER_STOP=1: the calibration
    // stops at its precision targets as the plugin does (after at least 10
    // samples) instead of using every frame.
    let frames_override: Option<usize> = std::env::var("OTHER_FRAMES")
        .ok()
        .map(|v| v.parse().expect("OTHER_FRAMES=count"));
    let plugin_stop = std::env::var_os("OTHER_STOP").is_some();
    // OTHER_WATCH=FRAME: issue 17's watch sessions (150 frames, the event at FRAME).
    let watch: Option<usize> = std::env::var("OTHER_WATCH")
        .ok()
        .map(|v| v.parse().expect("OTHER_WATCH=frame"));
    println!(
        "second renderer: gamma {}, blur {} px before pixel integration, noise {}, JPEG {:?}",
        settings.gamma, settings.blur_px, settings.noise, settings.jpeg
    );
    if watch.is_some() {
        println!("| resolution | scenario | seed | event at frame | first flagged frame | detections (kind, offset, χ²) | frames tested |");
        println!("|---|---|---|---|---|---|---|");
    } else {
        println!("| resolution | scenario | frames usable | position error mm (seeds) | yaw error ° (seeds) | reported SE mm / ° (first seed) |");
        println!("|---|---|---|---|---|---|");
    }
    let work = std::env::temp_dir().join(format!("vrparity-other-renderer-{}", std::process::id()));
    for &(w, h) in &resolutions {
        for name in &scenarios {
            // "figure7": the seed paper's Figure 7 (`SimSession::figure_seven`),
            // 30 frames, errors at its marker B as `benches/accuracy.rs` reports them.
            let figure7 = name == "figure7";
            let scenario: Scenario = if figure7 {
                Scenario::Still
            } else {
                name.parse().expect("scenario")
            };
            let (mut usable, mut frames_total) = (0, 0);
            let (mut pos, mut yaw) = (Vec::new(), Vec::new());
            let (mut at_head, mut at_table) = (Vec::new(), Vec::new());
            let mut se = None;
            for seed in 1..=seeds {
                let mut sim = if figure7 {
                    SimSession::figure_seven(w, h, seed)
                } else {
                    SimSession::new(scenario, w, h, seed)
                }
                .expect("session");
                let folder = work.join(format!("{name}-{w}x{h}-{seed}"));
                if let Some(event_frame) = watch {
                    sim.set_event_frame(event_frame);
                    write_session(&mut sim, WATCH_FRAMES, &settings, seed, &folder, false);
                    print_watch(&folder, seed, event_frame, &sim);
                    let _ = std::fs::remove_dir_all(&folder);
                    continue;
                }
                let frames = frames_override.unwrap_or(if figure7 {
                    30
                } else {
                    scenario.default_frames()
                });
                if !write_session(&mut sim, frames, &settings, seed, &folder, corners_only) {
                    continue;
                }
                let session = RecordedSession::load(&folder).expect("load");
                let report = replay(
                    &session,
                    ReplayOptions {
                        method: Method::WorldYaw,
                        // Every frame, as the accuracy bench calibrates (not
                        // stopped at the precision targets after 10), unless
                        // OTHER_STOP asks for the plugin's own stop.
                        min_samples: (!plugin_stop).then_some(frames),
                        ..ReplayOptions::default()
                    },
                    |_| {},
                )
                .expect("replay");
                usable += report.frames.usable;
                frames_total += report.frames.frames;
                // Where the unusable frames went (issue 12: nothing dropped silently).
                println!(
                    "{name} {w}x{h} seed {seed}: {} of {} usable; rejected {:?}",
                    report.frames.usable, report.frames.frames, report.status.rejected
                );
                let Some(result) = report.result else {
                    println!(
                        "{name} {w}x{h} seed {seed}: no result ({:?})",
                        report.failure
                    );
                    continue;
                };
                println!(
                    "{name} {w}x{h} seed {seed}: calibrated on {} samples",
                    result.quality.samples_used
                );
                let world_from_rig_true = sim.rig.world_from_rig_true;
                let world_from_rig_est = result.world_from_rig;
                if figure7 {
                    let (at_b_m, yaw_rad, _) = sim.errors(&world_from_rig_est);
                    pos.push(at_b_m * 1000.0);
                    yaw.push(yaw_rad.to_degrees());
                } else {
                    pos.push(
                        (world_from_rig_est.translation - world_from_rig_true.translation).norm()
                            * 1000.0,
                    );
                    // A real point is fixed in the rig (the headset tracks in it): its
                    // misalignment is where the estimated rig puts it against where the
                    // true rig does. At the head (mid-session) and at the table marker,
                    // where the patient reaches; the rig's origin is wherever the VR
                    // runtime put it (here up to 2.8 m from the head).
                    let misaligned_mm = |p_world: Vector3<f64>| {
                        let p_rig = world_from_rig_true.inverse().transform_point(&p_world);
                        (world_from_rig_est.transform_point(&p_rig) - p_world).norm() * 1000.0
                    };
                    let t_mid = 0.5 * frames as f64 * sim.rig.frame_interval_us as f64 * 1e-6;
                    let world_from_head_marker = world_from_rig_true
                        * sim.rig.rig_from_center_eye(t_mid)
                        * sim.rig.config.center_eye_from_head_marker;
                    at_head.push(misaligned_mm(world_from_head_marker.translation));
                    at_table.push(misaligned_mm(
                        sim.rig.world_from_real_table_marker().translation,
                    ));
                    let yaw_of = |p: &vrparity::geometry::Pose| {
                        let f = p.rotation * Vector3::z();
                        f.x.atan2(f.z)
                    };
                    let d =
                        (yaw_of(&world_from_rig_est) - yaw_of(&world_from_rig_true)).to_degrees();
                    yaw.push((d + 180.0).rem_euclid(360.0) - 180.0);
                }
                se.get_or_insert((
                    result.quality.position_std_error_mm.unwrap_or(f64::NAN),
                    result.quality.yaw_std_error_deg.unwrap_or(f64::NAN),
                ));
                if keep {
                    println!(
                        "{name} {w}x{h} seed {seed}: session kept in {}",
                        folder.display()
                    );
                } else {
                    let _ = std::fs::remove_dir_all(&folder);
                }
            }
            if watch.is_some() || corners_only {
                // Their rows were printed per session.
                continue;
            }
            let join = |v: &[f64], f: &dyn Fn(f64) -> String| {
                v.iter().map(|x| f(*x)).collect::<Vec<_>>().join(" / ")
            };
            let se = se.unwrap_or((f64::NAN, f64::NAN));
            println!(
                "| {w}x{h} | {name} | {usable}/{frames_total} ({:.0} %) | {} | {} | {:.1} / {:.2} |",
                100.0 * usable as f64 / frames_total.max(1) as f64,
                join(&pos, &|x| format!("{x:.1}")),
                join(&yaw, &|x| format!("{x:+.2}")),
                se.0,
                se.1
            );
            if !figure7 {
                println!(
                    "  {name} {w}x{h}: misalignment at the head {} mm, at the table marker {} mm (seeds)",
                    join(&at_head, &|x| format!("{x:.1}")),
                    join(&at_table, &|x| format!("{x:.1}"))
                );
            }
        }
    }
}
