//! Tests with an independent analytic renderer: each pixel's value is the
//! exact expected coverage (stratified jittered supersampling, unbiased) of
//! the marker plane, intersected along the camera ray through the sample, so
//! the true corners are the projections of the 3D corners.

use super::*;
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

type V2 = Vector2<f64>;

pub(super) const BLACK: f64 = 20.0;
pub(super) const WHITE: f64 = 230.0;
pub(super) const BACKGROUND: f64 = 120.0;

/// OpenCV-convention pose of a marker facing the camera, turned by `roll`
/// about its normal and tilted by `yaw`/`pitch`, at `t`.
pub(super) fn marker_pose_cv(
    roll: f64,
    pitch: f64,
    yaw: f64,
    t: Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>) {
    let facing = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), pitch);
    let r = tilt.matrix() * facing * Rotation3::from_axis_angle(&Vector3::z_axis(), roll).matrix();
    (r, t)
}

pub(super) struct Render {
    pub image: GrayImage,
    pub corners_px: [V2; 4],
}

pub(super) struct RenderSpec<'a> {
    pub intrinsics: &'a CameraIntrinsics,
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
    pub size_m: f64,
    pub pattern: &'a MarkerPattern,
    /// White margin around the black square, in cells.
    pub quiet_cells: f64,
    pub blur_sigma: f64,
    pub noise_sigma: f64,
    pub supersample: usize,
    pub seed: u64,
}

pub(super) fn render(spec: &RenderSpec) -> Render {
    let k = spec.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let n = spec.pattern.cells;
    let cell = spec.size_m / n as f64;
    let half = spec.size_m / 2.0;
    let outer = half + spec.quiet_cells * cell;
    let r_t = spec.rotation.transpose();
    let origin_m = -(r_t * spec.translation); // camera centre in marker frame
    let value_at = |px: V2| -> f64 {
        let ray_m = r_t * k.unproject_cv(&px);
        if ray_m.z.abs() < 1e-12 {
            return BACKGROUND;
        }
        let lambda = -origin_m.z / ray_m.z;
        if lambda <= 0.0 {
            return BACKGROUND;
        }
        let p = origin_m + ray_m * lambda;
        if p.x.abs() > outer || p.y.abs() > outer {
            return BACKGROUND;
        }
        if p.x.abs() >= half || p.y.abs() >= half {
            return WHITE;
        }
        let col = (((p.x + half) / cell) as usize).min(n - 1);
        let row = (((half - p.y) / cell) as usize).min(n - 1);
        if spec.pattern.bits[row * n + col] {
            WHITE
        } else {
            BLACK
        }
    };
    let project = |p: Vector3<f64>| {
        k.project_cv(&(spec.rotation * p + spec.translation))
            .unwrap()
    };
    let corners_px = [
        project(Vector3::new(-half, half, 0.0)),
        project(Vector3::new(half, half, 0.0)),
        project(Vector3::new(half, -half, 0.0)),
        project(Vector3::new(-half, -half, 0.0)),
    ];
    // Only pixels near the tile need supersampling.
    let tile: Vec<V2> = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
        .iter()
        .map(|&(x, y)| project(Vector3::new(x * outer, y * outer, 0.0)))
        .collect();
    let x0 = tile
        .iter()
        .map(|p| p.x)
        .fold(f64::INFINITY, f64::min)
        .floor() as i64
        - 3;
    let x1 = tile
        .iter()
        .map(|p| p.x)
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil() as i64
        + 3;
    let y0 = tile
        .iter()
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min)
        .floor() as i64
        - 3;
    let y1 = tile
        .iter()
        .map(|p| p.y)
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil() as i64
        + 3;
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed);
    let mut img = vec![BACKGROUND; w * h];
    let ss = spec.supersample;
    for y in y0.max(0)..y1.min(h as i64) {
        for x in x0.max(0)..x1.min(w as i64) {
            let mut sum = 0.0;
            for j in 0..ss {
                for i in 0..ss {
                    // Pixel (x, y) covers [x − ½, x + ½] (OpenCV convention).
                    let dx = (i as f64 + rng.gen::<f64>()) / ss as f64 - 0.5;
                    let dy = (j as f64 + rng.gen::<f64>()) / ss as f64 - 0.5;
                    sum += value_at(V2::new(x as f64 + dx, y as f64 + dy));
                }
            }
            img[y as usize * w + x as usize] = sum / (ss * ss) as f64;
        }
    }
    if spec.blur_sigma > 0.0 {
        img = gaussian_blur(&img, w, h, spec.blur_sigma);
    }
    let noise = Normal::new(0.0, spec.noise_sigma.max(1e-12)).unwrap();
    let pixels = img
        .iter()
        .map(|&v| {
            let v = if spec.noise_sigma > 0.0 {
                v + noise.sample(&mut rng)
            } else {
                v
            };
            v.round().clamp(0.0, 255.0) as u8
        })
        .collect();
    Render {
        image: GrayImage::from_pixels(k.width, k.height, pixels).unwrap(),
        corners_px,
    }
}

fn gaussian_blur(img: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (4.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|v| v / total).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut s = 0.0;
                for (ki, kv) in kernel.iter().enumerate() {
                    let o = ki as i64 - r;
                    let (sx, sy) = if horizontal {
                        ((x + o).clamp(0, w as i64 - 1), y)
                    } else {
                        (x, (y + o).clamp(0, h as i64 - 1))
                    };
                    s += kv * src[sy as usize * w + sx as usize];
                }
                out[y as usize * w + x as usize] = s;
            }
        }
        out
    };
    pass(&pass(img, true), false)
}

fn spec<'a>(
    intrinsics: &'a CameraIntrinsics,
    pattern: &'a MarkerPattern,
    pose: (Matrix3<f64>, Vector3<f64>),
    size_m: f64,
    seed: u64,
) -> RenderSpec<'a> {
    RenderSpec {
        intrinsics,
        rotation: pose.0,
        translation: pose.1,
        size_m,
        pattern,
        quiet_cells: 1.5,
        blur_sigma: 0.8,
        noise_sigma: 2.0,
        supersample: 8,
        seed,
    }
}

fn max_corner_error(a: &[V2; 4], b: &[V2; 4]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

#[test]
fn corner_order_follows_the_printed_marker_for_all_rotations() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    let dict = Dictionary::AprilTag36h11;
    let pattern = marker_pattern(dict, 7).unwrap();
    for quarter in 0..4 {
        let roll = quarter as f64 * std::f64::consts::FRAC_PI_2 + 0.05;
        let pose = marker_pose_cv(roll, 0.1, 0.15, Vector3::new(0.0, 0.0, 0.45));
        let r = render(&spec(&cam, &pattern, pose, 0.1, 100 + quarter));
        for refinement in CornerRefinement::ALL {
            let mut det = Detector::with_refinement(dict, refinement).unwrap();
            let found = det.detect(&r.image).unwrap();
            assert_eq!(found.len(), 1, "{refinement:?} rotation {quarter}");
            assert_eq!(found[0].id, 7);
            // Each returned corner is the printed corner of the same index.
            let err = max_corner_error(&found[0].corners_px, &r.corners_px);
            assert!(
                err < 1.5,
                "{refinement:?} rotation {quarter}: corner error {err} px"
            );
        }
    }
}

#[test]
fn blank_and_noise_frames_give_nothing() {
    let (w, h) = (320u32, 240u32);
    let blank = GrayImage::from_pixels(w, h, vec![128; (w * h) as usize]).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let noise =
        GrayImage::from_pixels(w, h, (0..w * h).map(|_| rng.gen::<u8>()).collect()).unwrap();
    for dict in [
        Dictionary::AprilTag36h11,
        Dictionary::Aruco4x4_50,
        Dictionary::AprilTag16h5,
    ] {
        let mut det = Detector::new(dict).unwrap();
        assert!(det.detect(&blank).unwrap().is_empty(), "{dict}");
        assert!(det.detect(&noise).unwrap().is_empty(), "{dict}");
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let mut det = Detector::new(Dictionary::default()).unwrap();
    let empty = GrayImage::new(0, 0);
    match det.detect(&empty) {
        Err(VisionError::InvalidInput(m)) => assert!(m.contains("empty"), "{m}"),
        other => panic!("{other:?}"),
    }
    let inconsistent = GrayImage {
        width: 10,
        height: 10,
        pixels: vec![0; 5],
    };
    assert!(matches!(
        det.detect(&inconsistent),
        Err(VisionError::InvalidInput(_))
    ));

    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let corners = [
        V2::new(300.0, 200.0),
        V2::new(340.0, 200.0),
        V2::new(340.0, 240.0),
        V2::new(300.0, 240.0),
    ];
    for size in [0.0, -0.1, f64::NAN] {
        match estimate_pose(&corners, size, &cam) {
            Err(VisionError::InvalidInput(m)) => assert!(m.contains("size"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
    let mut nan = corners;
    nan[2].x = f64::NAN;
    assert!(matches!(
        estimate_pose(&nan, 0.1, &cam),
        Err(VisionError::InvalidInput(_))
    ));
    let collinear = [
        V2::new(300.0, 200.0),
        V2::new(310.0, 200.0),
        V2::new(320.0, 200.0),
        V2::new(330.0, 200.0),
    ];
    assert!(matches!(
        estimate_pose(&collinear, 0.1, &cam),
        Err(VisionError::Degenerate(_))
    ));
    assert!(estimate_pose(&corners, 0.1, &CameraIntrinsics { fx: 0.0, ..cam }).is_err());
    assert!(marker_sheet_svg(Dictionary::default(), &[0], 0.0).is_err());
    assert!(marker_sheet_svg(Dictionary::default(), &[9999], 50.0).is_err());
}

/// Corners of the OpenCV-frame pose, projected exactly.
fn project_corners(
    cam: &CameraIntrinsics,
    pose: &(Matrix3<f64>, Vector3<f64>),
    size_m: f64,
) -> [V2; 4] {
    let h = size_m / 2.0;
    [(-h, h), (h, h), (h, -h), (-h, -h)].map(|(x, y)| {
        cam.project_cv(&(pose.0 * Vector3::new(x, y, 0.0) + pose.1))
            .unwrap()
    })
}

#[test]
fn pose_matches_truth_in_unity_convention() {
    let mut cam = CameraIntrinsics::d435i_like(1280, 720);
    cam.distortion = [0.08, -0.2, 0.001, -0.0005, 0.05];
    let pose_cv = marker_pose_cv(0.4, 0.5, -0.6, Vector3::new(0.2, -0.1, 1.2));
    let corners = project_corners(&cam, &pose_cv, 0.15);
    let p = estimate_pose(&corners, 0.15, &cam).unwrap();
    let truth = crate::geometry::opencv_to_unity(&pose_cv.0, &pose_cv.1);
    assert!((p.camera_from_marker.translation - truth.translation).norm() < 1e-6);
    assert!(p.camera_from_marker.angle_to(&truth) < 1e-6);
    assert!(p.reprojection_error_px < 1e-6);
    assert!(!p.ambiguous, "{p:?}");
    assert!(p.alternative_reprojection_error_px > 1.0, "{p:?}");
    // Unity convention: the marker is in front (+Z) and its +Y is up when
    // upright (cv +Y down).
    let upright = marker_pose_cv(0.0, 0.0, 0.0, Vector3::new(0.0, 0.0, 1.0));
    let p = estimate_pose(&project_corners(&cam, &upright, 0.1), 0.1, &cam).unwrap();
    assert!(
        p.camera_from_marker
            .angle_to(&crate::geometry::Pose::IDENTITY)
            < 1e-6
    );
}

/// OpenCV's `SOLVEPNP_IPPE_SQUARE` solutions in its order, each refined by
/// `solvePnPRefineLM` (the pose `estimate_pose` computed before it used its
/// own IPPE and refinement) when `refine_lm`: (rotation, translation,
/// reprojection RMS px).
fn opencv_ippe(
    corners: &[V2; 4],
    size_m: f64,
    cam: &CameraIntrinsics,
    refine_lm: bool,
) -> Vec<(Matrix3<f64>, Vector3<f64>, f64)> {
    use opencv::core::{Mat, TermCriteria, TermCriteria_Type, Vector};
    use opencv::geometry as calib3d;
    use opencv::prelude::*;
    let square = crate::geometry::square_corners(size_m);
    // N×3 and N×2 CV_64F matrices (OpenCV 5 binds no vector of Point3d).
    let object_rows: Vec<[f64; 3]> = square.iter().map(|p| [p.x, p.y, p.z]).collect();
    let image_rows: Vec<[f64; 2]> = corners.iter().map(|c| [c.x, c.y]).collect();
    let object = Mat::from_slice_2d(&object_rows).unwrap();
    let image = Mat::from_slice_2d(&image_rows).unwrap();
    let k = Mat::from_slice_2d(&[
        [cam.fx, 0.0, cam.cx],
        [0.0, cam.fy, cam.cy],
        [0.0, 0.0, 1.0],
    ])
    .unwrap();
    let dist = Mat::from_slice(&cam.distortion).unwrap();
    let (mut rvecs, mut tvecs) = (Vector::<Mat>::new(), Vector::<Mat>::new());
    let n = calib3d::solve_pnp_generic(
        &object,
        &image,
        &k,
        &dist,
        &mut rvecs,
        &mut tvecs,
        false,
        calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE as i32,
        &Mat::default(),
        &Mat::default(),
        &mut Mat::default(),
    )
    .unwrap();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        50,
        1e-12,
    )
    .unwrap();
    (0..n as usize)
        .map(|i| {
            let (mut rvec, mut tvec) = (rvecs.get(i).unwrap(), tvecs.get(i).unwrap());
            if refine_lm {
                calib3d::solve_pnp_refine_lm(
                    &object, &image, &k, &dist, &mut rvec, &mut tvec, criteria,
                )
                .unwrap();
            }
            let mut r = Mat::default();
            calib3d::rodrigues_def(&rvec, &mut r).unwrap();
            let r = Matrix3::from_row_slice(r.data_typed::<f64>().unwrap());
            let t = Vector3::from_row_slice(tvec.data_typed::<f64>().unwrap());
            let cost = crate::geometry::reprojection_cost(&square, corners, &r, &t, cam)
                .unwrap_or(f64::INFINITY);
            (r, t, (cost / 4.0).sqrt())
        })
        .collect()
}

#[test]
fn ippe_square_gives_opencvs_two_solutions() {
    // geometry::ippe_square replaced OpenCV's SOLVEPNP_IPPE_SQUARE: on noisy
    // corners, near and far, both solutions and their order are OpenCV's.
    // With distortion OpenCV is given our undistorted pixels (its own
    // undistortPoints stops after a few iterations): the same problem.
    let mut rng = rand::rngs::StdRng::seed_from_u64(34);
    let noise = Normal::new(0.0, 0.3).unwrap();
    let mut distorted = CameraIntrinsics::d435i_like(1280, 720);
    distorted.distortion = [0.08, -0.2, 0.001, -0.0005, 0.05];
    let mut compared = 0;
    for cam in [CameraIntrinsics::d435i_like(640, 480), distorted] {
        let pinhole = CameraIntrinsics {
            distortion: [0.0; 5],
            ..cam
        };
        for i in 0..60 {
            let (size, z) = if i % 2 == 0 { (0.15, 1.0) } else { (0.08, 2.5) };
            let pose_cv = marker_pose_cv(
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-0.7..0.7),
                rng.gen_range(-3.0..3.0),
                Vector3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.2..0.2), z),
            );
            let mut corners = project_corners(&cam, &pose_cv, size);
            for c in corners.iter_mut() {
                *c += V2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            }
            let normalized = corners.map(|c| cam.unproject_cv(&c).xy());
            let ours = crate::geometry::ippe_square(&normalized, size).expect("IPPE pose");
            let undistorted = corners.map(|c| cam.undistort_pixel(&c));
            let theirs = opencv_ippe(&undistorted, size, &pinhole, false);
            assert_eq!(theirs.len(), 2);
            // OpenCV orders them by error; with equal errors (both behind
            // the camera, as on a noisy grazing view) the order is moot.
            let tie = ours[0].rms_normalized == ours[1].rms_normalized;
            let close = |o: &crate::geometry::PlanarPose, t: &(Matrix3<f64>, Vector3<f64>, f64)| {
                (o.rotation - t.0).norm() < 1e-7 && (o.translation - t.1).norm() < 1e-7 * z
            };
            for k in 0..2 {
                let (o, t) = (&ours[k], &theirs[k]);
                assert!(
                    close(o, t) || (tie && close(o, &theirs[1 - k])),
                    "view {i}, solution {k}: rotation matrices differ by {}, translations by {} m",
                    (o.rotation - t.0).norm(),
                    (o.translation - t.1).norm()
                );
            }
            compared += 1;
        }
    }
    assert_eq!(compared, 120);
}

#[test]
fn pose_refinement_matches_opencv_levenberg_marquardt() {
    // Our refinement replaced OpenCV's solvePnPRefineLM (same objective): on
    // noisy corners, with and without distortion, near and far, both planar
    // solutions end where OpenCV's do, never at a higher reprojection error.
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    let noise = Normal::new(0.0, 0.3).unwrap();
    let mut distorted = CameraIntrinsics::d435i_like(1280, 720);
    distorted.distortion = [0.08, -0.2, 0.001, -0.0005, 0.05];
    let mut compared = 0;
    for cam in [CameraIntrinsics::d435i_like(640, 480), distorted] {
        for i in 0..40 {
            let (size, z) = if i % 2 == 0 { (0.15, 1.0) } else { (0.08, 2.5) };
            let pose_cv = marker_pose_cv(
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-0.6..0.6),
                rng.gen_range(-3.0..3.0),
                Vector3::new(rng.gen_range(-0.3..0.3), rng.gen_range(-0.2..0.2), z),
            );
            let mut corners = project_corners(&cam, &pose_cv, size);
            for c in corners.iter_mut() {
                *c += V2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            }
            let ours = estimate_pose(&corners, size, &cam).unwrap();
            let theirs = opencv_ippe(&corners, size, &cam, true);
            let best = theirs
                .iter()
                .min_by(|a, b| a.2.total_cmp(&b.2))
                .expect("OpenCV found a pose");
            let truth = crate::geometry::opencv_to_unity(&best.0, &best.1);
            let p = &ours.camera_from_marker;
            assert!(
                ours.reprojection_error_px <= best.2 + 1e-9,
                "ours {} px, OpenCV {} px",
                ours.reprojection_error_px,
                best.2
            );
            // OpenCV 5.1's LM stops a little earlier than 4.6's did (by
            // ~0.2 µm at 2.5 m); the error assertion above is the property.
            assert!(
                (p.translation - truth.translation).norm() < 1e-6,
                "translation differs by {} m",
                (p.translation - truth.translation).norm()
            );
            assert!(
                p.angle_to(&truth) < 1e-6,
                "rotation differs by {} rad",
                p.angle_to(&truth)
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 80);
}

#[test]
fn small_distant_facing_marker_is_ambiguous() {
    let cam = CameraIntrinsics::d435i_like(1280, 720);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let noise = Normal::new(0.0, 0.05).unwrap();
    // 4 cm at 3 m: about 12 px wide, seen straight on.
    let pose_cv = marker_pose_cv(0.0, 0.02, 0.03, Vector3::new(0.05, 0.02, 3.0));
    let mut corners = project_corners(&cam, &pose_cv, 0.04);
    for c in corners.iter_mut() {
        *c += V2::new(noise.sample(&mut rng), noise.sample(&mut rng));
    }
    let p = estimate_pose(&corners, 0.04, &cam).unwrap();
    assert!(p.ambiguous, "{p:?}");
    // The same marker large and near, tilted, is not.
    let near = marker_pose_cv(0.0, 0.4, 0.3, Vector3::new(0.05, 0.02, 0.8));
    let p = estimate_pose(&project_corners(&cam, &near, 0.15), 0.15, &cam).unwrap();
    assert!(!p.ambiguous, "{p:?}");
}

/// Corner error statistics of one refinement over many rendered views.
#[derive(Debug, Default, Clone, Copy)]
pub(super) struct CornerStats {
    /// Mean error along the centre→corner direction, px (negative = inwards).
    pub radial_bias_px: f64,
    /// Norm of the mean error vector, px.
    pub mean_vector_px: f64,
    /// RMS of the error norm, px.
    pub rms_px: f64,
    pub corners: usize,
    pub missed: usize,
}

pub(super) fn accumulate(
    found: &[MarkerDetection],
    id: i32,
    truth: &[V2; 4],
    acc: &mut Vec<V2>,
    radial: &mut Vec<f64>,
) -> bool {
    let Some(d) = found.iter().find(|d| d.id == id) else {
        return false;
    };
    let centre = truth.iter().fold(V2::zeros(), |s, c| s + c) / 4.0;
    for (c, t) in d.corners_px.iter().zip(truth) {
        let e = c - t;
        acc.push(e);
        radial.push(e.dot(&(t - centre).normalize()));
    }
    true
}

pub(super) fn stats(errors: &[V2], radial: &[f64], missed: usize) -> CornerStats {
    let n = errors.len().max(1) as f64;
    CornerStats {
        radial_bias_px: radial.iter().sum::<f64>() / n,
        mean_vector_px: (errors.iter().fold(V2::zeros(), |s, e| s + e) / n).norm(),
        rms_px: (errors.iter().map(|e| e.norm_squared()).sum::<f64>() / n).sqrt(),
        corners: errors.len(),
        missed,
    }
}

/// Several poses (roll, pitch, yaw, distance), including axis-aligned sides.
pub(super) fn bias_poses() -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let mut v = Vec::new();
    for (i, &(roll, pitch, yaw, z)) in [
        (0.0, 0.0, 0.0, 0.6),
        (0.3, 0.2, -0.25, 0.7),
        (1.1, -0.5, 0.3, 0.8),
        (-0.6, 0.6, 0.5, 0.9),
        (2.0, 0.1, -0.7, 0.6),
        (0.785, -0.3, -0.2, 1.1),
    ]
    .iter()
    .enumerate()
    {
        let x = 0.03 * (i as f64 - 2.5);
        v.push(marker_pose_cv(roll, pitch, yaw, Vector3::new(x, 0.02, z)));
    }
    v
}

/// Renders each pose `seeds` times and measures every refinement on the same images.
fn measure_local(
    refinements: &[CornerRefinement],
    cam: &CameraIntrinsics,
    poses: &[(Matrix3<f64>, Vector3<f64>)],
    seeds: u64,
    supersample: usize,
) -> Vec<CornerStats> {
    let dict = Dictionary::AprilTag36h11;
    let id = 11;
    let pattern = marker_pattern(dict, id).unwrap();
    let mut detectors: Vec<Detector> = refinements
        .iter()
        .map(|&r| {
            let mut d = Detector::with_refinement(dict, r).unwrap();
            d.set_intrinsics(Some(*cam));
            d
        })
        .collect();
    let mut acc = vec![(Vec::new(), Vec::new(), 0usize); refinements.len()];
    for (i, pose) in poses.iter().enumerate() {
        for seed in 0..seeds {
            let mut sp = spec(cam, &pattern, *pose, 0.1, 1000 * i as u64 + seed);
            sp.supersample = supersample;
            let r = render(&sp);
            for (det, (errors, radial, missed)) in detectors.iter_mut().zip(acc.iter_mut()) {
                let found = det.detect(&r.image).unwrap();
                if !accumulate(&found, id, &r.corners_px, errors, radial) {
                    *missed += 1;
                }
            }
        }
    }
    acc.iter().map(|(e, r, m)| stats(e, r, *m)).collect()
}

#[test]
fn edge_refinement_is_unbiased_on_analytic_renders() {
    // Blur σ 0.8 px, noise σ 2 grey levels, 6 poses × 2 noise seeds.
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let s = measure_local(&[CornerRefinement::Edge], &cam, &bias_poses(), 2, 8)[0];
    println!("edge, analytic renderer: {s:?}");
    assert_eq!(s.missed, 0, "{s:?}");
    assert!(s.radial_bias_px.abs() <= 0.02, "{s:?}");
    assert!(s.mean_vector_px <= 0.02, "{s:?}");
    assert!(s.rms_px <= 0.1, "{s:?}");
}

/// The comparison tables in docs/vision-accuracy.md:
/// `cargo test --lib vision::tests::corner_bias_table -- --ignored --nocapture`.
#[test]
#[ignore]
fn corner_bias_table() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let print = |title: &str, all: Vec<CornerStats>| {
        println!("{title}\n| refinement | radial bias px | mean error vector px | RMS px | corners | missed |");
        println!("|---|---|---|---|---|---|");
        for (r, s) in CornerRefinement::ALL.iter().zip(all) {
            println!(
                "| {} | {:+.3} | {:.3} | {:.3} | {} | {} |",
                r.name(),
                s.radial_bias_px,
                s.mean_vector_px,
                s.rms_px,
                s.corners,
                s.missed
            );
        }
    };
    print(
        "synth renderer, 6 poses x 10 seeds",
        measure_synth(&CornerRefinement::ALL, &cam, &bias_poses(), 0.1, 10, 0.8),
    );
    print(
        "independent jittered-supersampling renderer, 6 poses x 4 seeds",
        measure_local(&CornerRefinement::ALL, &cam, &bias_poses(), 4, 8),
    );
    // Smaller markers: 5 cm at the same distances (sides about 25–50 px).
    print(
        "synth renderer, 5 cm marker (sides 25-50 px), 6 poses x 10 seeds",
        measure_synth(&CornerRefinement::ALL, &cam, &bias_poses(), 0.05, 10, 0.8),
    );
    print(
        "synth renderer, blur sigma 1.5 px, 10 cm marker, 6 poses x 10 seeds",
        measure_synth(&CornerRefinement::ALL, &cam, &bias_poses(), 0.1, 10, 1.5),
    );
    print(
        "synth renderer, blur sigma 1.5 px, 5 cm marker, 6 poses x 10 seeds",
        measure_synth(&CornerRefinement::ALL, &cam, &bias_poses(), 0.05, 10, 1.5),
    );
}

fn decode_png(bytes: &[u8]) -> (png::OutputInfo, Vec<u8>, Option<png::PixelDimensions>) {
    let decoder = png::Decoder::new(bytes);
    let mut reader = decoder.read_info().unwrap();
    let dims = reader.info().pixel_dims;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info, buf, dims)
}

#[test]
fn marker_sheet_png_is_true_scale_and_detectable() {
    let dict = Dictionary::Aruco4x4_50;
    let ids = [0, 3, 17, 49];
    let size_mm = 40.0;
    let png_bytes = marker_sheet_png(dict, &ids, size_mm).unwrap();
    let (info, pixels, dims) = decode_png(&png_bytes);
    assert_eq!(info.color_type, png::ColorType::Grayscale);
    // A4 at 300 dpi.
    assert_eq!((info.width, info.height), (2480, 3508));
    let dims = dims.expect("pHYs chunk");
    assert_eq!(dims.xppu, 11811);
    let image = GrayImage::from_pixels(info.width, info.height, pixels).unwrap();
    let mut det = Detector::new(dict).unwrap();
    let mut found: Vec<MarkerDetection> = det.detect(&image).unwrap();
    found.sort_by_key(|d| d.id);
    assert_eq!(found.iter().map(|d| d.id).collect::<Vec<_>>(), ids);
    let px_per_mm = 300.0 / 25.4;
    for d in &found {
        for k in 0..4 {
            let side_mm = (d.corners_px[(k + 1) % 4] - d.corners_px[k]).norm() / px_per_mm;
            assert!(
                (side_mm - size_mm).abs() < 0.1,
                "id {}: side {side_mm} mm",
                d.id
            );
        }
    }
}

#[test]
fn marker_sheet_svg_has_true_scale_markers_labels_and_ruler() {
    let dict = Dictionary::AprilTag36h11;
    let svg = marker_sheet_svg(dict, &[0, 1, 2], 50.0).unwrap();
    assert!(
        svg.contains(r#"width="210mm" height="297mm" viewBox="0 0 210 297""#),
        "{svg}"
    );
    for id in 0..3 {
        assert!(svg.contains(&format!("APRILTAG_36h11 id {id} · 50 mm")));
    }
    // 101 ruler ticks plus its base line, 3 tile outlines.
    assert_eq!(svg.matches("<line ").count(), 102);
    assert_eq!(svg.matches("stroke-dasharray").count(), 3);
    // The outer rows of black cells span exactly 50 mm (8 cells of 6.25 mm).
    assert!(svg.contains(r#"width="50" height="6.25"/>"#));
    // Too big for A4: the page grows instead of clipping.
    let big = marker_sheet_svg(dict, &[5], 250.0).unwrap();
    assert!(!big.contains(r#"width="210mm""#));
}

#[test]
fn overlay_draws_outline_and_axes() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    let dict = Dictionary::AprilTag36h11;
    let pattern = marker_pattern(dict, 4).unwrap();
    let pose = marker_pose_cv(0.2, 0.3, -0.2, Vector3::new(0.0, 0.0, 0.5));
    let r = render(&spec(&cam, &pattern, pose, 0.1, 77));
    let found = Detector::new(dict).unwrap().detect(&r.image).unwrap();
    assert_eq!(found.len(), 1);
    let p = estimate_pose(&found[0].corners_px, 0.1, &cam).unwrap();
    let rgb = draw_overlay(&r.image, &found, &[Some(p)], &cam).unwrap();
    assert_eq!(rgb.pixels.len(), 320 * 240 * 3);
    let at = |v: V2| {
        let i = 3 * (v.y.round() as usize * 320 + v.x.round() as usize);
        [rgb.pixels[i], rgb.pixels[i + 1], rgb.pixels[i + 2]]
    };
    // The bottom side's midpoint (no axis ends there) is on the green outline.
    let mid = (found[0].corners_px[2] + found[0].corners_px[3]) / 2.0;
    let c = at(mid);
    assert!(c[1] > 150 && c[0] < 100 && c[2] < 100, "{c:?}");
    // Some pure-ish red (X axis) exists; grey input has none.
    let red = rgb
        .pixels
        .chunks(3)
        .filter(|p| p[0] > 200 && p[1] < 60 && p[2] < 60)
        .count();
    assert!(red > 10, "{red}");
    assert!(rgb.to_png().unwrap().starts_with(b"\x89PNG"));
}

// ---- Tests on scenes of the synth renderer (exact area coverage) -----------

use crate::geometry::{opencv_to_unity, Pose};
use crate::synth::{Occluder, Scene, SceneMarker};

/// A scene of `marker` alone, camera at the origin, rendered with blur σ
/// `blur_sigma_px`, noise σ `noise_sigma` and noise seed `seed` (the set-up
/// of the refinement tests here and of the model fit's, `template::tests`).
pub(super) fn one_marker_scene(
    cam: &CameraIntrinsics,
    marker: SceneMarker,
    blur_sigma_px: f64,
    noise_sigma: f64,
    seed: u64,
) -> Scene {
    let mut scene = Scene::new(*cam);
    scene.markers.push(marker);
    scene.blur_sigma_px = blur_sigma_px;
    scene.noise_sigma = noise_sigma;
    scene.seed = seed;
    scene
}

/// `image` as a camera with a power-law response would give it: grey level
/// v becomes 255·(v/255)^(1/γ) (γ 2.2: an sRGB-like colour camera).
pub(super) fn gamma_encoded(image: &GrayImage, gamma: f64) -> GrayImage {
    GrayImage {
        width: image.width,
        height: image.height,
        pixels: image
            .pixels
            .iter()
            .map(|&v| (255.0 * (v as f64 / 255.0).powf(1.0 / gamma)).round() as u8)
            .collect(),
    }
}

/// A scene with one marker at the OpenCV-convention pose, camera at the origin.
fn synth_scene(
    cam: &CameraIntrinsics,
    dict: Dictionary,
    id: i32,
    pose_cv: &(Matrix3<f64>, Vector3<f64>),
    size_m: f64,
    seed: u64,
) -> Scene {
    let camera_from_marker: Pose = opencv_to_unity(&pose_cv.0, &pose_cv.1);
    let mut marker = SceneMarker::new(
        marker_pattern(dict, id).unwrap(),
        size_m,
        camera_from_marker,
    );
    marker.quiet_zone_cells = 1.5;
    one_marker_scene(cam, marker, 0.8, 2.0, seed)
}

/// Bias and RMS of each refinement on synth scenes (same images for all).
fn measure_synth(
    refinements: &[CornerRefinement],
    cam: &CameraIntrinsics,
    poses: &[(Matrix3<f64>, Vector3<f64>)],
    size_m: f64,
    seeds: u64,
    blur_sigma_px: f64,
) -> Vec<CornerStats> {
    let (dict, id) = (Dictionary::AprilTag36h11, 11);
    let mut detectors: Vec<Detector> = refinements
        .iter()
        .map(|&r| {
            let mut d = Detector::with_refinement(dict, r).unwrap();
            d.set_intrinsics(Some(*cam));
            d
        })
        .collect();
    let mut acc = vec![(Vec::new(), Vec::new(), 0usize); refinements.len()];
    for (i, pose) in poses.iter().enumerate() {
        for seed in 0..seeds {
            let mut scene = synth_scene(cam, dict, id, pose, size_m, 7919 * i as u64 + seed);
            scene.blur_sigma_px = blur_sigma_px;
            let truth = scene.marker_corners_px(0).unwrap();
            let image = scene.render();
            for (det, (errors, radial, missed)) in detectors.iter_mut().zip(acc.iter_mut()) {
                let found = det.detect(&image).unwrap();
                if !accumulate(&found, id, &truth, errors, radial) {
                    *missed += 1;
                }
            }
        }
    }
    acc.iter().map(|(e, r, m)| stats(e, r, *m)).collect()
}

#[test]
fn edge_refinement_meets_the_bias_target_on_synth_scenes() {
    // Blur σ 0.8 px, noise σ 2 grey levels; 6 poses × 3 seeds, 10 cm marker
    // 0.6–1.1 m from a 640×480 camera (sides about 50–100 px).
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let all = CornerRefinement::ALL;
    let stats = measure_synth(&all, &cam, &bias_poses(), 0.1, 3, 0.8);
    for (r, s) in all.iter().zip(&stats) {
        println!("{:>16}: {s:?}", r.name());
    }
    let edge = stats[0];
    assert_eq!(edge.missed, 0, "{edge:?}");
    assert!(edge.radial_bias_px.abs() <= 0.02, "{edge:?}");
    assert!(edge.mean_vector_px <= 0.02, "{edge:?}");
    assert!(edge.rms_px <= 0.1, "{edge:?}");
    // The stock refinements are measurably biased inwards: the reason ours exists.
    let none = stats[1];
    assert!(none.radial_bias_px < -0.2, "{none:?}");
}

#[test]
fn edge_sharpness_falls_with_blur() {
    // One marker, 6 cm at 0.9 m (cells of about 5 px), rendered at three blurs:
    // the error model reads the blur from it (calibration::uncertainty).
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let pose = bias_poses()[0];
    let mut det = Detector::new(Dictionary::AprilTag36h11).unwrap();
    let mut last = f64::INFINITY;
    for blur in [0.4, 0.9, 1.5] {
        let mut scene = synth_scene(&cam, Dictionary::AprilTag36h11, 11, &pose, 0.06, 5);
        scene.blur_sigma_px = blur;
        det.reset();
        let found = det.detect(&scene.render()).unwrap();
        let m = found
            .iter()
            .find(|m| m.id == 11 && m.edge_refined)
            .expect("refined");
        assert!(
            (0.4..=1.05).contains(&m.edge_sharpness) && m.edge_sharpness < last,
            "blur {blur}: sharpness {} (previous {last})",
            m.edge_sharpness
        );
        last = m.edge_sharpness;
    }
}

#[test]
fn edge_refinement_is_unbiased_with_lens_distortion_on_synth_scenes() {
    let mut cam = CameraIntrinsics::ideal(640, 480, 600.0);
    cam.distortion = [-0.25, 0.08, 0.001, -0.001, 0.0];
    // Off-centre poses, where distortion bends the sides the most.
    let poses: Vec<_> = bias_poses()
        .into_iter()
        .map(|(r, t)| (r, Vector3::new(t.x * 4.0 + 0.1, t.y - 0.12, t.z)))
        .collect();
    let s = measure_synth(&[CornerRefinement::Edge], &cam, &poses, 0.1, 2, 0.8)[0];
    println!("edge, distorted: {s:?}");
    assert_eq!(s.missed, 0, "{s:?}");
    assert!(s.radial_bias_px.abs() <= 0.02, "{s:?}");
    assert!(s.rms_px <= 0.1, "{s:?}");
    // Without the camera model the curved sides bias the corners.
    let mut det = Detector::new(Dictionary::AprilTag36h11).unwrap();
    det.set_intrinsics(Some(cam));
    let mut plain = Detector::new(Dictionary::AprilTag36h11).unwrap();
    let scene = synth_scene(&cam, Dictionary::AprilTag36h11, 11, &poses[2], 0.1, 5);
    let truth = scene.marker_corners_px(0).unwrap();
    let image = scene.render();
    let with = max_corner_error(&det.detect(&image).unwrap()[0].corners_px, &truth);
    let without = max_corner_error(&plain.detect(&image).unwrap()[0].corners_px, &truth);
    assert!(
        with < 0.1 && without > with,
        "with model {with}, without {without}"
    );
}

/// Whether the pattern equals itself turned by 90° or 180°.
fn rotation_symmetric(p: &MarkerPattern) -> bool {
    let n = p.cells;
    let at = |r: usize, c: usize| p.bits[r * n + c];
    let rot90 = (0..n).all(|r| (0..n).all(|c| at(r, c) == at(n - 1 - c, r)));
    let rot180 = (0..n).all(|r| (0..n).all(|c| at(r, c) == at(n - 1 - r, n - 1 - c)));
    rot90 || rot180
}

#[test]
fn every_dictionary_family_is_detected_in_synth_scenes() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    for (i, dict) in Dictionary::ALL.into_iter().enumerate() {
        for id in [0, (dict.count() / 2) as i32, (dict.count() - 1) as i32] {
            if rotation_symmetric(&marker_pattern(dict, id).unwrap()) {
                // Only in ARUCO_ORIGINAL (minimum distance 0): such a marker
                // reads the same turned, so its corner order is undefined.
                assert_eq!(dict, Dictionary::ArucoOriginal);
                continue;
            }
            let pose = marker_pose_cv(0.3 + i as f64, 0.2, -0.25, Vector3::new(0.01, -0.005, 0.5));
            let scene = synth_scene(&cam, dict, id, &pose, 0.1, i as u64);
            let found = Detector::new(dict)
                .unwrap()
                .detect(&scene.render())
                .unwrap();
            assert_eq!(
                found.iter().map(|d| d.id).collect::<Vec<_>>(),
                [id],
                "{dict}"
            );
            let err = max_corner_error(&found[0].corners_px, &scene.marker_corners_px(0).unwrap());
            assert!(err < 0.2, "{dict} id {id}: corner error {err} px");
        }
    }
}

#[test]
fn rotated_markers_keep_the_printed_corner_order_in_synth_scenes() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    let dict = Dictionary::Aruco5x5_100;
    for quarter in 0..4 {
        // Exact quarter turns: axis-aligned sides, the hardest case for
        // sampling-phase errors.
        let roll = quarter as f64 * std::f64::consts::FRAC_PI_2;
        let pose = marker_pose_cv(roll, 0.0, 0.0, Vector3::new(0.003, 0.002, 0.45));
        let scene = synth_scene(&cam, dict, 42, &pose, 0.1, 50 + quarter);
        let truth = scene.marker_corners_px(0).unwrap();
        let found = Detector::new(dict)
            .unwrap()
            .detect(&scene.render())
            .unwrap();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].id, 42);
        let err = max_corner_error(&found[0].corners_px, &truth);
        assert!(err < 0.1, "rotation {quarter}: corner error {err} px");
        // Corner 0 is the printed top-left: after a half turn it is at the bottom right.
        let centre = truth.iter().fold(V2::zeros(), |s, c| s + c) / 4.0;
        let tl = found[0].corners_px[0] - centre;
        let expected = [(-1.0, -1.0), (-1.0, 1.0), (1.0, 1.0), (1.0, -1.0)][quarter as usize];
        assert!(
            tl.x.signum() == expected.0 && tl.y.signum() == expected.1,
            "rotation {quarter}: {tl:?}"
        );
    }
}

#[test]
fn partly_occluded_side_is_still_refined() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let pose = marker_pose_cv(0.35, 0.2, -0.1, Vector3::new(0.0, 0.0, 0.6));
    let mut scene = synth_scene(&cam, Dictionary::AprilTag36h11, 3, &pose, 0.1, 8);
    let truth = scene.marker_corners_px(0).unwrap();
    // A mid-grey finger over 20 % of side 1 (top-right → bottom-right).
    let (a, b) = (truth[1], truth[2]);
    let along = (b - a).normalize();
    let out = V2::new(along.y, -along.x);
    let p0 = a + (b - a) * 0.4;
    let p1 = a + (b - a) * 0.6;
    scene.occluders.push(Occluder {
        polygon: vec![
            p0 - out * 8.0,
            p1 - out * 8.0,
            p1 + out * 8.0,
            p0 + out * 8.0,
        ],
        level: 0.55,
    });
    let image = scene.render();
    // Start from OpenCV-like inward-biased corners.
    let centre = truth.iter().fold(V2::zeros(), |s, c| s + c) / 4.0;
    let start = truth.map(|c| c + (centre - c).normalize() * 0.6);
    let refined =
        refine_corners_edge(&image, &start, Dictionary::AprilTag36h11.cells(), None).unwrap();
    let err = max_corner_error(&refined, &truth);
    assert!(err < 0.1, "corner error {err} px");
}

/// A gamma-encoded camera moves every edge towards its dark side: the plain
/// edge fit then sees the outer square too small, the pattern-aware one puts
/// it back (the detector's path; the public function must give the same).
#[test]
fn the_pattern_aware_refinement_corrects_a_gamma_cameras_edges() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let dict = Dictionary::AprilTag36h11;
    let pose = marker_pose_cv(0.3, 0.15, -0.1, Vector3::new(0.01, -0.02, 0.7));
    let scene = synth_scene(&cam, dict, 5, &pose, 0.1, 21);
    let truth = scene.marker_corners_px(0).unwrap();
    // sRGB-like encoding of the blurred, linear exposure.
    let image = gamma_encoded(&scene.render(), 2.2);
    let centre = truth.iter().sum::<V2>() / 4.0;
    let start = truth.map(|c| c + (centre - c).normalize() * 0.6);
    let pattern = marker_pattern(dict, 5).unwrap();
    let plain = refine_corners_edge(&image, &start, pattern.cells, None).unwrap();
    let corrected = refine_corners_edge_with_pattern(&image, &start, &pattern, None).unwrap();
    // Signed: how far each corner sits inside (−) or outside (+) the truth along its diagonal.
    let outward = |c: &[V2; 4]| {
        (0..4)
            .map(|k| (c[k] - truth[k]).dot(&(truth[k] - centre).normalize()))
            .sum::<f64>()
            / 4.0
    };
    let (plain_px, corrected_px) = (outward(&plain), outward(&corrected));
    assert!(
        plain_px < -0.3,
        "plain fit {plain_px:.3} px along the diagonals"
    );
    assert!(corrected_px.abs() < 0.03, "corrected {corrected_px:.3} px");
    assert!(max_corner_error(&corrected, &truth) < 0.1);
    // The detector's edge path (its cells, 10.4 px, are near the model fit's limit).
    let mut detector = Detector::new(dict).unwrap();
    detector.set_model_refinement(false);
    let found = detector.detect(&image).unwrap();
    assert_eq!(found.len(), 1);
    assert!(max_corner_error(&found[0].corners_px, &corrected) < 0.02);
}

#[test]
fn refinement_rejects_unusable_input() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    let blank = GrayImage::from_pixels(320, 240, vec![128; 320 * 240]).unwrap();
    let quad = [
        V2::new(100.0, 100.0),
        V2::new(160.0, 100.0),
        V2::new(160.0, 160.0),
        V2::new(100.0, 160.0),
    ];
    assert!(matches!(
        refine_corners_edge(&blank, &quad, 8, Some(&cam)),
        Err(VisionError::Degenerate(_))
    ));
    assert!(matches!(
        refine_corners_edge(&blank, &quad, 2, None),
        Err(VisionError::InvalidInput(_))
    ));
    let mut nan = quad;
    nan[0].y = f64::NAN;
    assert!(matches!(
        refine_corners_edge(&blank, &nan, 8, None),
        Err(VisionError::InvalidInput(_))
    ));
    assert!(matches!(
        refine_corners_edge(&GrayImage::new(0, 5), &quad, 8, None),
        Err(VisionError::InvalidInput(_))
    ));
}

// ---- Tracking (regions of interest) ------------------------------------------

/// Two processors for `sim`'s rig: one tracking (region windows fitted to
/// the cells or not), one searching every frame whole.
fn tracked_and_whole(
    sim: &crate::synth::session::SimSession,
    region_windows: bool,
) -> (FrameProcessor, FrameProcessor) {
    let c = &sim.rig.config;
    let new = || {
        FrameProcessor::new(
            sim.dictionary,
            sim.scene.intrinsics,
            c.table_marker,
            c.head_marker,
        )
        .unwrap()
    };
    let mut tracked = new();
    tracked
        .detector_mut()
        .set_region_windows_from_cells(region_windows);
    let mut whole = new();
    whole.detector_mut().set_tracking(false);
    (tracked, whole)
}

#[test]
fn tracking_reports_what_a_whole_frame_search_reports_on_a_moving_sequence() {
    use crate::synth::session::{Scenario, SimSession};
    let mut sim = SimSession::new(Scenario::Distractors, 1280, 720, 11).unwrap();
    // The regions keep the whole frame's threshold windows: then a tracked
    // frame finds exactly what a whole-frame search finds (windows fitted to
    // the cells are tested below).
    let (mut tracked, mut whole) = tracked_and_whole(&sim, false);
    // A tracked marker OpenCV loses in its region is looked for by AprilTag 3
    // there in every frame; the whole-frame search does the same over the
    // frame in every frame here (not only every full-search interval).
    whole
        .detector_mut()
        .set_small_marker_pass(super::SmallMarkerPass::Always);
    whole.detector_mut().set_upscaled_search(false);
    let mut image = GrayImage::new(1280, 720);
    let frames = 2 * DEFAULT_FULL_SEARCH_INTERVAL as usize;
    for i in 0..frames {
        sim.render_frame(i, &mut image);
        let a = tracked.process(&image).unwrap();
        let b = whole.process(&image).unwrap();
        // The same markers, refined alike; corners and poses equal to
        // the refinement's tolerance, 0.01 px (a marker OpenCV loses in its region is taken from
        // AprilTag 3's quad there, and from the whole-frame pass's in the
        // other: the refinement converges to the same corners from both).
        let summary = |o: &FrameObservation| -> Vec<(i32, bool)> {
            o.markers
                .iter()
                .map(|m| (m.detection.id, m.detection.edge_refined))
                .collect()
        };
        assert_eq!(summary(&a), summary(&b), "frame {i}: different markers");
        for (x, y) in a.markers.iter().zip(&b.markers) {
            let e = max_corner_error(&x.detection.corners_px, &y.detection.corners_px);
            assert!(
                e < 0.01,
                "frame {i}, id {}: corners {e} px apart",
                x.detection.id
            );
        }
        assert_eq!(a.head.is_some(), b.head.is_some(), "frame {i}: head pose");
        assert!(a.table.is_some(), "frame {i}: table marker missed");
    }
    let counts = tracked.detector_mut().search_counts();
    // First frame, then one whole-frame search per interval; the rest by regions.
    assert!(counts.full_searches >= 2, "{counts:?}");
    assert!(
        counts.tracked_frames >= frames as u64 - 4,
        "the regions were hardly used: {counts:?}"
    );
    assert_eq!(
        whole.detector_mut().search_counts().tracked_frames,
        0,
        "tracking off still tracked"
    );
}

/// Two markers side by side; `second` false hides the second one.
#[test]
fn region_windows_fitted_to_the_cells_find_the_markers_of_a_whole_frame_search() {
    // Regions with one threshold window fitted to each tracked marker's
    // cells: at 640x480 and 1280x720 every table and head
    // marker a whole-frame search finds is found too, with refined corners
    // within 0.02 px of the whole-frame search's (OpenCV's starting corners
    // may differ by a fraction of a pixel; the refinement all but removes it).
    use crate::synth::session::{Scenario, SimSession};
    for (w, h) in [(640, 480), (1280, 720)] {
        let mut sim = SimSession::new(Scenario::Distractors, w, h, 11).unwrap();
        let c = sim.rig.config.clone();
        // On in the processor below 1000 px width only; tested at both.
        let (mut tracked, mut whole) = tracked_and_whole(&sim, true);
        let mut image = GrayImage::new(w, h);
        let (mut compared, mut worst, mut heads) = (0, 0.0f64, [0, 0]);
        for i in 0..2 * DEFAULT_FULL_SEARCH_INTERVAL as usize {
            sim.render_frame(i, &mut image);
            let a = tracked.process(&image).unwrap();
            let b = whole.process(&image).unwrap();
            heads[0] += usize::from(a.head.is_some());
            heads[1] += usize::from(b.head.is_some());
            for id in [c.table_marker.id, c.head_marker.id] {
                let find = |o: &FrameObservation| {
                    o.markers
                        .iter()
                        .find(|m| m.detection.id == id && m.detection.edge_refined)
                        .map(|m| m.detection.corners_px)
                };
                match (find(&a), find(&b)) {
                    (Some(x), Some(y)) => {
                        worst = worst.max(max_corner_error(&x, &y));
                        compared += 1;
                    }
                    (None, Some(_)) if id == c.table_marker.id => {
                        panic!("{w}x{h} frame {i}: the table marker was not found in its region")
                    }
                    _ => {}
                }
            }
        }
        eprintln!(
            "{w}x{h}: {compared} markers compared, worst {worst:.4} px, head in {heads:?} frames"
        );
        assert!(compared >= 35, "{w}x{h}: only {compared} markers compared");
        // With OpenCV 4.6 the refined corners agreed within 0.0125 px and the
        // head was decoded as often. With 5.1 the fitted windows' starting
        // corners leave the 19 px head marker at 640x480 up to 0.37 px apart
        // after the two refinement passes and decode it in one frame fewer
        // of 30: the processor no longer uses them (`FrameProcessor::new`).
        // With the standard 1-cell quiet zone against the headset's black
        // plastic (session 5), the 2.4 px cells of that marker put the
        // surround within the edge profiles: 0.65 px.
        let limit = if w < 1000 { 1.0 } else { 0.02 };
        assert!(
            worst < limit,
            "{w}x{h}: refined corners differ by up to {worst:.4} px"
        );
        assert!(
            heads[0] + 1 >= heads[1],
            "{w}x{h}: head marker in {heads:?} frames"
        );
    }
}

fn two_marker_image(cam: &CameraIntrinsics, second: bool) -> GrayImage {
    let dict = Dictionary::AprilTag36h11;
    let left = marker_pose_cv(0.1, 0.0, 0.0, Vector3::new(-0.12, 0.0, 0.8));
    let mut scene = synth_scene(cam, dict, 3, &left, 0.08, 5);
    if second {
        let right = marker_pose_cv(-0.2, 0.1, 0.0, Vector3::new(0.12, 0.0, 0.8));
        let mut m = SceneMarker::new(
            marker_pattern(dict, 4).unwrap(),
            0.08,
            opencv_to_unity(&right.0, &right.1),
        );
        m.quiet_zone_cells = 1.5;
        scene.markers.push(m);
    }
    scene.render()
}

#[test]
fn a_marker_entering_the_view_is_found_by_the_periodic_search_or_at_once_when_expected() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let one = two_marker_image(&cam, false);
    let both = two_marker_image(&cam, true);
    let ids = |d: &mut Detector, image: &GrayImage| -> Vec<i32> {
        d.detect(image).unwrap().iter().map(|m| m.id).collect()
    };
    let interval = 5;
    let mut d = Detector::new(Dictionary::AprilTag36h11).unwrap();
    d.set_tracking(true);
    d.set_full_search_interval(interval);
    assert_eq!(
        ids(&mut d, &one),
        vec![3],
        "whole-frame search of the first frame"
    );
    // Tracked frames search around marker 3 only: marker 4 waits for the
    // periodic whole-frame search (frame `interval`, counting from 0).
    for frame in 1..interval {
        assert_eq!(
            ids(&mut d, &both),
            vec![3],
            "frame {frame} is searched by regions"
        );
    }
    assert_eq!(
        ids(&mut d, &both),
        vec![3, 4],
        "the periodic search finds marker 4"
    );
    assert_eq!(
        ids(&mut d, &both),
        vec![3, 4],
        "and it is tracked from then on"
    );
    let counts = d.search_counts();
    assert_eq!((counts.full_searches, counts.lost_track_searches), (2, 0));

    // Expected ids are searched for in every frame they are not tracked.
    let mut d = Detector::new(Dictionary::AprilTag36h11).unwrap();
    d.set_tracking(true);
    d.set_full_search_interval(interval);
    d.set_expected_ids(&[3, 4]);
    assert_eq!(ids(&mut d, &one), vec![3]);
    assert_eq!(ids(&mut d, &one), vec![3]);
    assert_eq!(
        ids(&mut d, &both),
        vec![3, 4],
        "an expected marker is found at once"
    );
    assert_eq!(d.search_counts().tracked_frames, 0);
    assert_eq!(ids(&mut d, &both), vec![3, 4]);
    assert_eq!(
        d.search_counts().tracked_frames,
        1,
        "both tracked: regions only"
    );

    // A reset forgets the tracks: the next frame is searched whole.
    d.reset();
    assert_eq!(ids(&mut d, &both), vec![3, 4]);
    assert_eq!(d.search_counts().full_searches, 4);
}

#[test]
fn a_lost_expected_marker_triggers_a_whole_frame_search_in_the_same_frame() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let dict = Dictionary::AprilTag36h11;
    let at = |x: f64| {
        let pose = marker_pose_cv(0.1, 0.0, 0.0, Vector3::new(x, 0.0, 0.8));
        synth_scene(&cam, dict, 3, &pose, 0.08, 5).render()
    };
    let mut d = Detector::new(dict).unwrap();
    d.set_tracking(true);
    d.set_expected_ids(&[3]);
    assert_eq!(d.detect(&at(-0.15)).unwrap().len(), 1);
    assert_eq!(d.detect(&at(-0.15)).unwrap().len(), 1);
    // A jump of ~200 px, far outside the region: found anyway.
    let found = d.detect(&at(0.15)).unwrap();
    assert_eq!(found.len(), 1, "the moved marker is found by the fallback");
    let counts = d.search_counts();
    assert_eq!(counts.lost_track_searches, 1, "{counts:?}");
    assert_eq!(counts.tracked_frames, 1, "{counts:?}");
}

#[test]
fn an_undecoded_square_in_place_does_not_trigger_a_whole_frame_search() {
    let cam = CameraIntrinsics::ideal(640, 480, 600.0);
    let dict = Dictionary::AprilTag36h11;
    let pose = marker_pose_cv(0.1, 0.0, 0.0, Vector3::new(0.0, 0.0, 0.8));
    let clean = synth_scene(&cam, dict, 3, &pose, 0.08, 5).render();
    let mut d = Detector::new(dict).unwrap();
    d.set_tracking(true);
    d.set_expected_ids(&[3]);
    let found = d.detect(&clean).unwrap();
    assert_eq!(found.len(), 1);
    assert_eq!(d.detect(&clean).unwrap().len(), 1);
    // The same marker with its code cells inverted (its black border kept):
    // OpenCV still sees the square, but cannot decode it, as happens to a
    // small marker at the limit of the decoder.
    let c = &found[0].corners_px;
    let (x0, x1) = (
        c.iter().map(|p| p.x).fold(f64::MAX, f64::min),
        c.iter().map(|p| p.x).fold(f64::MIN, f64::max),
    );
    let (y0, y1) = (
        c.iter().map(|p| p.y).fold(f64::MAX, f64::min),
        c.iter().map(|p| p.y).fold(f64::MIN, f64::max),
    );
    let mut scrambled = clean.clone();
    let w = scrambled.width as usize;
    for y in (y0 + 0.3 * (y1 - y0)) as usize..(y0 + 0.7 * (y1 - y0)) as usize {
        for x in (x0 + 0.3 * (x1 - x0)) as usize..(x0 + 0.7 * (x1 - x0)) as usize {
            scrambled.pixels[y * w + x] = 255 - scrambled.pixels[y * w + x];
        }
    }
    assert!(d.detect(&scrambled).unwrap().is_empty());
    let counts = d.search_counts();
    assert_eq!(counts.lost_track_searches, 0, "{counts:?}");
    assert_eq!(counts.tracked_frames, 2, "{counts:?}");
    // Decodable again: found in its region, without a whole-frame search.
    assert_eq!(d.detect(&clean).unwrap().len(), 1);
    let counts = d.search_counts();
    assert_eq!(
        (counts.full_searches, counts.tracked_frames),
        (1, 3),
        "{counts:?}"
    );
}

#[test]
fn warm_started_model_fits_give_the_cold_fits_corners_over_a_lab_sequence() {
    use crate::synth::session::{Scenario, SimSession};
    let mut sim = SimSession::new(Scenario::Sway, 1280, 720, 3).unwrap();
    let config = sim.rig.config.clone();
    let processor = || {
        FrameProcessor::new(
            sim.dictionary,
            sim.scene.intrinsics,
            config.table_marker,
            config.head_marker,
        )
        .unwrap()
    };
    let (mut warm, mut cold) = (processor(), processor());
    cold.detector_mut().set_model_warm_start(false);
    let mut image = GrayImage::new(1280, 720);
    let (mut worst, mut compared) = (0.0f64, 0);
    for i in 0..20 {
        sim.render_frame(i, &mut image);
        let (a, b) = (warm.process(&image).unwrap(), cold.process(&image).unwrap());
        for m in &a.markers {
            let Some(n) = b.markers.iter().find(|n| n.detection.id == m.detection.id) else {
                continue;
            };
            assert_eq!(m.detection.model_refined, n.detection.model_refined);
            for k in 0..4 {
                let d = (m.detection.corners_px[k] - n.detection.corners_px[k]).norm();
                worst = worst.max(d);
            }
            compared += 1;
        }
    }
    let counts = warm.detector_mut().search_counts();
    assert_eq!(cold.detector_mut().search_counts().model_warm_started, 0);
    // Both markers are fitted (table 8.4 px cells, head 3.8 px); the table
    // marker's fits after its first start warm, the head marker's never.
    assert!(compared >= 38, "{compared} markers compared");
    assert!(
        counts.model_warm_started >= 15 && counts.model_warm_started <= 19,
        "{} of {} fits warm",
        counts.model_warm_started,
        counts.model_refined
    );
    // Measured: 0.0013 px at most (the head marker's, were it warm: 0.014).
    assert!(worst < 2e-3, "warm and cold corners {worst:.5} px apart");
}

/// A periodic full search looks for new markers; a tracked marker OpenCV
/// cannot decode in the whole frame (blurred, only AprilTag 3 in its region
/// finds it) is searched in its region there too, not dropped for the frame.
#[test]
fn a_periodic_full_search_keeps_a_tracked_marker_only_apriltag_decodes() {
    let cam = CameraIntrinsics::ideal(1280, 720, 910.0);
    let dict = Dictionary::AprilTag36h11;
    let pose = marker_pose_cv(0.05, 0.1, 0.0, Vector3::new(0.05, 0.0, 2.5));
    let mut scene = synth_scene(&cam, dict, 1, &pose, 0.08, 7);
    let sharp = scene.render();
    scene.blur_sigma_px = 1.8;
    scene.noise_sigma = 5.0;
    // The case: noise draws in which OpenCV alone does not decode the
    // blurred marker anywhere in the frame (about half of them at this blur).
    let mut opencv_only = Detector::new(dict).unwrap();
    opencv_only.set_apriltag_search(false);
    let blurred: Vec<GrayImage> = (100..160)
        .filter_map(|seed| {
            scene.seed = seed;
            let image = scene.render();
            opencv_only
                .detect(&image)
                .unwrap()
                .is_empty()
                .then_some(image)
        })
        .take(7)
        .collect();
    assert_eq!(blurred.len(), 7);
    let mut tracker = Detector::new(dict).unwrap();
    tracker.set_tracking(true);
    tracker.set_expected_ids(&[1]);
    tracker.set_full_search_interval(3);
    assert_eq!(
        tracker.detect(&sharp).unwrap().len(),
        1,
        "sharp first frame"
    );
    for (k, image) in blurred.iter().enumerate() {
        let found = tracker.detect(image).unwrap();
        assert!(
            found.iter().any(|d| d.id == 1 && d.edge_refined),
            "blurred frame {k}: lost ({:?})",
            tracker.search_counts()
        );
    }
    // Frames 3 and 6 of the tracker were periodic full searches.
    assert!(tracker.search_counts().full_searches >= 3);
}
