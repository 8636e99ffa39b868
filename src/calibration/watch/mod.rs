//! The drift watch (issue 17): after a calibration, every frame with the head
//! marker checks the real head marker against the virtual one under the
//! calibrated rig, and a sequential test ([`super::change`]) says when the
//! alignment has shifted — fast for a real shift, and (by its false-alarm
//! rate) practically never for noise.
//!
//! Three streams, each a 6-vector `[rotation; translation]` with the error
//! model's covariance (issue 13; the head marker's depth is 20–40× noisier
//! than its lateral position):
//!
//! - **A**, the head residual through the table marker seen in the frame
//!   (DESIGN §2): the camera's pose cancels out.
//! - **B**, the head residual through the *reference* table pose (the mean
//!   over the calibration): it assumes the camera has not moved, and works
//!   when the table marker is hidden.
//! - **T**, the table marker in the camera frame against its reference.
//!
//! What each event does to them tells the events apart:
//!
//! | event | A | B | T |
//! |---|---|---|---|
//! | VR tracking jump / recenter (the virtual head jumps) | shifts | shifts | still |
//! | camera moved (both markers jump in the camera frame) | still | shifts | shifts |
//! | table moved (the real head keeps its path, the table marker not) | shifts | still | shifts |
//!
//! A camera move leaves the alignment right (the camera's pose cancels out):
//! the watch takes the new table pose as its reference and goes on. A
//! tracking jump or a moved table breaks it: the watch latches `Drifted`
//! until a new calibration starts a new watch.
//!
//! The watch tests the rig the calibration produced, whether or not the host
//! has applied it yet: a recenter shows as a jump of the head's pose in the
//! tracking space (`rig_from_center_eye`), which is what the runtimes do.

use super::ambiguity::{delta_chi2, MAX_ALTERNATIVE_DELTA_CHI2};
use super::change::{Baseline, ShiftTest};
mod baseline;
mod decide;

use super::uncertainty::{head_marker_residual, CornerNoise, MarkerPoseNoise, PoseCovariance};
pub use super::watch_pairing::{pair, Pairing};
pub use super::watch_types::{
    Detection, DriftKind, WatchFrame, WatchInput, WatchSettings, WatchSkips, WatchState,
    WatchStatus,
};
use super::{CalibrationConfig, CalibrationError, ObservedPose, Sample, SampleDetection};
use crate::geometry::Pose;
use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};

#[derive(Debug, Clone, Copy)]
struct LearnFrame {
    rig_from_center_eye: Pose,
    table: Pose,
    head: Pose,
    table_noise: MarkerPoseNoise,
    head_noise: MarkerPoseNoise,
    /// The head marker's other planar solution: the baselines choose between
    /// the two as the watched frames do (see [`DriftWatch::arm`]).
    head_alternative: Option<(Pose, MarkerPoseNoise)>,
    /// The table marker's, with the RMS reprojection errors `[best, alternative]`
    /// that say whether the corners admit it.
    table_alternative: Option<(Pose, MarkerPoseNoise, [f64; 2])>,
}

#[derive(Debug, Clone)]
struct Armed {
    noise: CornerNoise,
    kappa_head: f64,
    kappa_table: f64,
    camera_from_table_ref: Pose,
    head_a: ShiftTest,
    head_b: ShiftTest,
    table: ShiftTest,
    /// Frames since the table stream alarmed with no head stream alarming.
    table_alarm_frames: Option<usize>,
}

/// The watch over one calibration. Allocates at construction only.
#[derive(Debug, Clone)]
pub struct DriftWatch {
    config: CalibrationConfig,
    world_from_rig: Pose,
    settings: WatchSettings,
    state: WatchState,
    learning: Vec<LearnFrame>,
    armed: Option<Armed>,
    frames_tested: u64,
    skipped: WatchSkips,
    last_frame: Option<WatchFrame>,
    detection: Option<Detection>,
    detections: u32,
    /// The table stream's statistic below which it counts as still (χ²₆'s
    /// upper 1 % quantile): B alone then says the VR tracking jumped.
    table_quiet: f64,
    /// Above this (χ²₆'s upper 0.1 % quantile) it counts as moving.
    table_stirred: f64,
}

/// `[ω; δt]` of `a` relative to `reference`: `a = (exp(ω)·R_ref, t_ref + δt)`.
fn perturbation(a: &Pose, reference: &Pose) -> Vector6<f64> {
    let w = (a.rotation * reference.rotation.inverse()).scaled_axis();
    let t = a.translation - reference.translation;
    Vector6::new(w.x, w.y, w.z, t.x, t.y, t.z)
}

/// The inverse of [`perturbation`]: `reference` moved by `[ω; δt]`.
fn apply(v: &Vector6<f64>, reference: &Pose) -> Pose {
    let w = Vector3::new(v[0], v[1], v[2]);
    let t = Vector3::new(v[3], v[4], v[5]);
    Pose::new(
        UnitQuaternion::from_scaled_axis(w) * reference.rotation,
        reference.translation + t,
    )
}

pub(crate) fn floor(mm: f64, deg: f64) -> Matrix6<f64> {
    let (r, p) = (deg.to_radians().powi(2), (mm * 1e-3).powi(2));
    Matrix6::from_diagonal(&Vector6::new(r, r, r, p, p, p))
}

fn norms(v: &Vector6<f64>) -> (f64, f64) {
    (
        v.fixed_rows::<3>(3).norm() * 1e3,
        v.fixed_rows::<3>(0).norm().to_degrees(),
    )
}

/// A marker pose with no error of its own (the reference table pose of stream B).
const EXACT: MarkerPoseNoise = MarkerPoseNoise {
    covariance_per_px2: Matrix6::new(
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    ),
    residual_sum_sq_px2: 0.0,
    residual_dof: 2.0,
    residuals_px: [0.0; 8],
    repeated_sigma_px: 0.0,
};

impl DriftWatch {
    /// A watch over `world_from_rig` that learns its baselines from its first
    /// [`WatchSettings::learn_frames`] frames (a loaded calibration).
    pub fn new(
        config: CalibrationConfig,
        world_from_rig: Pose,
        settings: WatchSettings,
    ) -> Result<Self, CalibrationError> {
        settings
            .test
            .validate()
            .map_err(CalibrationError::InvalidConfig)?;
        for (name, v) in [
            ("head_rotation_inflation", settings.head_rotation_inflation),
            (
                "table_rotation_inflation",
                settings.table_rotation_inflation,
            ),
        ] {
            if !(v.is_finite() && v >= 1.0) {
                return Err(CalibrationError::InvalidConfig(format!(
                    "watch {name} {v} must be at least 1"
                )));
            }
        }
        if settings.learn_frames < 6 || settings.learn_frames > super::MAX_SAMPLE_COUNT {
            return Err(CalibrationError::InvalidConfig(format!(
                "watch learn_frames {} must be between 6 and {}",
                settings.learn_frames,
                super::MAX_SAMPLE_COUNT
            )));
        }
        Ok(DriftWatch {
            config,
            world_from_rig,
            settings,
            state: WatchState::Learning,
            learning: Vec::with_capacity(settings.learn_frames.max(super::MAX_SAMPLE_COUNT)),
            armed: None,
            frames_tested: 0,
            skipped: WatchSkips::default(),
            last_frame: None,
            detection: None,
            detections: 0,
            table_quiet: super::change::chi2_upper_quantile(super::change::DOF, 0.01),
            table_stirred: super::change::chi2_upper_quantile(super::change::DOF, 1e-3),
        })
    }

    /// A watch over a calibration's result that takes its baselines from the
    /// calibration's samples (those with an error model); with fewer than
    /// `learn_frames` of them it goes on learning from the watched frames.
    pub fn from_calibration(
        config: CalibrationConfig,
        world_from_rig: Pose,
        samples: &[Sample],
        settings: WatchSettings,
    ) -> Result<Self, CalibrationError> {
        let mut w = DriftWatch::new(config, world_from_rig, settings)?;
        let widen = |n: MarkerPoseNoise| widen_rotation(n, settings.table_rotation_inflation);
        for s in samples {
            if let (Some(tn), Some(hn)) = (s.table_noise.map(widen), s.head_noise) {
                w.learning.push(LearnFrame {
                    rig_from_center_eye: s.rig_from_center_eye,
                    table: s.camera_from_table_marker,
                    head: s.camera_from_head_marker,
                    table_noise: tn,
                    head_noise: hn,
                    head_alternative: s.camera_from_head_marker_alt.zip(s.head_noise_alt),
                    table_alternative: s
                        .camera_from_table_marker_alt
                        .zip(s.table_noise_alt.map(widen))
                        .map(|(p, n)| (p, n, s.detection.table_reprojection_px)),
                });
            }
        }
        if w.learning.len() >= settings.learn_frames {
            w.arm()?;
        }
        Ok(w)
    }

    pub fn state(&self) -> WatchState {
        self.state
    }

    pub fn world_from_rig(&self) -> &Pose {
        &self.world_from_rig
    }

    /// Frames (with both markers) still needed before testing starts.
    pub fn learning_frames_needed(&self) -> usize {
        if self.armed.is_some() {
            0
        } else {
            self.settings
                .learn_frames
                .saturating_sub(self.learning.len())
        }
    }

    /// The alarm threshold of the tests (χ²₆).
    pub fn threshold(&self) -> f64 {
        self.settings.test.threshold()
    }

    pub fn status(&self) -> WatchStatus {
        let current = self.armed.as_ref().and_then(|a| {
            let s = if a.head_a.len() >= a.head_b.len() / 2 {
                &a.head_a
            } else {
                &a.head_b
            };
            (!s.is_empty()).then(|| norms(&s.robust_shift(10)))
        });
        WatchStatus {
            state: self.state,
            frames_tested: self.frames_tested,
            skipped: self.skipped,
            last_frame: self.last_frame,
            current_offset_mm: current.map(|c| c.0),
            current_offset_deg: current.map(|c| c.1),
            detection: self.detection,
            detections: self.detections,
        }
    }

    /// Tests one frame. Returns what it made of it (`None`: skipped, counted
    /// in [`WatchStatus::skipped`]) and a detection when this frame made one.
    pub fn observe(
        &mut self,
        input: &WatchInput,
    ) -> Result<(Option<WatchFrame>, Option<Detection>), CalibrationError> {
        let finite =
            |o: &ObservedPose| o.best.is_finite() && o.alternative.is_none_or(|a| a.is_finite());
        if !finite(&input.head)
            || !input.table.as_ref().is_none_or(finite)
            || !input.rig_from_center_eye.is_finite()
        {
            return Err(CalibrationError::InvalidInput(
                "watch: a marker or VR pose contains NaN or infinity".into(),
            ));
        }
        let g = &self.config.gates;
        if input
            .head_speed
            .is_some_and(|(v, w)| v > g.max_head_speed_m_s || w > g.max_head_angular_speed_deg_s)
        {
            self.skipped.head_moving += 1;
            return Ok((None, None));
        }
        let Some(head_noise) = input.head.noise else {
            self.skipped.no_error_model += 1;
            return Ok((None, None));
        };
        let widen = |n: MarkerPoseNoise| widen_rotation(n, self.settings.table_rotation_inflation);
        let table = input.table.map(|t| ObservedPose {
            noise: t.noise.map(widen),
            alternative_noise: t.alternative_noise.map(widen),
            ..t
        });
        let table = table.and_then(|t| t.noise.map(|n| (t, n)));
        if self.armed.is_none() {
            match table {
                Some((t, tn)) => {
                    self.learning.push(LearnFrame {
                        rig_from_center_eye: input.rig_from_center_eye,
                        table: t.best,
                        head: input.head.best,
                        table_noise: tn,
                        head_noise,
                        head_alternative: input.head.alternative.zip(input.head.alternative_noise),
                        table_alternative: t.alternative.zip(t.alternative_noise).map(|(p, n)| {
                            (
                                p,
                                n,
                                [t.reprojection_error_px, t.alternative_reprojection_error_px],
                            )
                        }),
                    });
                    if self.learning.len() >= self.settings.learn_frames {
                        self.arm()?;
                    }
                }
                None => self.skipped.no_table_reference += 1,
            }
            return Ok((None, None));
        }
        let frame = self.test(input, head_noise, table);
        let Some(frame) = frame else {
            self.skipped.degenerate += 1;
            return Ok((None, None));
        };
        self.frames_tested += 1;
        self.last_frame = Some(frame);
        let detection = if self.state == WatchState::Watching {
            self.decide(frame.timestamp_us, table.is_some())
        } else {
            None
        };
        if let Some(d) = detection {
            self.detection = Some(d);
            self.detections += 1;
        }
        Ok((Some(frame), detection))
    }

    fn sample(
        &self,
        rig_from_center_eye: Pose,
        table: Pose,
        head: Pose,
        table_noise: MarkerPoseNoise,
        head_noise: MarkerPoseNoise,
    ) -> Sample {
        Sample {
            timestamp_us: 0,
            camera_from_table_marker: table,
            camera_from_head_marker: head,
            camera_from_table_marker_alt: None,
            camera_from_head_marker_alt: None,
            world_from_rig: self.world_from_rig,
            rig_from_center_eye,
            table_noise: Some(table_noise),
            head_noise: Some(head_noise),
            table_noise_alt: None,
            head_noise_alt: None,
            detection: SampleDetection::default(),
        }
    }

    /// Feeds the three streams with one frame.
    fn test(
        &mut self,
        input: &WatchInput,
        head_noise: MarkerPoseNoise,
        table: Option<(ObservedPose, MarkerPoseNoise)>,
    ) -> Option<WatchFrame> {
        let armed = self.armed.as_ref()?;
        let (noise, kh, kt) = (armed.noise, armed.kappa_head, armed.kappa_table);
        let reference = armed.camera_from_table_ref;
        // An ambiguous marker: the planar solution nearer the baseline (a flip
        // is an outlier of the detector, not a shift of the rig).
        let heads = [
            Some((input.head.best, head_noise)),
            input.head.alternative.zip(input.head.alternative_noise),
        ];
        let residual = |table: Pose, table_noise: MarkerPoseNoise, baseline: &Baseline| {
            heads
                .iter()
                .flatten()
                .filter_map(|&(h, hn)| {
                    let s = self.sample(input.rig_from_center_eye, table, h, table_noise, hn);
                    let r = head_marker_residual(&self.config, &s, &self.world_from_rig, &noise)?;
                    let v = stack(&r.rotation_rad, &r.position_m);
                    let cov =
                        inflate_rotation(&r.covariance, self.settings.head_rotation_inflation) * kh;
                    let d = v - baseline.mean;
                    let m2 = d.dot(&cov.cholesky()?.solve(&d));
                    Some((m2, v, cov))
                })
                .min_by(|x, y| x.0.total_cmp(&y.0))
        };
        let table_choice = table.and_then(|(t, tn)| {
            // The large table marker's alternative only when its corners admit
            // it (as the learning frames admit it): otherwise, after a camera
            // move, the solution nearer the old reference could be the wrong one.
            let errors = [t.reprojection_error_px, t.alternative_reprojection_error_px];
            let alt = t
                .alternative
                .zip(t.alternative_noise)
                .filter(|_| admits_alternative(errors, noise.table_sigma_px));
            [Some((t.best, tn)), alt]
                .into_iter()
                .flatten()
                .map(|(p, n)| {
                    let cov = n.covariance_per_px2 * noise.table_sigma_px.powi(2) * kt;
                    let v = perturbation(&p, &reference);
                    let m2 = cov
                        .cholesky()
                        .map_or(f64::INFINITY, |c| v.dot(&c.solve(&v)));
                    (m2, p, n, v, cov)
                })
                .min_by(|x, y| x.0.total_cmp(&y.0))
        });
        let b = residual(reference, EXACT, armed.head_b.baseline());
        let a = table_choice.and_then(|(_, p, n, _, _)| residual(p, n, armed.head_a.baseline()));
        let ts = input.timestamp_us;
        let armed = self.armed.as_mut()?;
        if let Some((_, _, _, v, cov)) = table_choice {
            armed.table.push(ts, &v, &cov);
        }
        let b = b.and_then(|(_, v, cov)| Some((armed.head_b.push(ts, &v, &cov)?, v)));
        let a = a.and_then(|(_, v, cov)| Some((armed.head_a.push(ts, &v, &cov)?, v)));
        // The frame's report: stream A when the table is seen (and its
        // covariance held), else B; m² as the test weighed it (capped).
        let (stream, (m2, v)) = match a {
            Some(a) => (&armed.head_a, a),
            None => (&armed.head_b, b?),
        };
        let (mm, deg) = norms(&(v - stream.baseline().mean));
        Some(WatchFrame {
            timestamp_us: ts,
            table_seen: a.is_some(),
            residual_mm: mm,
            residual_deg: deg,
            mahalanobis_sq: m2,
            statistic: stream.best().map_or(0.0, |e| e.statistic),
        })
    }
}
/// Whether a table marker's other planar solution is a candidate, in the
/// learning frames and the watched ones alike: its corners reproject within
/// the calibration's Δχ² of the best's (at the pooled corner noise), as the
/// calibration admits it ([`super::ambiguity`]; with the errors unknown, a pose
/// fed from outside, consistency alone decides there and here). The detector's
/// `ambiguous` flag, a ratio of errors, missed the flips of a face-on 15 cm
/// marker at 640×480 and 0.2 px noise, whose wrong solution wins by noise.
fn admits_alternative(reprojection_px: [f64; 2], sigma_px: f64) -> bool {
    delta_chi2(reprojection_px, Some(sigma_px)) <= MAX_ALTERNATIVE_DELTA_CHI2
}

/// A marker pose's noise with its rotation variance multiplied by `factor`
/// (see [`inflate_rotation`]).
fn widen_rotation(noise: MarkerPoseNoise, factor: f64) -> MarkerPoseNoise {
    MarkerPoseNoise {
        covariance_per_px2: inflate_rotation(&noise.covariance_per_px2, factor),
        ..noise
    }
}

/// `covariance` with its rotation rows and columns scaled so that the
/// rotation variances grow by `factor`.
fn inflate_rotation(covariance: &PoseCovariance, factor: f64) -> PoseCovariance {
    let s = factor.max(1.0).sqrt();
    let d = Matrix6::from_diagonal(&Vector6::new(s, s, s, 1.0, 1.0, 1.0));
    d * covariance * d
}

fn stack(rotation: &Vector3<f64>, position: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(
        rotation.x, rotation.y, rotation.z, position.x, position.y, position.z,
    )
}
