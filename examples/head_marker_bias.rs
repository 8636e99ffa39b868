//! Measures the per-frame error of the head marker's pose on our renderer
//! (issue 13): still heads, camera placements as in tests/coverage.rs, the
//! detected pose against the scene's truth. Splits the error into what the
//! corners cause (detected corners against the analytic ones) and what the
//! pose solution causes (the pose from the analytic corners, and which of
//! the two planar solutions is nearer the truth).
//!
//!     cargo run --example head_marker_bias -- [sessions] [scenario] [width]
//!
//! Prints, over all frames: the mean and standard deviation of the world yaw
//! error of the head marker (the error a calibration's rotation part sees),
//! how often the kept solution is the wrong one, and the mean corner offset
//! along and across each edge.

use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use vrparity::calibration::uncertainty::yaw_gradient;
use vrparity::calibration::{resolve_ambiguities, CalibrationConfig, CalibrationSession};
use vrparity::camera::GrayImage;
use vrparity::geometry::{yaw_of, Pose};
use vrparity::synth::rig::look_at;
use vrparity::synth::session::{Scenario, SimSession};
use vrparity::vision::{estimate_pose, FrameProcessor};

fn yaw_error_deg(world_from_camera: &Pose, camera_from_marker: &Pose, truth: &Pose) -> f64 {
    let est = *world_from_camera * *camera_from_marker;
    yaw_of(&(est.rotation * truth.rotation.inverse()))
        .unwrap()
        .to_degrees()
}

fn stats(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (m, s)
}

/// Corner errors (detected − analytic, px) of one marker over the run: all of
/// them, and each session's mean per coordinate (the part its frames repeat),
/// with the marker's width and edge sharpness per frame.
#[derive(Default)]
struct CornerErrors {
    sum_sq: f64,
    coordinates: usize,
    repeated_sq: f64,
    repeated_n: usize,
    session_sum: [f64; 8],
    session_frames: usize,
    widths_px: Vec<f64>,
    sharpness: Vec<f64>,
}

impl CornerErrors {
    fn add(&mut self, detected: &[Vector2<f64>; 4], analytic: &[Vector2<f64>; 4], sharpness: f64) {
        for e in 0..4 {
            let d = detected[e] - analytic[e];
            self.sum_sq += d.norm_squared();
            self.coordinates += 2;
            self.session_sum[2 * e] += d.x;
            self.session_sum[2 * e + 1] += d.y;
        }
        self.session_frames += 1;
        self.widths_px.push((analytic[1] - analytic[0]).norm());
        self.sharpness.push(sharpness);
    }

    /// A session's mean offsets count once it has two frames or more.
    fn end_session(&mut self) {
        if self.session_frames >= 2 {
            for v in self.session_sum {
                self.repeated_sq += (v / self.session_frames as f64).powi(2);
                self.repeated_n += 1;
            }
        }
        self.session_sum = [0.0; 8];
        self.session_frames = 0;
    }

    /// RMS per coordinate of all the errors, and of the session means.
    fn rms_px(&self) -> (f64, f64) {
        (
            (self.sum_sq / self.coordinates.max(1) as f64).sqrt(),
            (self.repeated_sq / self.repeated_n.max(1) as f64).sqrt(),
        )
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sessions: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let scenario: Scenario = args
        .get(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(Scenario::Still);
    let width: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1280);
    // BIAS_HEIGHT, BIAS_BLUR, BIAS_NOISE: the frame height (default 16:9) and
    // (BIAS_EDGE_ONLY, set: no model fit of small markers; see below)
    // the scene's blur σ (px) and noise σ (grey levels), as the coverage test varies them.
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let height = env("BIAS_HEIGHT").map_or(width * 9 / 16, |h| h as u32);
    let frames = 5;
    // The head marker's corner errors, and the table marker's (15 cm, flat on the table).
    let (mut head_corners, mut table_corners) = (CornerErrors::default(), CornerErrors::default());
    let (mut detected, mut analytic, mut session_means) = (vec![], vec![], vec![]);
    // The error of the solution nearer the truth: what a perfect choice gives.
    let (mut oracle, mut oracle_session_means) = (vec![], vec![]);
    let (mut wrong, mut wrong_analytic, mut total, mut missed) = (0, 0, 0, 0);
    let mut alt_available = 0;
    let (mut resolved_errors, mut resolved_wrong) = (vec![], 0);
    // (squared yaw error, model yaw variance per px², residual Σ², dof) per frame.
    let (mut model_head, mut model_table) = (vec![], vec![]);
    // Corner offsets (detected − analytic) along and across each edge.
    let mut along = [0.0f64; 4];
    let mut across = [0.0f64; 4];
    for k in 0..sessions {
        let mut rng = rand::rngs::StdRng::seed_from_u64(0xb1a5 ^ k);
        let mut sim = SimSession::new(scenario, width, height, 7000 + k).unwrap();
        if let Some(b) = env("BIAS_BLUR") {
            sim.scene.blur_sigma_px = b;
        }
        if let Some(n) = env("BIAS_NOISE") {
            sim.scene.noise_sigma = n;
        }
        let eye = Vector3::new(
            rng.gen_range(-0.4..0.4),
            rng.gen_range(1.0..1.4),
            rng.gen_range(-2.3..-1.7),
        );
        let target = Vector3::new(rng.gen_range(-0.1..0.1), 1.1, 0.3);
        sim.rig.world_from_camera = look_at(eye, target);
        sim.scene.world_from_camera = sim.rig.world_from_camera;
        let c = sim.rig.config.clone();
        let mut processor = FrameProcessor::new(
            sim.dictionary,
            sim.scene.intrinsics,
            c.table_marker,
            c.head_marker,
        )
        .unwrap();
        // BIAS_EDGE_ONLY: the edge refinement alone (no model fit of small markers).
        processor
            .detector_mut()
            .set_model_refinement(std::env::var("BIAS_EDGE_ONLY").is_err());
        let mut image = GrayImage::new(width, height);
        let mut session = CalibrationSession::new(CalibrationConfig {
            sample_count: frames + 1,
            ..c.clone()
        });
        session.begin().unwrap();
        let mut truths = vec![];
        let mut this_session = vec![];
        let mut this_oracle = vec![];
        for i in 0..frames {
            let ts = sim.render_frame(i, &mut image);
            for t in [ts - 10_000, ts, ts + 10_000] {
                let vr = sim.vr_pose(t);
                session
                    .feed_vr_pose(t, vr.world_from_rig, vr.rig_from_center_eye)
                    .unwrap();
            }
            let truth = sim.scene.markers[1].world_from_marker;
            let cam = sim.scene.world_from_camera;
            let truth_cam = sim.scene.camera_from_marker(1);
            let corners_true = sim.scene.marker_corners_px(1).unwrap();
            let obs = processor.process(&image).unwrap();
            total += 1;
            let Some(head) = obs.head else {
                missed += 1;
                continue;
            };
            if let Ok((t, h)) = obs.sample_poses() {
                if session.feed_marker_poses(ts, t, h).is_ok() {
                    truths.push(truth_cam);
                }
            }
            let e = yaw_error_deg(&cam, &head.camera_from_marker, &truth);
            detected.push(e);
            this_session.push(e);
            let mut nearer = head.camera_from_marker;
            if let Some(alt) = head.alternative_camera_from_marker {
                alt_available += 1;
                if alt.angle_to(&truth_cam) < head.camera_from_marker.angle_to(&truth_cam) {
                    wrong += 1;
                    nearer = alt;
                }
            }
            let eo = yaw_error_deg(&cam, &nearer, &truth);
            // The model's variance of that yaw, per px² of corner noise.
            let noise = if nearer == head.camera_from_marker {
                head.noise
            } else {
                head.alternative_noise
            };
            if let Some(nz) = noise {
                let r = cam.rotation.to_rotation_matrix();
                let world = (cam * nearer).rotation.to_rotation_matrix();
                let g = yaw_gradient(world.matrix());
                let c: nalgebra::Matrix3<f64> =
                    nz.covariance_per_px2.fixed_view::<3, 3>(0, 0).into();
                let cw = r.matrix() * c * r.matrix().transpose();
                model_head.push((
                    eo.to_radians().powi(2),
                    g.dot(&(cw * g)),
                    nz.residual_sum_sq_px2,
                    nz.residual_dof,
                ));
            }
            if let (Some(table), Some(tn)) = (obs.table, obs.table.and_then(|t| t.noise)) {
                let tt = sim.scene.camera_from_marker(0);
                // The camera's world yaw error from the table marker's rotation error.
                let err =
                    yaw_of(&(tt.rotation * table.camera_from_marker.rotation.inverse())).unwrap();
                let world = tt.rotation.to_rotation_matrix();
                let g = yaw_gradient(world.matrix());
                let c: nalgebra::Matrix3<f64> =
                    tn.covariance_per_px2.fixed_view::<3, 3>(0, 0).into();
                let _ = g;
                // Rotation error about the camera's vertical, through the table's covariance.
                let gv = nalgebra::Vector3::y();
                model_table.push((
                    err.powi(2),
                    gv.dot(&(c * gv)),
                    tn.residual_sum_sq_px2,
                    tn.residual_dof,
                ));
            }
            oracle.push(eo);
            this_oracle.push(eo);
            let exact =
                estimate_pose(&corners_true, c.head_marker.size_m, &sim.scene.intrinsics).unwrap();
            analytic.push(yaw_error_deg(&cam, &exact.camera_from_marker, &truth));
            if let Some(alt) = exact.alternative_camera_from_marker {
                if alt.angle_to(&truth_cam) < exact.camera_from_marker.angle_to(&truth_cam) {
                    wrong_analytic += 1;
                }
            }
            let m = obs
                .markers
                .iter()
                .find(|m| m.detection.id == c.head_marker.id)
                .unwrap();
            head_corners.add(
                &m.detection.corners_px,
                &corners_true,
                m.detection.edge_sharpness,
            );
            if let (Some(tm), Some(tc)) = (
                obs.markers
                    .iter()
                    .find(|m| m.detection.id == c.table_marker.id),
                sim.scene.marker_corners_px(0),
            ) {
                table_corners.add(&tm.detection.corners_px, &tc, tm.detection.edge_sharpness);
            }
            for e in 0..4 {
                let (a, b) = (corners_true[e], corners_true[(e + 1) % 4]);
                let dir = (b - a).normalize();
                let normal = Vector2::new(-dir.y, dir.x);
                let d = m.detection.corners_px[e] - a;
                along[e] += d.dot(&dir);
                across[e] += d.dot(&normal);
            }
        }
        // The calibration's choice between the planar solutions, per sample.
        let samples = session.samples();
        if samples.len() == truths.len() && !samples.is_empty() {
            let resolved = resolve_ambiguities(&c, samples).unwrap();
            for (r, t) in resolved.iter().zip(&truths) {
                let e = yaw_error_deg(
                    &sim.scene.world_from_camera,
                    &r.camera_from_head_marker,
                    &(sim.scene.world_from_camera * *t),
                );
                resolved_errors.push(e);
                let alt_nearer = samples
                    .iter()
                    .find(|s| s.timestamp_us == r.timestamp_us)
                    .and_then(|s| {
                        let other = if s
                            .camera_from_head_marker
                            .angle_to(&r.camera_from_head_marker)
                            < 1e-12
                        {
                            s.camera_from_head_marker_alt?
                        } else {
                            s.camera_from_head_marker
                        };
                        Some(other.angle_to(t) < r.camera_from_head_marker.angle_to(t))
                    });
                if alt_nearer == Some(true) {
                    resolved_wrong += 1;
                }
                if std::env::var("BIAS_VERBOSE").is_ok() {
                    let s = samples
                        .iter()
                        .find(|s| s.timestamp_us == r.timestamp_us)
                        .unwrap();
                    eprintln!(
                        "session {k}: yaw error {e:+.2}° wrong {alt_nearer:?} reprojection {:?} noise {:?}",
                        s.detection.head_reprojection_px,
                        s.head_noise.map(|n| n.residual_sum_sq_px2)
                    );
                }
            }
        }
        head_corners.end_session();
        table_corners.end_session();
        if !this_session.is_empty() {
            session_means.push(stats(&this_session).0);
            oracle_session_means.push(stats(&this_oracle).0);
        }
    }
    let n = detected.len() as f64;
    let (m, s) = stats(&detected);
    let (ma, sa) = stats(&analytic);
    let (ms, ss) = stats(&session_means);
    println!(
        "{} {}x{}: {} sessions, {} of {} frames with a head pose ({} missed)",
        scenario.name(),
        width,
        height,
        sessions,
        detected.len(),
        total,
        missed
    );
    println!(
        "world yaw error of the head marker, detected corners: mean {m:+.4}° (± {:.4}° s.e.), sd {s:.4}°",
        s / n.sqrt()
    );
    println!(
        "  per-session mean: mean {ms:+.4}° (± {:.4}° s.e.), sd {ss:.4}°",
        ss / (session_means.len() as f64).sqrt()
    );
    let (mo, so) = stats(&oracle);
    let (mos, sos) = stats(&oracle_session_means);
    println!(
        "nearer solution: mean {mo:+.4}° (± {:.4}°), sd {so:.4}°; per-session mean {mos:+.4}° \
         (± {:.4}°), sd {sos:.4}° (independent frames would give {:.4}°)",
        so / n.sqrt(),
        sos / (oracle_session_means.len() as f64).sqrt(),
        so / (frames as f64).sqrt()
    );
    println!(
        "world yaw error, analytic corners: mean {ma:+.4}° (± {:.4}°), sd {sa:.4}°",
        sa / n.sqrt()
    );
    println!(
        "kept solution further from the truth than the alternative: {wrong} of {alt_available} \
         frames with an alternative (analytic corners: {wrong_analytic})"
    );
    let (mr, sr) = stats(&resolved_errors);
    println!(
        "calibration's choice: {resolved_wrong} of {} samples kept the solution further from the truth; \
         yaw error mean {mr:+.4}°, sd {sr:.4}°",
        resolved_errors.len()
    );
    for (name, m) in [("head", &model_head), ("table", &model_table)] {
        let sigma2 = m.iter().map(|x| x.2).sum::<f64>() / m.iter().map(|x| x.3).sum::<f64>();
        let err2 = m.iter().map(|x| x.0).sum::<f64>() / m.len() as f64;
        let var = m.iter().map(|x| x.1).sum::<f64>() / m.len() as f64 * sigma2;
        println!(
            "{name} marker: pooled corner σ {:.4} px; yaw RMS error {:.4}° vs model {:.4}°: (error/model)² = {:.1}",
            sigma2.sqrt(),
            err2.sqrt().to_degrees(),
            var.sqrt().to_degrees(),
            err2 / var
        );
    }
    let (head_rms, head_repeated) = head_corners.rms_px();
    println!(
        "edge sharpness (median over frames) {:.4}",
        median(head_corners.sharpness)
    );
    println!(
        "head marker {:.1} px wide (median); corner error RMS per coordinate {head_rms:.4} px, \
         of it repeated in a session's frames (RMS of the session means) {head_repeated:.4} px",
        median(head_corners.widths_px),
    );
    let (table_rms, table_repeated) = table_corners.rms_px();
    println!(
        "table marker {:.1} px wide (median), sharpness {:.4}; corner error RMS per coordinate \
         {table_rms:.4} px, repeated {table_repeated:.4} px",
        median(table_corners.widths_px),
        median(table_corners.sharpness),
    );
    for e in 0..4 {
        println!(
            "corner {e}: mean offset along edge {e}->{} {:+.3} px, across {:+.3} px",
            (e + 1) % 4,
            along[e] / n,
            across[e] / n
        );
    }
}
