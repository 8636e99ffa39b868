use super::mapping::{image_to_marker, mapping_params, Frame};
use super::model::{
    axis, ceil, evaluate, evaluate_blur_from, floor, normal_equations, phi_cdf_pdf,
    phi_cdf_pdf_direct, white_mask, TABLE_MAX,
};
use super::*;
use crate::geometry::Pose;
use crate::synth::rig::look_at;
use crate::synth::{Occluder, Scene, SceneMarker};
use crate::vision::tests::{gamma_encoded, one_marker_scene};
use crate::vision::{marker_pattern, refine_corners_edge, Dictionary};
use nalgebra::SVector;
use nalgebra::{UnitQuaternion, Vector3};

#[test]
fn tabulated_normal_matches_the_direct_one() {
    for i in -7000..=7000 {
        let x = i as f64 * 0.000_77;
        let (c, p) = phi_cdf_pdf(x);
        let (cd, pd) = phi_cdf_pdf_direct(x);
        let tol = if x.abs() < TABLE_MAX { 3e-8 } else { 1.5e-6 };
        assert!(
            (c - cd).abs() < tol && (p - pd).abs() < tol,
            "x {x}: {c} {p} vs {cd} {pd}"
        );
    }
    assert_eq!(phi_cdf_pdf(f64::NAN), (0.0, 0.0));
    assert_eq!(phi_cdf_pdf(7.0), (1.0, 0.0));
}

#[test]
fn normal_distribution_is_accurate_and_consistent() {
    let (c0, p0) = phi_cdf_pdf(0.0);
    assert!((c0 - 0.5).abs() < 2e-7 && (p0 - 0.398_942_280_4).abs() < 1e-9);
    // Φ(1.96) = 0.975002105; Φ(−3) = 0.001349898.
    assert!((phi_cdf_pdf(1.96).0 - 0.975_002_105).abs() < 2e-7);
    assert!((phi_cdf_pdf(-3.0).0 - 0.001_349_898).abs() < 2e-7);
    let mut last = 0.0;
    for i in -60..=60 {
        let x = i as f64 * 0.1;
        let (c, p) = phi_cdf_pdf(x);
        assert!(c >= last, "Φ not monotonic at {x}");
        last = c;
        // φ is Φ's derivative.
        let d = (phi_cdf_pdf(x + 1e-4).0 - phi_cdf_pdf(x - 1e-4).0) / 2e-4;
        assert!((d - p).abs() < 2e-3, "x {x}: dΦ {d} vs φ {p}");
    }
}

#[test]
fn ceil_and_floor_match_the_standard_ones() {
    let big = 4_503_599_627_370_496.0;
    let mut xs = vec![
        0.0,
        -0.0,
        0.5,
        -0.5,
        1.0,
        -1.0,
        2.999_999_999,
        -2.000_000_001,
        big - 0.5,
        -(big - 0.5),
        big,
        -big,
        1e300,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    xs.extend((-4000..4000).map(|i| i as f64 * 0.013_7));
    for x in xs {
        // == treats −0 and +0 alike: the sign of a zero is all that may differ.
        assert!(ceil(x) == x.ceil(), "ceil({x}) = {}", ceil(x));
        assert!(floor(x) == x.floor(), "floor({x}) = {}", floor(x));
    }
    assert!(ceil(f64::NAN).is_nan() && floor(f64::NAN).is_nan());
}

#[test]
fn axis_bins_sit_where_the_grid_is() {
    // Bin 1 is the quiet zone [−1, 0], bin 2 the first cell [0, 1].
    let a = axis::<12>(0.5, 0.05);
    assert!((a.f[2] - 1.0).abs() < 1e-9, "{:?}", a.f);
    let b = axis::<12>(0.0, 0.1);
    assert!(
        (b.f[1] - 0.5).abs() < 1e-6 && (b.f[2] - 0.5).abs() < 1e-6,
        "{:?}",
        b.f
    );
    let c = axis::<12>(-3.0, 0.2);
    assert!((c.f[0] - 1.0).abs() < 1e-9, "outside left: {:?}", c.f);
    let d = axis::<12>(8.5, 0.1);
    assert!(
        (d.f[10] - 1.0).abs() < 1e-9,
        "quiet zone right of 8 cells: {:?}",
        d.f
    );
}

#[test]
fn jacobian_rows_match_finite_differences() {
    // One pixel at a time: then g = row·r and the row is g / r.
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let mask = white_mask::<12>(&pattern);
    let frame = Frame {
        centre: V2::new(100.0, 80.0),
        width: 24.0,
    };
    let corners = [(88.0, 68.0), (112.3, 68.4), (112.0, 92.1), (88.2, 91.7)]
        .map(|(x, y)| frame.to_local(V2::new(x, y)));
    let g = image_to_marker(&corners, 8.0).unwrap();
    let mut params = SVector::<f64, NP>::zeros();
    params
        .fixed_rows_mut::<8>(0)
        .copy_from_slice(&mapping_params(&g));
    params[SIGMA] = 0.9;
    // A non-linear response, so that its part of the rows is checked too.
    params[GAMMA] = 1.7;
    let levels = [30.0, 2.0, -1.0, 220.0, -3.0, 4.0, 20.0, 25.0, 15.0, 18.0];
    for (k, l) in levels.iter().enumerate() {
        params[BLACK + k] = *l;
    }
    let mut checked = 0;
    // Pixels on the border's edges, a bit edge and the quiet zone's outer edge.
    for &(x, y) in &[
        (88.3, 75.0),
        (100.2, 68.1),
        (97.0, 80.4),
        (86.1, 84.0),
        (104.9, 91.9),
    ] {
        let mut scratch = TemplateScratch::default();
        scratch.pixels.push(Px {
            p: frame.to_local(V2::new(x, y)),
            value: 300.0,
        });
        scratch.weights.push(1.0);
        evaluate::<12>(&mut scratch, &mask, &params, &frame, true).unwrap();
        let at = normal_equations(&scratch);
        let r = scratch.residuals[0];
        let mut numeric = [0.0; NP];
        for (q, d) in numeric.iter_mut().enumerate() {
            let h = if q < 8 { 1e-6 } else { 1e-5 };
            let mut up = params;
            up[q] += h;
            let mut down = params;
            down[q] -= h;
            let frozen = Some(&g);
            evaluate_blur_from::<12>(&mut scratch, &mask, &up, &frame, false, frozen).unwrap();
            let r_up = scratch.residuals[0];
            evaluate_blur_from::<12>(&mut scratch, &mask, &down, &frame, false, frozen).unwrap();
            let r_down = scratch.residuals[0];
            *d = -(r_up - r_down) / (2.0 * h);
        }
        // With the blur's shape frozen (what the Jacobian leaves out) the
        // geometric rows are the model's derivatives up to the ρ terms'
        // (small here: the marker is square to the image); the levels' exact.
        let scale = numeric[..8].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (q, &num) in numeric.iter().enumerate() {
            let analytic = at.g[q] / r;
            let tol = if q < 8 {
                0.02 * scale + 1e-6
            } else if q == SIGMA {
                // The ρ terms' dependence on σ is left out too.
                0.1 * num.abs() + 1e-3
            } else {
                1e-4 * (1.0 + num.abs())
            };
            assert!(
                (num - analytic).abs() <= tol,
                "pixel ({x}, {y}) parameter {q}: analytic {analytic} numeric {num}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * NP);
}

#[test]
fn axis_fractions_sum_to_one_and_match_their_derivatives() {
    for &(pos, sigma) in &[
        (-1.3, 0.4),
        (0.02, 0.3),
        (3.5, 0.8),
        (7.9, 0.05),
        (12.0, 0.5),
    ] {
        let a = axis::<12>(pos, sigma);
        let total: f64 = a.f.iter().sum();
        assert!(
            (total - 1.0).abs() < 1e-6,
            "pos {pos}: fractions sum to {total}"
        );
        let h = 1e-5;
        let (up, down) = (axis::<12>(pos + h, sigma), axis::<12>(pos - h, sigma));
        let (wide, narrow) = (axis::<12>(pos, sigma + h), axis::<12>(pos, sigma - h));
        for k in 0..12 {
            let d_pos = (up.f[k] - down.f[k]) / (2.0 * h);
            let d_sigma = (wide.f[k] - narrow.f[k]) / (2.0 * h);
            assert!((d_pos - a.d_pos[k]).abs() < 1e-3, "bin {k} at {pos}");
            assert!((d_sigma - a.d_sigma[k]).abs() < 1e-3, "bin {k} at {pos}");
        }
    }
}

/// An 8 cm tag36h11 marker at `distance_m` in front of a small camera
/// (cells of about 2.4 px at 2.5 m), turned by `yaw_deg`, rolled by
/// `roll_deg`, with black plastic touching its one-cell quiet zone.
fn small_marker(distance_m: f64, yaw_deg: f64, roll_deg: f64, seed: u64) -> Scene {
    let cam = CameraIntrinsics::ideal(200, 150, 600.0);
    let centre = Vector3::new(0.01, -0.02, distance_m);
    let facing = look_at(
        centre,
        centre * 2.0 - Vector3::new(yaw_deg.to_radians().sin(), 0.1, 0.0) * distance_m,
    );
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let mut marker = SceneMarker::new(pattern, 0.08, Pose::new(facing.rotation * roll, centre));
    marker.surround_cells = 2.0;
    marker.surround_level = 0.05;
    one_marker_scene(&cam, marker, 0.9, 2.0, seed)
}

/// The scene's one marker's corners (the renderer's, exact) and its image.
fn truth_and_image(scene: &Scene) -> ([V2; 4], GrayImage) {
    (scene.marker_corners_px(0).unwrap(), scene.render())
}

#[test]
fn model_fit_removes_the_edge_fits_repeated_error_on_small_markers() {
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let (mut edge_sq, mut model_sq, mut n) = (0.0, 0.0, 0);
    for (view, &(yaw, roll)) in [(-30.0, 10.0), (0.0, -35.0), (25.0, 60.0), (10.0, 170.0)]
        .iter()
        .enumerate()
    {
        let scene = small_marker(2.5, yaw, roll, view as u64);
        let (truth, image) = truth_and_image(&scene);
        // A seed as the detector's would be: the edge fit from corners ~0.5 px off.
        let rough = truth.map(|c| c + V2::new(0.4, -0.3));
        let edge = refine_corners_edge(&image, &rough, pattern.cells, None).unwrap();
        let model = refine_corners_model(&image, &edge, &pattern, None).unwrap();
        for k in 0..4 {
            edge_sq += (edge[k] - truth[k]).norm_squared();
            model_sq += (model[k] - truth[k]).norm_squared();
            n += 2;
        }
    }
    let (edge_rms, model_rms) = ((edge_sq / n as f64).sqrt(), (model_sq / n as f64).sqrt());
    // Measured: edge 0.08–0.12 px, model about 0.015 px (noise included).
    assert!(model_rms < 0.035, "model fit corner RMS {model_rms:.4} px");
    assert!(
        model_rms < 0.4 * edge_rms,
        "model {model_rms:.4} px against edge {edge_rms:.4} px"
    );
}

#[test]
fn model_fit_holds_for_markers_seen_at_a_grazing_angle() {
    // 15 cm at 1.2 m, 60° off its normal about its diagonal: the blur is
    // correlated in marker cells (ρ ≈ 0.6). Without the ρ terms the fit
    // repeated 0.1–0.2 px here (the review's numpy port of the model).
    let cam = CameraIntrinsics::ideal(260, 200, 600.0);
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let (mut sq, mut n) = (0.0, 0);
    for (i, roll) in [45.0f64, 135.0, -45.0].iter().enumerate() {
        let centre = Vector3::new(0.0, 0.0, 1.2);
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 60f64.to_radians());
        let spin = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll.to_radians());
        let marker = SceneMarker::new(pattern.clone(), 0.15, Pose::new(tilt * spin, centre));
        let scene = one_marker_scene(&cam, marker, 0.9, 1.0, i as u64);
        let (truth, image) = truth_and_image(&scene);
        let edge =
            refine_corners_edge(&image, &truth.map(|c| c + V2::new(0.2, 0.2)), 8, None).unwrap();
        let model = refine_corners_model(&image, &edge, &pattern, None).unwrap();
        for k in 0..4 {
            sq += (model[k] - truth[k]).norm_squared();
            n += 2;
        }
    }
    let rms = (sq / n as f64).sqrt();
    assert!(
        rms < 0.02,
        "model fit corner RMS {rms:.4} px at 60° about the diagonal"
    );
}

#[test]
fn model_fit_never_returns_far_corners() {
    // Seeds up to most of a cell off: the fit either finds the marker
    // again (within 0.05 px) or says it did not settle — never a
    // corner somewhere between.
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let scene = small_marker(2.5, 15.0, 20.0, 9);
    let (truth, image) = truth_and_image(&scene);
    let (mut found, mut refused) = (0, 0);
    for (i, shift) in [0.2, 0.5, 0.9, 1.3, 1.8].iter().enumerate() {
        let angle = i as f64 * 1.3;
        let offset = V2::new(angle.cos(), angle.sin()) * *shift;
        let seed = truth.map(|c| c + offset);
        match refine_corners_model(&image, &seed, &pattern, None) {
            Ok(c) => {
                found += 1;
                for k in 0..4 {
                    let e = (c[k] - truth[k]).norm();
                    assert!(e < 0.05, "seed {shift} px off: corner {k} off by {e:.3} px");
                }
            }
            Err(e) => {
                refused += 1;
                assert!(matches!(e, VisionError::Degenerate(_)), "{e:?}");
            }
        }
    }
    assert!(found >= 2, "found {found}, refused {refused}");
}

#[test]
fn model_fit_rejects_what_it_cannot_model() {
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let scene = small_marker(2.5, 0.0, 0.0, 1);
    let (truth, image) = truth_and_image(&scene);
    // A quiet zone outside the image.
    let off = truth.map(|c| c - V2::new(truth[0].x - 1.0, 0.0));
    let e = refine_corners_model(&image, &off, &pattern, None).unwrap_err();
    assert!(e.to_string().contains("leaves the image"), "{e}");
    // A grid size without a model.
    let wrong = MarkerPattern::solid_black(4);
    let e = refine_corners_model(&image, &truth, &wrong, None).unwrap_err();
    assert!(e.to_string().contains("6 to 11 cells"), "{e}");
    // An empty image region (no marker): no contrast or no convergence.
    let blank = GrayImage {
        width: 200,
        height: 150,
        pixels: vec![128; 200 * 150],
    };
    assert!(refine_corners_model(&blank, &truth, &pattern, None).is_err());
}

#[test]
fn model_fit_follows_a_camera_with_a_gamma_response() {
    // A gamma-encoded image moves every edge of the pattern towards its dark
    // side; the fit's response exponent takes it up (measured: γ 2.1–2.3,
    // corners as on the linear image).
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    for gamma in [1.0, 2.2] {
        let (mut out, mut sq, mut n) = (0.0, 0.0, 0);
        for (view, &(yaw, roll)) in [(-30.0, 10.0), (0.0, -35.0), (25.0, 60.0)]
            .iter()
            .enumerate()
        {
            let scene = small_marker(2.0, yaw, roll, view as u64);
            let (truth, linear) = truth_and_image(&scene);
            let image = gamma_encoded(&linear, gamma);
            let seed = truth.map(|c| c + V2::new(0.2, -0.2));
            let fit = refine_corners_template(
                &mut TemplateScratch::default(),
                &image,
                &seed,
                &pattern,
                None,
                None,
            )
            .unwrap();
            println!("γ {gamma}, view {view}: fitted {:.3}", fit.response_gamma);
            assert!(
                (fit.response_gamma - gamma).abs() < 0.25 * gamma,
                "fitted γ {:.3} for {gamma}",
                fit.response_gamma
            );
            let centre = truth.iter().sum::<V2>() / 4.0;
            for (c, t) in fit.corners_px.iter().zip(&truth) {
                let e = c - t;
                out += e.dot(&(t - centre).normalize());
                sq += e.norm_squared();
                n += 1;
            }
        }
        let (out, rms) = (out / n as f64, (sq / n as f64).sqrt());
        println!("γ {gamma}: bias {out:+.4} px, RMS {rms:.4} px");
        assert!(
            out.abs() < 0.02,
            "γ {gamma}: bias {out:.4} px along the diagonal"
        );
        assert!(rms < 0.04, "γ {gamma}: corner RMS {rms:.4} px");
    }
}

/// A 15 cm marker at 2 m seen by a 1280×720-like camera (cells of about
/// 8 px), and where it is: its corners (exact) and the outward step of one
/// cell beyond its right side, in pixels.
fn table_like_marker(seed: u64) -> (Scene, [V2; 4], V2) {
    let cam = CameraIntrinsics::ideal(320, 240, 900.0);
    let centre = Vector3::new(0.005, -0.01, 2.0);
    let facing = look_at(centre, centre * 2.0 - Vector3::new(0.2, 0.3, 0.0) * 2.0);
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let marker = SceneMarker::new(pattern, 0.15, facing);
    let scene = one_marker_scene(&cam, marker, 0.8, 2.0, seed);
    let truth = scene.marker_corners_px(0).unwrap();
    let out = ((truth[1] - truth[0]) + (truth[2] - truth[3])) / 16.0;
    (scene, truth, out)
}

/// The model fit of `scene`'s rendered marker from `seed_px` (no lens), fresh buffers.
fn fit_scene(
    scene: &Scene,
    seed_px: &[V2; 4],
    pattern: &MarkerPattern,
    warm: Option<&WarmStart>,
) -> TemplateFit {
    refine_corners_template(
        &mut TemplateScratch::default(),
        &scene.render(),
        seed_px,
        pattern,
        None,
        warm,
    )
    .unwrap()
}

#[test]
fn model_fit_leaves_out_the_blur_of_clutter_touching_the_quiet_zone() {
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let (mut clean_sq, mut cluttered_sq, mut n) = (0.0, 0.0, 0);
    for seed in 0..4 {
        let (mut scene, truth, out) = table_like_marker(seed);
        let seed_px = truth.map(|c| c + V2::new(0.05, -0.04));
        let clean = fit_scene(&scene, &seed_px, &pattern, None);
        assert_eq!(
            clean.sides_inset, 0,
            "seed {seed}: a clean surround was left out"
        );
        // A dark object beyond the right side's quiet zone, along half of it:
        // the surround there is not one level.
        let (top, bottom) = (truth[1] + out, truth[2] + out);
        let mid = (top + bottom) / 2.0;
        scene.occluders.push(Occluder {
            polygon: vec![mid, bottom, bottom + out * 4.0, mid + out * 4.0],
            level: 0.1,
        });
        let cluttered = fit_scene(&scene, &seed_px, &pattern, None);
        assert_eq!(
            cluttered.sides_inset, 1,
            "seed {seed}: the clutter was not seen"
        );
        for (k, t) in truth.iter().enumerate() {
            clean_sq += (clean.corners_px[k] - t).norm_squared();
            cluttered_sq += (cluttered.corners_px[k] - t).norm_squared();
            n += 2;
        }
    }
    let (clean_rms, cluttered_rms) = (
        (clean_sq / n as f64).sqrt(),
        (cluttered_sq / n as f64).sqrt(),
    );
    // Measured: clean 0.0049 px; cluttered 0.0052 px, and 0.0129 px when the
    // outer band is fitted as one level.
    assert!(clean_rms < 0.008, "clean corner RMS {clean_rms:.4} px");
    assert!(
        cluttered_rms < 0.008,
        "corner RMS {cluttered_rms:.4} px with clutter touching the quiet zone (clean: {clean_rms:.4} px)"
    );
}

#[test]
fn a_warm_start_from_the_last_frame_reaches_the_cold_fit_in_fewer_iterations() {
    let pattern = marker_pattern(Dictionary::AprilTag36h11, 1).unwrap();
    let fit = |scene: &Scene, seed_px: &[V2; 4], warm: Option<&WarmStart>| {
        fit_scene(scene, seed_px, &pattern, warm)
    };
    let (mut warm_iterations, mut cold_iterations) = (0, 0);
    for seed in 0..4 {
        let (mut scene, truth, _) = table_like_marker(seed);
        let seed_px = truth.map(|c| c + V2::new(0.25, -0.2));
        let last = fit(&scene, &seed_px, None);
        // The next frame: new noise, the seed a little off the last one.
        scene.seed += 100;
        let next_seed = seed_px.map(|c| c + V2::new(-0.02, 0.03));
        let cold = fit(&scene, &next_seed, None);
        let warm = fit(&scene, &next_seed, Some(&last.warm));
        assert!(warm.warm_started && !cold.warm_started);
        for k in 0..4 {
            let d = (warm.corners_px[k] - cold.corners_px[k]).norm();
            assert!(
                d < 2e-3,
                "seed {seed}, corner {k}: warm and cold fits {d:.5} px apart"
            );
        }
        warm_iterations += warm.iterations;
        cold_iterations += cold.iterations;
    }
    // Measured: 14 against 20 (the cold fits also solve the levels first;
    // the lab's 1280×720 frames: 19.0 against 32.4 ms, docs/performance.md).
    assert!(
        warm_iterations < cold_iterations,
        "warm starts took {warm_iterations} iterations, cold ones {cold_iterations}"
    );
}
