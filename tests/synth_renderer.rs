//! Validates the synthetic renderer against the analytic projection.
//!
//! Edge positions are measured from the image alone with the area integral:
//! along a scanline crossing an edge from `a` to `b` (pixel indices), the
//! edge lies at `a − ½ + Σ w` where `w` is the white fraction when white comes
//! first (the black fraction otherwise). This is exact for area-sampled
//! straight edges and unchanged by any symmetric blur.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use vrparity::camera::GrayImage;
use vrparity::geometry::{CameraIntrinsics, Pose};
use vrparity::synth::{edge_pixel_dark_fraction, MarkerPattern, Occluder, Scene, SceneMarker};

const SCAN_HALF: i64 = 7;

struct EdgeStats {
    per_edge_mean: Vec<f64>,
    /// Signed along the outward normal direction of the scan (positive = marker too big).
    outward_mean: f64,
    rms: f64,
    count: usize,
}

type Pixels<'a> = &'a dyn Fn(i64, i64) -> Option<f64>;

fn pixels_u8(img: &GrayImage) -> impl Fn(i64, i64) -> Option<f64> + '_ {
    move |x, y| {
        (x >= 0 && y >= 0 && x < img.width as i64 && y < img.height as i64)
            .then(|| img.get(x as u32, y as u32) as f64)
    }
}

fn pixels_f32(levels: &[f32], width: u32, height: u32) -> impl Fn(i64, i64) -> Option<f64> + '_ {
    move |x, y| {
        (x >= 0 && y >= 0 && x < width as i64 && y < height as i64)
            .then(|| levels[y as usize * width as usize + x as usize] as f64)
    }
}

/// Measures the four edges of marker 0 (a solid black square) against the projection.
fn measure_edges(scene: &Scene, pixel: Pixels) -> EdgeStats {
    let black = scene.exposure.grey(0.0);
    let white = scene.exposure.grey(1.0);
    let cam = &scene.intrinsics;
    let camera_from_marker = scene.camera_from_marker(0);
    let h = scene.markers[0].size_m / 2.0;
    let corners = [(-h, h), (h, h), (h, -h), (-h, -h)];
    let project = |x: f64, y: f64| {
        cam.project_unity(&camera_from_marker.transform_point(&Vector3::new(x, y, 0.0)))
            .expect("marker in front of the camera")
    };
    let centre = project(0.0, 0.0);
    let mut per_edge_mean = Vec::new();
    let (mut sum_out, mut sum_sq, mut count) = (0.0, 0.0, 0usize);
    for e in 0..4 {
        let (a, b) = (corners[e], corners[(e + 1) % 4]);
        let at = |l: f64| project(a.0 + l * (b.0 - a.0), a.1 + l * (b.1 - a.1));
        let (pa, pb) = (at(0.0), at(1.0));
        let d = pb - pa;
        // Scan along x (rows) for steep edges, along y (columns) for flat ones.
        let along_x = d.x.abs() < d.y.abs();
        let comp = |p: Vector2<f64>| if along_x { (p.x, p.y) } else { (p.y, p.x) };
        let (lo, hi) = {
            let (_, ya) = comp(at(0.15));
            let (_, yb) = comp(at(0.85));
            (ya.min(yb).ceil() as i64, ya.max(yb).floor() as i64)
        };
        let mut offsets = Vec::new();
        for line in lo..=hi {
            // Edge crossing of this scanline by bisection on the edge parameter.
            let (mut l0, mut l1) = (0.0, 1.0);
            let f = |l: f64| comp(at(l)).1 - line as f64;
            if f(l0) * f(l1) > 0.0 {
                continue;
            }
            for _ in 0..100 {
                let m = 0.5 * (l0 + l1);
                if f(l0) * f(m) <= 0.0 {
                    l1 = m;
                } else {
                    l0 = m;
                }
            }
            let (edge, _) = comp(at(0.5 * (l0 + l1)));
            // Black (interior) on the + side if the centre is on the + side of the edge line.
            let probe = if along_x {
                Vector2::new(edge + 1.0, line as f64)
            } else {
                Vector2::new(line as f64, edge + 1.0)
            };
            let side = |p: Vector2<f64>| d.x * (p.y - pa.y) - d.y * (p.x - pa.x);
            let black_after = side(probe).signum() == side(centre).signum();
            let start = edge.round() as i64 - SCAN_HALF;
            let mut integral = 0.0;
            let mut ok = true;
            for k in start..=start + 2 * SCAN_HALF {
                let v = if along_x {
                    pixel(k, line)
                } else {
                    pixel(line, k)
                };
                let Some(v) = v else {
                    ok = false;
                    break;
                };
                let w = (v - black) / (white - black);
                integral += if black_after { w } else { 1.0 - w };
            }
            if !ok {
                continue;
            }
            let measured = start as f64 - 0.5 + integral;
            let off = measured - edge;
            offsets.push(off);
            // Outward = towards the white side.
            sum_out += if black_after { -off } else { off };
            sum_sq += off * off;
            count += 1;
        }
        assert!(
            offsets.len() > 50,
            "edge {e}: only {} scanlines",
            offsets.len()
        );
        per_edge_mean.push(offsets.iter().sum::<f64>() / offsets.len() as f64);
    }
    EdgeStats {
        per_edge_mean,
        outward_mean: sum_out / count as f64,
        rms: (sum_sq / count as f64).sqrt(),
        count,
    }
}

fn distorted(mut cam: CameraIntrinsics) -> CameraIntrinsics {
    cam.distortion = [0.12, -0.22, 0.0012, -0.0009, 0.08];
    cam
}

fn solid_scene(cam: CameraIntrinsics, camera_from_marker: Pose) -> Scene {
    let mut scene = Scene::new(cam);
    scene.world_from_camera = Pose::new(
        UnitQuaternion::from_euler_angles(0.1, -0.3, 0.05),
        Vector3::new(0.4, 1.2, -0.7),
    );
    let mut marker = SceneMarker::new(
        MarkerPattern::solid_black(8),
        0.30,
        scene.world_from_camera * camera_from_marker,
    );
    marker.quiet_zone_cells = 1.5;
    scene.markers.push(marker);
    scene.background = 0.3;
    scene
}

#[test]
fn rendered_edges_lie_on_the_analytic_projection() {
    let facing = Pose::new(
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.0),
        Vector3::new(0.0123, -0.0071, 1.1),
    );
    // Tilted 40° about a slanted axis and rolled, so no edge is axis-aligned.
    let tilted = Pose::new(
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.26)
            * UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, 0.0)),
                40f64.to_radians(),
            ),
        Vector3::new(-0.05, 0.03, 1.0),
    );
    let base = CameraIntrinsics::d435i_like(1280, 720);
    let mut worst: f64 = 0.0;
    for (pose_name, pose) in [("facing", facing), ("tilted 40°", tilted)] {
        for (dist_name, cam) in [("ideal", base), ("distorted", distorted(base))] {
            for (blur, noise) in [(0.0, 0.0), (0.8, 0.0), (0.8, 2.0)] {
                let mut scene = solid_scene(cam, pose);
                scene.blur_sigma_px = blur;
                scene.noise_sigma = noise;
                scene.seed = 7;
                let img = scene.render();
                let s = measure_edges(&scene, &pixels_u8(&img));
                println!(
                    "{pose_name:10} {dist_name:9} blur {blur:.1} noise {noise:.1}: \
                     outward mean {:+.5} px, RMS {:.5} px, per edge {:+.5?} ({} scanlines)",
                    s.outward_mean, s.rms, s.per_edge_mean, s.count
                );
                assert!(
                    s.outward_mean.abs() <= 0.01,
                    "{pose_name} {dist_name}: {}",
                    s.outward_mean
                );
                for m in &s.per_edge_mean {
                    assert!(
                        m.abs() <= 0.01,
                        "{pose_name} {dist_name} blur {blur} noise {noise}: {m}"
                    );
                    worst = worst.max(m.abs());
                }
                if noise == 0.0 {
                    // Without noise only 8-bit quantisation remains.
                    assert!(s.rms < 0.02, "{pose_name} {dist_name}: RMS {}", s.rms);
                    // Before quantisation the edges are exact.
                    let levels = scene.render_levels();
                    let (w, h) = (scene.intrinsics.width, scene.intrinsics.height);
                    let f = measure_edges(&scene, &pixels_f32(&levels, w, h));
                    println!(
                        "{:38} unquantised: outward mean {:+.6} px, RMS {:.6} px",
                        "", f.outward_mean, f.rms
                    );
                    assert!(
                        f.rms < 1e-3,
                        "{pose_name} {dist_name}: unquantised RMS {}",
                        f.rms
                    );
                }
            }
        }
    }
    println!("worst per-edge mean offset {worst:.5} px");
}

/// A marker so large that only its left edge is in view, placed at x = 10.0 px.
fn half_plane_scene(edge_x: f64) -> Scene {
    let cam = CameraIntrinsics::ideal(40, 20, 500.0);
    let mut scene = Scene::new(cam);
    let z = 1.0;
    let size = 10.0;
    let left_x = (edge_x - cam.cx) / cam.fx * z;
    let camera_from_marker = Pose::from_translation(Vector3::new(left_x + size / 2.0, 0.0, z));
    scene.markers.push(SceneMarker::new(
        MarkerPattern::solid_black(1),
        size,
        camera_from_marker,
    ));
    scene
}

/// A camera blurs the light, then integrates it over the pixel: across an
/// edge along the pixel columns, pixel n's dark fraction is the pixel's box
/// convolved with the blur, σ·[Ψ((n + ½ − e)/σ) − Ψ((n − ½ − e)/σ)], at
/// every sub-pixel phase of the edge e. Blurring the area-integrated pixels
/// instead (the renderer's order away from markers) gives a staircase
/// response, off by up to 8.9 / 2.8 / 1.2 % of the contrast at σ 0.5 / 0.8 /
/// 1.3 px, which the model fit turned into a 0.006 px corner error repeated
/// by views square to the pixel grid.
#[test]
fn an_edge_along_the_pixel_grid_renders_as_the_pixel_box_convolved_with_the_blur() {
    for sigma in [0.5, 0.8, 1.3] {
        let mut worst: f64 = 0.0;
        for phase in 0..10 {
            let edge = 20.0 + phase as f64 / 10.0;
            let mut scene = half_plane_scene(edge);
            scene.blur_sigma_px = sigma;
            let levels = scene.render_levels();
            let (black, white) = (scene.exposure.grey(0.0), scene.exposure.grey(1.0));
            let w = scene.intrinsics.width as usize;
            for row in [3usize, 10] {
                for n in 12..29 {
                    let x = n as f64;
                    let expected = edge_pixel_dark_fraction(x, edge, sigma);
                    let dark = (white - levels[row * w + n] as f64) / (white - black);
                    worst = worst.max((dark - expected).abs());
                }
            }
        }
        println!(
            "blur σ {sigma}: worst pixel {:.3} % of the contrast off",
            100.0 * worst
        );
        assert!(
            worst < 0.005,
            "blur σ {sigma}: a pixel {:.2} % of the contrast off the camera's response",
            100.0 * worst
        );
    }
}

#[test]
fn pixel_centre_convention() {
    let scene = half_plane_scene(10.0);
    let img = scene.render();
    let (black, white) = (scene.exposure.grey(0.0), scene.exposure.grey(1.0));
    let mid = ((black + white) / 2.0).round() as u8;
    for y in 0..img.height {
        assert_eq!(img.get(9, y), white as u8, "row {y}");
        assert_eq!(img.get(10, y), mid, "row {y}");
        assert_eq!(img.get(11, y), black as u8, "row {y}");
        assert_eq!(img.get(0, y), white as u8);
    }
    // A quarter-pixel shift moves a quarter of the grey range.
    let img = half_plane_scene(10.25).render();
    let expect = (black + 0.75 * (white - black)).round() as u8;
    assert_eq!(img.get(10, 5), expect);
    assert!((scene.marker_corners_px(0).unwrap()[0].x - 10.0).abs() < 1e-9);
}

#[test]
fn noise_has_the_requested_sigma() {
    let mut scene = Scene::d435i_like(640, 480);
    scene.background = 0.5;
    scene.noise_sigma = 3.0;
    scene.seed = 11;
    let img = scene.render();
    let n = img.pixels.len() as f64;
    let mean = img.pixels.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = img
        .pixels
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    // Rounding adds 1/12 grey level² of variance.
    let sigma = (var - 1.0 / 12.0).sqrt();
    assert!((sigma - 3.0).abs() < 0.03, "measured sigma {sigma}");
    assert!(
        (mean - scene.exposure.grey(0.5)).abs() < 0.05,
        "mean {mean}"
    );
}

#[test]
fn same_seed_same_image_other_seed_differs() {
    let mut scene = Scene::d435i_like(320, 240);
    scene.intrinsics = CameraIntrinsics::d435i_like(320, 240);
    scene.markers.push(SceneMarker::new(
        MarkerPattern::from_bits(4, (0..16).map(|i| i % 3 == 0).collect()).unwrap(),
        0.1,
        Pose::from_translation(Vector3::new(0.0, 0.0, 0.6)),
    ));
    scene.clutter.count = 20;
    scene.noise_sigma = 2.0;
    scene.blur_sigma_px = 0.7;
    scene.seed = 5;
    let a = scene.render();
    let b = scene.render();
    assert_eq!(a, b);
    let mut other = scene.clone();
    other.seed = 6;
    assert_ne!(a, other.render());
    let mut into = GrayImage::new(1, 1);
    scene.render_into(&mut into);
    assert_eq!(into, a);
}

#[test]
fn marker_behind_camera_or_seen_from_behind_renders_nothing() {
    let mut scene = Scene::d435i_like(320, 240);
    let empty = scene.render();
    scene.markers.push(SceneMarker::new(
        MarkerPattern::solid_black(6),
        0.3,
        Pose::from_translation(Vector3::new(0.0, 0.0, -1.0)),
    ));
    assert_eq!(scene.render(), empty);
    assert!(scene.marker_corners_px(0).is_none());
    // In front but turned away: the back of a Quad is not drawn.
    scene.markers[0].world_from_marker = Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        Vector3::new(0.0, 0.0, 1.0),
    );
    assert_eq!(scene.render(), empty);
    // Facing the camera it is drawn.
    scene.markers[0].world_from_marker = Pose::from_translation(Vector3::new(0.0, 0.0, 1.0));
    assert_ne!(scene.render(), empty);
}

#[test]
fn corners_follow_opencv_order_and_pattern_orientation() {
    let mut scene = Scene::d435i_like(640, 480);
    // Top-left cell white, everything else black: the white cell must be at the
    // top-left corner in the image for a facing marker.
    let mut bits = vec![false; 9];
    bits[0] = true;
    scene.markers.push(SceneMarker::new(
        MarkerPattern::from_bits(3, bits).unwrap(),
        0.15,
        Pose::from_translation(Vector3::new(0.0, 0.0, 1.0)),
    ));
    let c = scene.marker_corners_px(0).unwrap();
    assert!(c[0].x < c[1].x && c[0].y < c[3].y, "TL, TR, BR, BL: {c:?}");
    assert!((c[2] - c[0] - Vector2::new(c[1].x - c[0].x, c[3].y - c[0].y)).norm() < 1e-9);
    let img = scene.render();
    let at = |p: Vector2<f64>| img.get(p.x.round() as u32, p.y.round() as u32);
    let cell = (c[1].x - c[0].x) / 3.0;
    assert_eq!(at(c[0] + Vector2::new(cell / 2.0, cell / 2.0)), 230);
    assert_eq!(at(c[1] + Vector2::new(-cell / 2.0, cell / 2.0)), 20);
    assert_eq!(at(c[3] + Vector2::new(cell / 2.0, -cell / 2.0)), 20);
    let cm = scene.camera_from_marker(0);
    assert!((cm.translation - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
}

#[test]
fn occluder_covers_the_marker() {
    let mut scene = Scene::d435i_like(320, 240);
    scene.markers.push(SceneMarker::new(
        MarkerPattern::solid_black(6),
        0.2,
        Pose::from_translation(Vector3::new(0.0, 0.0, 0.8)),
    ));
    scene.occluders.push(Occluder {
        polygon: vec![
            Vector2::new(100.0, 50.0),
            Vector2::new(160.0, 50.0),
            Vector2::new(160.0, 200.0),
            Vector2::new(100.0, 200.0),
        ],
        level: 1.0,
    });
    let img = scene.render();
    assert_eq!(img.get(130, 120), 230);
    assert_eq!(img.get(180, 120), 20);
    // Half-covered pixel column at the occluder's edge x = 160.0.
    assert_eq!(img.get(160, 120), 125);
}

/// Projected area (px²) of a quad of Unity marker-frame points, no distortion.
fn projected_area(scene: &Scene, marker: usize, pts: [(f64, f64); 4]) -> f64 {
    let camera_from_marker = scene.camera_from_marker(marker);
    let px: Vec<Vector2<f64>> = pts
        .iter()
        .map(|&(x, y)| {
            scene
                .intrinsics
                .project_unity(&camera_from_marker.transform_point(&Vector3::new(x, y, 0.0)))
                .unwrap()
        })
        .collect();
    let mut a = 0.0;
    for i in 0..4 {
        let (p, q) = (px[i], px[(i + 1) % 4]);
        a += p.x * q.y - q.x * p.y;
    }
    0.5 * a.abs()
}

/// Σ over pixels of the black fraction, from the unquantised levels.
fn darkness(scene: &Scene) -> f64 {
    let (b, w) = (scene.exposure.grey(0.0), scene.exposure.grey(1.0));
    scene
        .render_levels()
        .iter()
        .map(|&v| (w - v as f64) / (w - b))
        .sum()
}

/// Analytic black area (px²) of marker `i`: the projected black cells, no distortion.
fn expected_black_area(scene: &Scene, i: usize) -> f64 {
    let m = &scene.markers[i];
    let n = m.pattern.cells;
    let cell = m.size_m / n as f64;
    let mut expected = 0.0;
    for row in 0..n {
        for col in 0..n {
            if !m.pattern.bits[row * n + col] {
                let x0 = -m.size_m / 2.0 + col as f64 * cell;
                let y0 = m.size_m / 2.0 - row as f64 * cell;
                expected += projected_area(
                    scene,
                    i,
                    [
                        (x0, y0),
                        (x0 + cell, y0),
                        (x0 + cell, y0 - cell),
                        (x0, y0 - cell),
                    ],
                );
            }
        }
    }
    expected
}

#[test]
fn black_area_equals_the_projected_cells() {
    let mut scene = Scene::d435i_like(640, 480);
    scene.background = 1.0;
    scene.blur_sigma_px = 1.1;
    let n = 6;
    let bits: Vec<bool> = (0..n * n).map(|i| (i * 5 + i / n) % 3 == 0).collect();
    scene.markers.push(SceneMarker::new(
        MarkerPattern::from_bits(n, bits).unwrap(),
        0.12,
        Pose::new(
            UnitQuaternion::from_euler_angles(0.5, -0.6, 0.3),
            Vector3::new(0.03, -0.02, 0.5),
        ),
    ));
    let expected = expected_black_area(&scene, 0);
    println!("black area: analytic {expected:.4} px²");
    assert!(expected > 1000.0);
    let measured = darkness(&scene);
    println!("blurred: measured {measured:.4} px²");
    // f32 blur sums round by ~1e-7 per pixel.
    assert!(
        (measured - expected).abs() < 1e-7 * 640.0 * 480.0,
        "{measured} vs {expected}"
    );
    scene.blur_sigma_px = 0.0;
    let measured = darkness(&scene);
    println!("sharp: measured {measured:.4} px²");
    assert!(
        (measured - expected).abs() < 2e-3,
        "{measured} vs {expected}"
    );
}

#[test]
fn tiny_marker_keeps_its_area() {
    let mut scene = Scene::d435i_like(640, 480);
    scene.background = 1.0;
    // 6×6 checkerboard about 3 px wide: cells of 0.5 px, so a cell can cross
    // a pixel between its corners.
    let bits: Vec<bool> = (0..36).map(|i| (i / 6 + i % 6) % 2 == 0).collect();
    scene.markers.push(SceneMarker::new(
        MarkerPattern::from_bits(6, bits).unwrap(),
        0.004,
        Pose::new(
            UnitQuaternion::from_euler_angles(0.3, 0.2, 0.4),
            Vector3::new(0.001, 0.002, 0.8),
        ),
    ));
    let expected = expected_black_area(&scene, 0);
    let measured = darkness(&scene);
    assert!(expected > 2.0 && expected < 8.0, "{expected}");
    assert!(
        (measured - expected).abs() < 1e-3,
        "{measured} vs {expected}"
    );
}

#[test]
fn nearer_marker_hides_the_farther_one() {
    let mut scene = Scene::d435i_like(640, 480);
    scene.background = 1.0;
    scene.markers.push(SceneMarker::new(
        MarkerPattern::solid_black(4),
        0.6,
        Pose::from_translation(Vector3::new(0.0, 0.0, 1.5)),
    ));
    // An all-white square with no quiet zone, nearer, slightly rotated.
    let mut front = SceneMarker::new(
        MarkerPattern::from_bits(3, vec![true; 9]).unwrap(),
        0.1,
        Pose::new(
            UnitQuaternion::from_euler_angles(0.2, 0.1, 0.3),
            Vector3::new(0.02, 0.01, 1.0),
        ),
    );
    front.quiet_zone_cells = 0.0;
    scene.markers.push(front);
    let hb = 0.3;
    let hf = 0.05;
    let square = |h: f64| [(-h, h), (h, h), (h, -h), (-h, -h)];
    let expected = projected_area(&scene, 0, square(hb)) - projected_area(&scene, 1, square(hf));
    let measured = darkness(&scene);
    assert!(
        (measured - expected).abs() < 1e-3 * expected,
        "{measured} vs {expected}"
    );
    let img = scene.render();
    let c = scene.marker_corners_px(1).unwrap();
    let mid = (c[0] + c[2]) / 2.0;
    assert_eq!(img.get(mid.x.round() as u32, mid.y.round() as u32), 230);
    assert_eq!(img.get(220, 240), 20);
    // Drawn in either order, the result is the same.
    scene.markers.swap(0, 1);
    assert_eq!(scene.render(), img);
}
