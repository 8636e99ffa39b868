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
fn every_dictionary_family_is_detected() {
    let cam = CameraIntrinsics::ideal(320, 240, 400.0);
    for (i, dict) in Dictionary::ALL.into_iter().enumerate() {
        let id = (dict.count() - 1) as i32;
        let pattern = marker_pattern(dict, id).unwrap();
        let pose = marker_pose_cv(0.3, 0.2, -0.25, Vector3::new(0.01, -0.005, 0.5));
        let r = render(&spec(&cam, &pattern, pose, 0.1, i as u64));
        let mut det = Detector::new(dict).unwrap();
        let found = det.detect(&r.image).unwrap();
        assert_eq!(found.len(), 1, "{dict}: {found:?}");
        assert_eq!(found[0].id, id, "{dict}");
        let err = max_corner_error(&found[0].corners_px, &r.corners_px);
        assert!(err < 0.3, "{dict}: corner error {err} px");
    }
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
