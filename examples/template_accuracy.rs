//! Corner accuracy of the edge refinement and of the model-based (template)
//! refinement on one marker, against the scene's analytic corners, over
//! views and frames: the error each view repeats (its frames' mean) and the
//! frame-to-frame scatter.
//!
//!     cargo run --release --example template_accuracy -- [views] [frames]
//!
//! Conditions (env): TA_WIDTH (640), TA_HEIGHT (480), TA_SIZE_M (0.08),
//! TA_DIST_M (2.5), TA_BLUR (0.9), TA_NOISE (2), TA_PSF (gauss: the
//! renderer's own; disk | mixed: not a Gaussian; fine: the Gaussian again;
//! each of the last three rendered TA_FINE (4) times finer, blurred there
//! and box-averaged),
//! TA_JPEG (quality, 0 = none), TA_SURROUND (cells of black plastic beyond
//! the quiet zone, 0 = none), TA_GRADIENT (lighting gradient 0–1), TA_TILT
//! (view angle off the marker's normal, °; default random within ±35°),
//! TA_ROLL (1: rolled at random; 0: edges along the pixel rows and columns),
//! TA_QUIET (quiet zone, cells; the standard layout has 1).

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use vrparity::camera::{jpeg_roundtrip, GrayImage};
use vrparity::geometry::{CameraIntrinsics, Pose};
use vrparity::synth::rig::look_at;
use vrparity::synth::{Scene, SceneMarker};
use vrparity::vision::{marker_pattern, refine_corners_model, Detector, Dictionary};

fn env(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

/// Renders `scene` with a point-spread function that is not a Gaussian:
/// 4× finer without blur, convolved there with a disk (radius `r` px of the
/// final image; "mixed" adds the Gaussian too), averaged over 4×4 blocks.
fn render_psf(scene: &Scene, psf: &str, rng: &mut impl Rng) -> GrayImage {
    let k = env("TA_FINE", 4.0) as usize;
    let base = scene.intrinsics;
    let mut fine = scene.clone();
    fine.intrinsics = CameraIntrinsics {
        width: base.width * k as u32,
        height: base.height * k as u32,
        fx: base.fx * k as f64,
        fy: base.fy * k as f64,
        cx: (base.cx + 0.5) * k as f64 - 0.5,
        cy: (base.cy + 0.5) * k as f64 - 0.5,
        distortion: base.distortion,
    };
    fine.noise_sigma = 0.0;
    let sigma = scene.blur_sigma_px;
    // A disk of the same second moment as the Gaussian: r = 2σ.
    let (radius, gauss) = match psf {
        "disk" => (2.0 * sigma, 0.0),
        // The Gaussian alone, applied before the pixel's area integration.
        "fine" => (0.0, sigma),
        _ => (1.4 * sigma, 0.7 * sigma),
    };
    fine.blur_sigma_px = gauss * k as f64;
    let levels = fine.render_levels();
    let (fw, fh) = (
        fine.intrinsics.width as usize,
        fine.intrinsics.height as usize,
    );
    // Disk kernel on the fine grid.
    let rf = radius * k as f64;
    let ri = rf.ceil() as isize;
    let mut taps = vec![];
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= rf * rf {
                taps.push((dx, dy));
            }
        }
    }
    let (w, h) = (base.width as usize, base.height as usize);
    let mut out = GrayImage::new(base.width, base.height);
    let normal = rand_distr::Normal::new(0.0, scene.noise_sigma.max(1e-9)).unwrap();
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0f64;
            let mut cnt = 0.0f64;
            for sy in 0..k {
                for sx in 0..k {
                    let (fx, fy) = ((x * k + sx) as isize, (y * k + sy) as isize);
                    for &(dx, dy) in &taps {
                        let (px, py) = (
                            (fx + dx).clamp(0, fw as isize - 1) as usize,
                            (fy + dy).clamp(0, fh as isize - 1) as usize,
                        );
                        acc += levels[py * fw + px] as f64;
                        cnt += 1.0;
                    }
                }
            }
            let v = acc / cnt + rng.sample(normal);
            out.pixels[y * w + x] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let views: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let frames: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let width = env("TA_WIDTH", 640.0) as u32;
    let height = env("TA_HEIGHT", 480.0) as u32;
    let size_m = env("TA_SIZE_M", 0.08);
    let dist_m = env("TA_DIST_M", 2.5);
    let blur = env("TA_BLUR", 0.9);
    let noise = env("TA_NOISE", 2.0);
    let jpeg_q = env("TA_JPEG", 0.0) as u8;
    let surround = env("TA_SURROUND", 0.0);
    let gradient = env("TA_GRADIENT", 0.0);
    let psf = std::env::var("TA_PSF").unwrap_or_else(|_| "gauss".into());
    let (dict, id) = (Dictionary::AprilTag36h11, 1);
    let pattern = marker_pattern(dict, id).unwrap();
    let mut det = Detector::new(dict).unwrap();
    // The edge refinement alone; the model fit is applied below.
    det.set_model_refinement(false);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    // Per method: view means (repeated error) and per-frame deviations, px.
    let mut rep = [vec![], vec![]];
    let mut scatter = [vec![], vec![]];
    let (mut edge_ok, mut template_ok, mut template_err) = (0, 0, vec![]);
    let mut cell = vec![];
    let mut micros = vec![];
    for view in 0..views {
        let mut scene = Scene::d435i_like(width, height);
        scene.world_from_camera = Pose::IDENTITY;
        // A marker facing the camera within ±35° yaw/pitch, off-centre by up to ⅓ of the view.
        let yaw: f64 = rng.gen_range(-35f64..35.0).to_radians();
        // TA_TILT: a marker seen at this angle (°) off its normal, in pitch (a table marker).
        let tilt = env("TA_TILT", 0.0);
        let pitch: f64 = if tilt > 0.0 {
            rng.gen_range(tilt - 5.0..tilt + 5.0).to_radians()
        } else {
            rng.gen_range(-35f64..35.0).to_radians()
        };
        let roll: f64 = rng.gen_range(-180f64..180.0).to_radians() * env("TA_ROLL", 1.0);
        let off = Vector3::new(
            rng.gen_range(-0.3..0.3) * dist_m * 0.6,
            rng.gen_range(-0.2..0.2) * dist_m * 0.6,
            dist_m,
        );
        let facing = look_at(
            off,
            off * 2.0 - Vector3::new(yaw.sin(), pitch.sin(), 0.0) * dist_m,
        );
        let spin = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
        let world_from_marker = Pose::new(facing.rotation * spin, off);
        let mut m = SceneMarker::new(pattern.clone(), size_m, world_from_marker);
        m.quiet_zone_cells = env("TA_QUIET", 1.0);
        if surround > 0.0 {
            m.surround_cells = surround;
            m.surround_level = 0.05;
        }
        scene.markers.push(m);
        scene.blur_sigma_px = blur;
        scene.noise_sigma = noise;
        scene.lighting.gradient = gradient;
        scene.lighting.gradient_angle = rng.gen_range(0.0..std::f64::consts::TAU);
        let Some(truth) = scene.marker_corners_px(0) else {
            continue;
        };
        cell.push((truth[1] - truth[0]).norm() / pattern.cells as f64);
        let mut errs: [Vec<[Vector2<f64>; 4]>; 2] = [vec![], vec![]];
        for f in 0..frames {
            scene.seed = view * 1000 + f;
            let mut image = if psf == "gauss" {
                scene.render()
            } else {
                render_psf(&scene, &psf, &mut rng)
            };
            if jpeg_q > 0 {
                image = jpeg_roundtrip(&image, jpeg_q).unwrap();
            }
            det.reset();
            let found = det.detect(&image).unwrap();
            let Some(d) = found.iter().find(|d| d.id == id && d.edge_refined) else {
                continue;
            };
            edge_ok += 1;
            errs[0].push([0, 1, 2, 3].map(|k| d.corners_px[k] - truth[k]));
            let t0 = std::time::Instant::now();
            let fitted =
                refine_corners_model(&image, &d.corners_px, &pattern, Some(&scene.intrinsics));
            micros.push(t0.elapsed().as_secs_f64() * 1e6);
            match fitted {
                Ok(c) => {
                    template_ok += 1;
                    errs[1].push([0, 1, 2, 3].map(|k| c[k] - truth[k]));
                }
                Err(e) => template_err.push(e.to_string()),
            }
        }
        for m in 0..2 {
            if errs[m].is_empty() {
                continue;
            }
            let nf = errs[m].len() as f64;
            for k in 0..4 {
                let mean = errs[m].iter().map(|e| e[k]).sum::<Vector2<f64>>() / nf;
                rep[m].push(mean.x);
                rep[m].push(mean.y);
                for e in &errs[m] {
                    scatter[m].push((e[k] - mean).x);
                    scatter[m].push((e[k] - mean).y);
                }
            }
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let mean_cell = cell.iter().sum::<f64>() / cell.len().max(1) as f64;
    println!(
        "{width}x{height} size {size_m} m at {dist_m} m (cell {mean_cell:.2} px), blur {blur} psf {psf}, noise {noise}, jpeg {jpeg_q}, surround {surround}, gradient {gradient}; {views} views × {frames} frames"
    );
    println!(
        "edge:     found {edge_ok}, repeated RMS {:.4} px, scatter RMS {:.4} px",
        rms(&rep[0]),
        rms(&scatter[0])
    );
    micros.sort_by(|a, b| a.total_cmp(b));
    println!(
        "template: fitted {template_ok}, repeated RMS {:.4} px, scatter RMS {:.4} px, {:.0} µs per fit (median)",
        rms(&rep[1]),
        rms(&scatter[1]),
        micros.get(micros.len() / 2).copied().unwrap_or(f64::NAN)
    );
    if !template_err.is_empty() {
        template_err.sort();
        template_err.dedup();
        println!("template failures: {}", template_err.len());
        for e in template_err.iter().take(5) {
            println!("  {e}");
        }
    }
}
