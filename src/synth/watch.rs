//! Pose-level streams for the drift watch (issue 17): the lab of
//! [`SimRig::lab`] observed through corner noise — each frame's marker corners
//! are projected exactly, perturbed by Gaussian noise of σ px per coordinate
//! and solved by the plugin's own pose estimator, which also gives the error
//! model. No rendering and no detection: cheap enough for thousands of
//! sessions and ten-minute streams. The rendered sessions of
//! [`super::session`] are the end-to-end check.

use super::rig::SimRig;
use crate::calibration::{
    calibrate, Detection, DriftWatch, ObservedPose, Sample, SampleDetection, WatchFrame,
    WatchInput, WatchSettings,
};
use crate::geometry::{square_corners, unity_to_opencv, yaw_rotation, CameraIntrinsics, Pose};
use crate::vision::estimate_pose;
use nalgebra::{Matrix6, Vector2, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// How the simulated head moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadPose {
    Still,
    /// The lab's sway: about 1 cm and 1°.
    Sway,
    /// Pitched 20° and rolled 5°, still.
    Pitched,
}

/// One simulated watch session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamSpec {
    pub width: u32,
    pub height: u32,
    pub corner_sigma_px: f64,
    pub head: HeadPose,
    pub calibrate_frames: usize,
    pub frames: usize,
    /// A VR tracking jump at this frame: the reported head pose moves by
    /// `jump_m` (rig frame) and turns `jump_deg` about the vertical through the head.
    pub jump_at: Option<usize>,
    pub jump_m: Vector3<f64>,
    pub jump_deg: f64,
    /// Every this many frames the head marker's pose is a gross outlier (a
    /// bad detection: 15 cm off in depth and turned 30°), with no alternative.
    pub outlier_every: Option<usize>,
    pub seed: u64,
}

impl StreamSpec {
    /// 1280×720, corner noise 0.1 px, swaying head, calibrated on 45 frames of 150, no jump.
    pub fn new(seed: u64) -> Self {
        StreamSpec {
            width: 1280,
            height: 720,
            corner_sigma_px: 0.1,
            head: HeadPose::Sway,
            calibrate_frames: 45,
            frames: 150,
            jump_at: None,
            jump_m: Vector3::zeros(),
            jump_deg: 0.0,
            outlier_every: None,
            seed,
        }
    }
}

/// What the watch made of a stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamOutcome {
    pub detections: Vec<(usize, Detection)>,
    pub frames: Vec<WatchFrame>,
    /// Frames the pose estimator could not solve (degenerate corners).
    pub unsolved: usize,
}

impl StreamSpec {
    /// A 2 cm jump in a random direction and 1° of yaw at frame `at`.
    pub fn with_random_jump(mut self, at: usize, length_m: f64, yaw_deg: f64) -> Self {
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.seed ^ 0x6a75_6d70);
        let g = Normal::new(0.0, 1.0).expect("unit normal");
        let d = Vector3::new(g.sample(&mut rng), g.sample(&mut rng), g.sample(&mut rng));
        self.jump_at = Some(at);
        self.jump_m = d.normalize() * length_m;
        self.jump_deg = if rng.gen_bool(0.5) { yaw_deg } else { -yaw_deg };
        self
    }
}

fn observe(
    k: &CameraIntrinsics,
    camera_from_marker: &Pose,
    size_m: f64,
    sigma: f64,
    rng: &mut rand::rngs::StdRng,
) -> Option<ObservedPose> {
    let (r, t) = unity_to_opencv(camera_from_marker);
    let g = Normal::new(0.0, sigma).ok()?;
    let corners: Option<Vec<Vector2<f64>>> = square_corners(size_m)
        .iter()
        .map(|p| {
            k.project_cv(&(r * p + t))
                .map(|c| c + Vector2::new(g.sample(rng), g.sample(rng)))
        })
        .collect();
    let corners: [Vector2<f64>; 4] = corners?.try_into().ok()?;
    let p = estimate_pose(&corners, size_m, k).ok()?;
    Some(ObservedPose {
        best: p.camera_from_marker,
        // Both planar solutions, as the processor gives the watch: it picks
        // the head marker's nearer its baseline (the table's only when ambiguous).
        alternative: p.alternative_camera_from_marker,
        reprojection_error_px: p.reprojection_error_px,
        alternative_reprojection_error_px: p.alternative_reprojection_error_px,
        width_px: f64::INFINITY,
        ambiguous: p.ambiguous,
        noise: p.noise,
        alternative_noise: p.alternative_noise,
    })
}

/// The lab of a stream, its head posed as the spec says.
fn rig_of(spec: &StreamSpec) -> SimRig {
    let mut rig = SimRig::lab(spec.seed);
    match spec.head {
        HeadPose::Still => {
            rig.head.sway_m = 0.0;
            rig.head.sway_rad = 0.0;
        }
        HeadPose::Sway => {}
        HeadPose::Pitched => {
            rig.head.sway_m = 0.0;
            rig.head.sway_rad = 0.0;
            rig.head.pitch = 20f64.to_radians();
            rig.head.roll = 5f64.to_radians();
        }
    }
    rig
}

/// The jump of a stream as the reported head pose sees it:
/// `rig_from_center_eye ← jump · rig_from_center_eye` from frame `at` on.
fn jump_of(spec: &StreamSpec, rig: &SimRig) -> Option<(usize, Pose)> {
    let dt = rig.frame_interval_us;
    spec.jump_at.map(|at| {
        let head = rig
            .rig_from_center_eye(at as f64 * dt as f64 * 1e-6)
            .translation;
        let r = yaw_rotation(spec.jump_deg.to_radians());
        (at, Pose::new(r, head + spec.jump_m - r * head))
    })
}

/// What any test could know of a stream's jump over `frames` frames from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JumpInformation {
    /// `Σ δᵢᵀ Σᵢ⁻¹ δᵢ` over the frames: `δᵢ` the jump's displacement of the
    /// virtual head marker in the camera frame (`[ω; δt]`), `Σᵢ` the pose
    /// covariance of the true head marker at the spec's corner noise, with
    /// the camera's pose and the baseline known exactly.
    pub noncentrality: f64,
    /// The same with the baseline learnt from the spec's calibration frames
    /// and the watch's floor under it (`head_floor_mm` / `head_floor_deg`):
    /// `δ̄ᵀ(S⁻¹ + S⁻¹·n/n_learn + F)⁻¹δ̄`, `S = Σ Σᵢ⁻¹`. The floor is the
    /// watch's own assumption (the simulated frames have no VR jitter or
    /// mount flex); the watch's rotation inflation, noise scale and weight cap
    /// are left out, so this is an upper bound on what the watch can score.
    pub with_floor: f64,
}

/// The information of a stream's jump (see [`JumpInformation`]). A test told
/// the jump's direction and start, deciding once after the frames, is a
/// one-sided test of a normal mean with this squared shift: no test of the
/// same frames at the same false-alarm rate, with the same noise, detects it
/// more often (Neyman–Pearson). (The watch decides at every frame, on three
/// streams: a like-for-like bound would sit a few per cent lower.) `None`
/// without a jump or when a pose is degenerate.
pub fn jump_information(
    spec: &StreamSpec,
    frames: usize,
    settings: &WatchSettings,
) -> Option<JumpInformation> {
    let rig = rig_of(spec);
    let (at, jump) = jump_of(spec, &rig)?;
    let k = CameraIntrinsics::d435i_like(spec.width, spec.height);
    let camera_from_world = rig.world_from_camera.inverse();
    let size = rig.config.head_marker.size_m;
    let mut noncentrality = 0.0;
    let mut information = Matrix6::zeros();
    let mut information_delta = Vector6::zeros();
    for i in at..at + frames {
        let t = i as f64 * rig.frame_interval_us as f64 * 1e-6;
        let rig_from_center_eye = rig.rig_from_center_eye(t);
        let center_eye_from_head_marker = rig.center_eye_from_real_head_marker();
        let camera_from_rig = camera_from_world * rig.world_from_rig_true;
        let camera_from_head_marker =
            camera_from_rig * rig_from_center_eye * center_eye_from_head_marker;
        let camera_from_virtual_head_marker_jumped =
            camera_from_rig * jump * rig_from_center_eye * center_eye_from_head_marker;
        let (r, tr) = unity_to_opencv(&camera_from_head_marker);
        let corners: Vec<Vector2<f64>> = square_corners(size)
            .iter()
            .map(|p| k.project_cv(&(r * p + tr)))
            .collect::<Option<_>>()?;
        let corners: [Vector2<f64>; 4] = corners.try_into().ok()?;
        let noise = estimate_pose(&corners, size, &k).ok()?.noise?;
        let covariance = noise.covariance_per_px2 * spec.corner_sigma_px.powi(2);
        let (before, after) = (
            &camera_from_head_marker,
            &camera_from_virtual_head_marker_jumped,
        );
        let w = (after.rotation * before.rotation.inverse()).scaled_axis();
        let d = after.translation - before.translation;
        let delta = Vector6::new(w.x, w.y, w.z, d.x, d.y, d.z);
        let lambda = covariance.cholesky()?.inverse();
        noncentrality += delta.dot(&(lambda * delta));
        information += lambda;
        information_delta += lambda * delta;
    }
    let mean_delta = information.cholesky()?.solve(&information_delta);
    let per_segment = information.cholesky()?.inverse();
    let floor = crate::calibration::watch::floor(settings.head_floor_mm, settings.head_floor_deg);
    let learnt = per_segment * (frames as f64 / spec.calibrate_frames as f64);
    let total = per_segment + learnt + floor;
    Some(JumpInformation {
        noncentrality,
        with_floor: mean_delta.dot(&total.cholesky()?.solve(&mean_delta)),
    })
}

/// Runs one stream: calibrates on the first frames, watches the rest.
pub fn run_stream(spec: &StreamSpec, settings: WatchSettings) -> Result<StreamOutcome, String> {
    let rig = rig_of(spec);
    let k = CameraIntrinsics::d435i_like(spec.width, spec.height);
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed ^ 0xc0_fe);
    let config = rig.config.clone();
    let dt = rig.frame_interval_us;
    let jump = jump_of(spec, &rig);
    let mut samples = Vec::with_capacity(spec.calibrate_frames);
    let mut watch: Option<DriftWatch> = None;
    let mut out = StreamOutcome {
        detections: Vec::new(),
        frames: Vec::with_capacity(spec.frames),
        unsolved: 0,
    };
    for i in 0..spec.frames {
        let ts = i as i64 * dt;
        let t = ts as f64 * 1e-6;
        let table = observe(
            &k,
            &rig.camera_from_table_marker_true(),
            config.table_marker.size_m,
            spec.corner_sigma_px,
            &mut rng,
        );
        let head = observe(
            &k,
            &rig.camera_from_head_marker_true(t),
            config.head_marker.size_m,
            spec.corner_sigma_px,
            &mut rng,
        );
        let mut rig_from_center_eye = rig.rig_from_center_eye(t);
        if let Some((at, j)) = jump {
            if i >= at {
                rig_from_center_eye = j * rig_from_center_eye;
            }
        }
        let (Some(table), Some(mut head)) = (table, head) else {
            out.unsolved += 1;
            continue;
        };
        if spec.outlier_every.is_some_and(|n| n > 0 && i % n == n - 1) {
            let turn = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
            head.best = Pose::new(
                turn * head.best.rotation,
                head.best.translation * 1.0 + head.best.translation.normalize() * 0.15,
            );
            head.alternative = None;
        }
        if i < spec.calibrate_frames {
            samples.push(Sample {
                timestamp_us: ts,
                camera_from_table_marker: table.best,
                camera_from_head_marker: head.best,
                camera_from_table_marker_alt: table.alternative,
                camera_from_head_marker_alt: head.alternative,
                world_from_rig: rig.world_from_rig_current,
                rig_from_center_eye,
                table_noise: table.noise,
                head_noise: head.noise,
                table_noise_alt: table.alternative_noise,
                head_noise_alt: head.alternative_noise,
                detection: SampleDetection::of(&table, &head),
            });
            continue;
        }
        let w = match &mut watch {
            Some(w) => w,
            None => {
                let r = calibrate(&config, &samples).map_err(|e| e.to_string())?;
                watch.insert(
                    DriftWatch::from_calibration(
                        config.clone(),
                        r.world_from_rig,
                        &samples,
                        settings,
                    )
                    .map_err(|e| e.to_string())?,
                )
            }
        };
        let (f, d) = w
            .observe(&WatchInput {
                timestamp_us: ts,
                rig_from_center_eye,
                head_speed: None,
                table: Some(table),
                head,
            })
            .map_err(|e| e.to_string())?;
        out.frames.extend(f);
        if let Some(d) = d {
            out.detections.push((i, d));
        }
    }
    Ok(out)
}
