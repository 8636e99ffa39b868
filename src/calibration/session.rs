//! A calibration session (DESIGN §5, issue 4): buffers VR poses, pairs each
//! observation with the VR pose interpolated at its capture time, gates the
//! samples, and stops once the estimate has converged.
//!
//! States: `Idle → Collecting → Converged | Finished | Failed | Cancelled`.
//! `Converged` only when the standard errors met the targets; `Finished`
//! when a result exists without that precision (at the sample limit, or the
//! recording ended), with the reason in [`SessionStatus::finish_reason`].
//! The last result stays available while a new calibration runs and is
//! replaced only by a newer one.

use super::gating::{Rejection, RejectionCounts};
use super::level::{AccelSample, GravityAccumulator, LevelReport, LevelScratch};
use super::persist::SavedCalibration;
use super::{
    CalibrationConfig, CalibrationError, CalibrationResult, CalibrationScratch, ObservedPose,
    Sample, SampleDetection,
};
use crate::geometry::Pose;
use serde::Serialize;
use std::collections::VecDeque;

/// VR poses kept for interpolation: 10 s at 120 Hz.
const VR_BUFFER_LEN: usize = 1200;
/// Observations waiting for a VR pose newer than them.
const PENDING_LEN: usize = 64;
/// Two VR poses further apart than this are not interpolated between (µs).
const MAX_VR_GAP_US: i64 = 100_000;
/// At the sample limit, a result whose standard errors are within this factor of
/// the targets is still accepted (with `precision_not_reached`); beyond it the
/// calibration fails as "spread too large".
const ACCEPT_FACTOR: f64 = 4.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SessionState {
    Idle,
    Collecting,
    Converged,
    Failed,
    Cancelled,
    /// A result, but its standard errors did not reach the targets (or there
    /// were too few samples to have any): see [`FinishReason`].
    Finished,
}

/// Why a calibration ended with a result that is not `Converged`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FinishReason {
    /// `sample_count` samples were collected before the precision was reached.
    SampleLimit,
    /// The recording (or the caller) ended collection before the precision was reached.
    EndedWithRecording,
}

/// Why a calibration failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureReason {
    /// Most frames did not show both markers.
    MarkersNotSeen,
    /// Most frames with both markers were taken while the head moved too fast.
    HeadMoving,
    /// The samples disagree too much for the targets (bad marker size or offset, a moving table).
    SpreadTooLarge,
    /// Not enough samples before the timeout, for no single dominant reason.
    Timeout,
    /// The samples do not determine a correction (degenerate geometry).
    Degenerate,
}

/// What the user could do to help the calibration along, for the host to show.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Hint {
    /// Most recent frames miss a marker: face the camera, clear the line of sight.
    ShowMarkers,
    /// The head moves too fast to be used: hold still for a moment.
    HoldStill,
    /// The yaw is what is still imprecise and the head has hardly moved: a slow step
    /// towards (or away from) the camera makes it observable from the head's path.
    StepTowardsCamera,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionStatus {
    pub state: SessionState,
    /// 0–1 while collecting: the larger of the sample fraction and the precision reached.
    pub progress: f64,
    pub observations_received: u64,
    pub samples_collected: usize,
    /// Observations outside the buffered VR poses' time span (or in a gap of them).
    pub samples_without_vr_pose: u64,
    /// Frames rejected, by reason (the VR-span case is `samples_without_vr_pose`).
    pub rejected: RejectionCounts,
    pub failure_reason: Option<FailureReason>,
    /// Set when the state is `Finished`.
    pub finish_reason: Option<FinishReason>,
    /// A sentence for people, naming the reason.
    pub failure: Option<String>,
    /// Latest standard errors while collecting (mm, deg), once computable.
    pub position_std_error_mm: Option<f64>,
    pub yaw_std_error_deg: Option<f64>,
    /// Their 95 % half-widths (Student-t with the effective degrees of freedom).
    pub position_ci95_mm: Option<f64>,
    pub yaw_ci95_deg: Option<f64>,
    /// While collecting: the most useful thing the user could do now, if any.
    pub hint: Option<Hint>,
}

/// The VR tracking at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrPose {
    pub timestamp_us: i64,
    pub world_from_rig: Pose,
    pub rig_from_center_eye: Pose,
}

impl VrPose {
    /// Lerp positions, slerp rotations, at `t` between `a` and `b`.
    fn interpolate(a: &VrPose, b: &VrPose, timestamp_us: i64) -> VrPose {
        // Widened: timestamps span the whole i64 range, their differences do not fit it.
        let span = (i128::from(b.timestamp_us) - i128::from(a.timestamp_us)) as f64;
        let s = if span > 0.0 {
            (i128::from(timestamp_us) - i128::from(a.timestamp_us)) as f64 / span
        } else {
            0.0
        };
        let lerp = |p: &Pose, q: &Pose| {
            Pose::new(
                p.rotation.slerp(&q.rotation, s),
                p.translation.lerp(&q.translation, s),
            )
        };
        VrPose {
            timestamp_us,
            world_from_rig: lerp(&a.world_from_rig, &b.world_from_rig),
            rig_from_center_eye: lerp(&a.rig_from_center_eye, &b.rig_from_center_eye),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Observation {
    timestamp_us: i64,
    table: ObservedPose,
    head: ObservedPose,
}

#[derive(Debug, Clone)]
pub struct CalibrationSession {
    config: CalibrationConfig,
    state: SessionState,
    vr_poses: VecDeque<VrPose>,
    pending: VecDeque<Observation>,
    samples: Vec<Sample>,
    observations_received: u64,
    samples_without_vr_pose: u64,
    rejected: RejectionCounts,
    /// First timestamp seen after `begin`: the timeout runs from it.
    started_us: Option<i64>,
    latest: Option<CalibrationResult>,
    result: Option<CalibrationResult>,
    failure_reason: Option<FailureReason>,
    finish_reason: Option<FinishReason>,
    failure: Option<String>,
    /// Accelerometer readings (camera frame) for the level check.
    gravity: GravityAccumulator,
    /// Buffers of the convergence checks (calibration, level check), grown to
    /// the sample limit at `begin`: a check allocates nothing.
    scratch: CalibrationScratch,
    level_scratch: LevelScratch,
}

impl CalibrationSession {
    pub fn new(config: CalibrationConfig) -> Self {
        CalibrationSession {
            config,
            state: SessionState::Idle,
            vr_poses: VecDeque::with_capacity(VR_BUFFER_LEN),
            pending: VecDeque::with_capacity(PENDING_LEN),
            samples: Vec::new(),
            observations_received: 0,
            samples_without_vr_pose: 0,
            rejected: RejectionCounts::default(),
            started_us: None,
            latest: None,
            result: None,
            failure_reason: None,
            finish_reason: None,
            failure: None,
            gravity: GravityAccumulator::new(),
            scratch: CalibrationScratch::default(),
            level_scratch: LevelScratch::default(),
        }
    }

    pub fn config(&self) -> &CalibrationConfig {
        &self.config
    }

    /// The state alone (what [`Self::status`] gives, without copying its message).
    pub fn state(&self) -> SessionState {
        self.state
    }

    pub fn set_config(&mut self, config: CalibrationConfig) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        config.validate()?;
        self.config = config;
        Ok(())
    }

    /// Buffers one VR pose. Timestamps must not go backwards.
    pub fn feed_vr_pose(
        &mut self,
        timestamp_us: i64,
        world_from_rig: Pose,
        rig_from_center_eye: Pose,
    ) -> Result<Option<CalibrationResult>, CalibrationError> {
        if !world_from_rig.is_finite() || !rig_from_center_eye.is_finite() {
            return Err(CalibrationError::InvalidInput(
                "VR pose contains NaN or infinity".into(),
            ));
        }
        if let Some(last) = self.vr_poses.back() {
            if timestamp_us < last.timestamp_us {
                return Err(CalibrationError::InvalidInput(format!(
                    "VR pose timestamp {timestamp_us} µs is older than the previous one ({} µs)",
                    last.timestamp_us
                )));
            }
        }
        if self.vr_poses.len() == VR_BUFFER_LEN {
            self.vr_poses.pop_front();
        }
        self.vr_poses.push_back(VrPose {
            timestamp_us,
            world_from_rig,
            rig_from_center_eye,
        });
        let done = self.process_pending()?;
        self.check_timeout(timestamp_us);
        Ok(done)
    }

    /// Accelerometer readings of the camera (colour camera frame, OpenCV
    /// axes, on the frames' clock), for the level check. Taken in any state:
    /// the check uses those from the time its samples span (± 0.5 s).
    pub fn feed_accel(&mut self, readings: &[AccelSample]) -> Result<(), CalibrationError> {
        if let Some(r) = readings.iter().find(|r| !r.is_finite()) {
            return Err(CalibrationError::InvalidInput(format!(
                "accelerometer reading at {} µs contains NaN or infinity",
                r.timestamp_us
            )));
        }
        self.gravity.add(readings);
        Ok(())
    }

    /// The level check over the current samples (`Err` says why there is none).
    pub fn level_report(&self) -> Result<LevelReport, String> {
        self.gravity
            .check(&self.config.world_from_table_marker, &self.samples)
    }

    /// Calibrates the current samples, levelled with gravity when configured,
    /// and puts the level check into the quality report. In the session's
    /// buffers: after `begin`, it allocates nothing.
    fn calibrate_samples(&mut self) -> Result<CalibrationResult, CalibrationError> {
        let level = self
            .gravity
            .check_in(
                &self.config.world_from_table_marker,
                &self.samples,
                &mut self.level_scratch,
            )
            .ok();
        let wanted = self.config.level_with_gravity;
        let mut r = match (&level, wanted) {
            (Some(l), true) => self.scratch.calibrate_levelled(
                &self.config,
                &self.samples,
                &l.check.levelling_rotation(),
            )?,
            _ => self.scratch.calibrate(&self.config, &self.samples)?,
        };
        let q = &mut r.quality;
        q.level_angle_deg = level.as_ref().map(|l| l.check.angle_deg);
        q.level_readings = level.as_ref().map_or(0, |l| l.readings);
        q.levelled_with_gravity = wanted && level.is_some();
        q.warnings.table_marker_tilted = level.as_ref().is_some_and(|l| l.tilted);
        q.warnings.levelling_not_applied = wanted && level.is_none();
        Ok(r)
    }

    /// One camera frame with both markers: poses in Unity convention.
    /// Returns the result when this observation completed a calibration.
    pub fn feed_observation(
        &mut self,
        timestamp_us: i64,
        camera_from_table_marker: Pose,
        camera_from_head_marker: Pose,
    ) -> Result<Option<CalibrationResult>, CalibrationError> {
        self.feed_marker_poses(
            timestamp_us,
            camera_from_table_marker.into(),
            camera_from_head_marker.into(),
        )
    }

    /// Like [`Self::feed_observation`], with what the detector knows of each pose
    /// (alternative solution, reprojection error, size in the image).
    pub fn feed_marker_poses(
        &mut self,
        timestamp_us: i64,
        table: ObservedPose,
        head: ObservedPose,
    ) -> Result<Option<CalibrationResult>, CalibrationError> {
        let finite =
            |o: &ObservedPose| o.best.is_finite() && o.alternative.is_none_or(|a| a.is_finite());
        if !finite(&table) || !finite(&head) {
            return Err(CalibrationError::InvalidInput(
                "marker pose contains NaN or infinity".into(),
            ));
        }
        self.observations_received += 1;
        if self.state != SessionState::Collecting {
            return Ok(None);
        }
        self.started_us.get_or_insert(timestamp_us);
        let g = &self.config.gates;
        let gate = if table.reprojection_error_px > g.max_reprojection_error_px
            || head.reprojection_error_px > g.max_reprojection_error_px
        {
            Some(Rejection::ReprojectionError)
        } else if table.width_px < g.min_marker_width_px || head.width_px < g.min_marker_width_px {
            Some(Rejection::MarkerTooSmall)
        } else if g.reject_ambiguous && (table.ambiguous || head.ambiguous) {
            Some(Rejection::Ambiguous)
        } else {
            None
        };
        if let Some(reason) = gate {
            self.rejected.count(reason);
            self.check_timeout(timestamp_us);
            return Ok(None);
        }
        if self.pending.len() == PENDING_LEN {
            // The VR poses stopped arriving: the oldest observation can never be paired.
            self.pending.pop_front();
            self.samples_without_vr_pose += 1;
        }
        self.pending.push_back(Observation {
            timestamp_us,
            table,
            head,
        });
        let done = self.process_pending()?;
        self.check_timeout(timestamp_us);
        Ok(done)
    }

    /// A frame that gave no observation (a marker not seen, …): counted, and the
    /// timeout advances with its timestamp.
    pub fn reject_frame(&mut self, timestamp_us: i64, reason: Rejection) {
        if self.state != SessionState::Collecting {
            return;
        }
        self.started_us.get_or_insert(timestamp_us);
        self.rejected.count(reason);
        self.check_timeout(timestamp_us);
    }

    /// The newest buffered VR pose's timestamp: a frame captured later must
    /// wait for the next pose before it can be paired.
    pub fn latest_vr_timestamp_us(&self) -> Option<i64> {
        self.vr_poses.back().map(|p| p.timestamp_us)
    }

    /// The VR pose at `timestamp_us`, interpolated; `None` outside the buffered span or in a gap.
    pub fn vr_pose_at(&self, timestamp_us: i64) -> Option<VrPose> {
        let (a, b) = self.bracket(timestamp_us)?;
        if a.timestamp_us == timestamp_us {
            return Some(*a);
        }
        Some(VrPose::interpolate(a, b, timestamp_us))
    }

    /// The buffered poses on either side of `t` (equal when one is exactly at `t`).
    fn bracket(&self, t: i64) -> Option<(&VrPose, &VrPose)> {
        let first = self.vr_poses.front()?;
        let last = self.vr_poses.back()?;
        if t < first.timestamp_us || t > last.timestamp_us {
            return None;
        }
        let i = self.vr_poses.partition_point(|p| p.timestamp_us < t);
        let b = &self.vr_poses[i];
        if b.timestamp_us == t {
            return Some((b, b));
        }
        let a = &self.vr_poses[i - 1];
        // Saturating: a gap wider than i64 must not wrap into a small one.
        if b.timestamp_us.saturating_sub(a.timestamp_us) > MAX_VR_GAP_US {
            return None;
        }
        Some((a, b))
    }

    /// Head linear (m/s) and angular (deg/s) speed at `t`, from the VR poses on
    /// either side of it (the larger of the two neighbouring intervals; intervals
    /// across a gap in the tracking are not used). `None` when nothing is known.
    pub fn head_speed_at(&self, t: i64) -> Option<(f64, f64)> {
        let i = self.vr_poses.partition_point(|p| p.timestamp_us < t);
        let speed = |lo: usize| -> Option<(f64, f64)> {
            let (a, b) = (self.vr_poses.get(lo)?, self.vr_poses.get(lo + 1)?);
            let dt_us = b.timestamp_us.saturating_sub(a.timestamp_us);
            if dt_us <= 0 || dt_us > MAX_VR_GAP_US {
                return None;
            }
            let dt = dt_us as f64 * 1e-6;
            // The head in the rig frame: what the user does, not the rig being moved.
            let (da, db) = (a.rig_from_center_eye, b.rig_from_center_eye);
            Some((
                (db.translation - da.translation).norm() / dt,
                da.angle_to(&db).to_degrees() / dt,
            ))
        };
        let before = i.checked_sub(1).and_then(speed);
        let after = speed(i);
        match (before, after) {
            (Some(x), Some(y)) => Some((x.0.max(y.0), x.1.max(y.1))),
            (x, y) => x.or(y),
        }
    }

    fn process_pending(&mut self) -> Result<Option<CalibrationResult>, CalibrationError> {
        let latest = match self.vr_poses.back() {
            Some(p) => p.timestamp_us,
            None => return Ok(None),
        };
        let latency = self.config.camera_latency_us;
        let mut completed = None;
        while let Some(obs) = self.pending.front().copied() {
            let Some(captured) = obs.timestamp_us.checked_sub(latency) else {
                // Captured before the clock's first instant: no VR pose matches it.
                self.pending.pop_front();
                if self.state == SessionState::Collecting {
                    self.samples_without_vr_pose += 1;
                }
                continue;
            };
            if captured > latest {
                break; // wait for a VR pose newer than the frame
            }
            self.pending.pop_front();
            if self.state != SessionState::Collecting {
                continue;
            }
            let vr = match self.vr_pose_at(captured) {
                Some(vr) => vr,
                None => {
                    self.samples_without_vr_pose += 1;
                    continue;
                }
            };
            let g = self.config.gates;
            if let Some((v, w)) = self.head_speed_at(captured) {
                if v > g.max_head_speed_m_s || w > g.max_head_angular_speed_deg_s {
                    self.rejected.count(Rejection::HeadMoving);
                    continue;
                }
            }
            self.samples.push(Sample {
                timestamp_us: captured,
                camera_from_table_marker: obs.table.best,
                camera_from_head_marker: obs.head.best,
                camera_from_table_marker_alt: obs.table.alternative,
                camera_from_head_marker_alt: obs.head.alternative,
                world_from_rig: vr.world_from_rig,
                rig_from_center_eye: vr.rig_from_center_eye,
                table_noise: obs.table.noise,
                head_noise: obs.head.noise,
                table_noise_alt: obs.table.alternative_noise,
                head_noise_alt: obs.head.alternative_noise,
                detection: SampleDetection::of(&obs.table, &obs.head),
            });
            if let Some(r) = self.check_convergence() {
                completed = Some(r);
            }
        }
        Ok(completed)
    }

    /// After each sample: converged once the standard errors meet the targets
    /// (with at least `min_samples`), or decided at `sample_count`.
    fn check_convergence(&mut self) -> Option<CalibrationResult> {
        let n = self.samples.len();
        let c = self.config.convergence;
        let at_limit = n >= self.config.sample_count;
        if n < c.min_samples.min(self.config.sample_count) {
            return None;
        }
        match self.calibrate_samples() {
            Ok(mut r) => {
                let ratio = precision_ratio(&self.config, &r);
                self.latest = Some(r);
                if ratio <= 1.0 {
                    Some(self.converge(r))
                } else if at_limit
                    && (ratio <= ACCEPT_FACTOR || r.quality.corner_noise_px.is_some())
                {
                    // With the corner-noise model the standard errors include
                    // what cannot average out: far from the targets they say
                    // "imprecise", not "the samples disagree". Published, not converged.
                    r.quality.warnings.precision_not_reached = true;
                    Some(self.finish(r, FinishReason::SampleLimit))
                } else if at_limit {
                    let q = &r.quality;
                    self.fail(
                        FailureReason::SpreadTooLarge,
                        format!(
                            "the samples disagree: position standard error {} mm and yaw {}° after {n} samples \
                             (targets {:.2} mm, {:.3}°); residual {:.1} mm RMS — check the marker sizes, the \
                             head-marker offset and that the table did not move",
                            fmt_se(q.position_std_error_mm, 2),
                            fmt_se(q.yaw_std_error_deg, 3),
                            c.target_position_std_error_mm,
                            c.target_yaw_std_error_deg,
                            q.position_residual_rms_mm
                        ),
                    );
                    None
                } else {
                    None
                }
            }
            Err(e) => {
                if at_limit {
                    self.fail(FailureReason::Degenerate, e.to_string());
                }
                None
            }
        }
    }

    fn converge(&mut self, r: CalibrationResult) -> CalibrationResult {
        self.state = SessionState::Converged;
        self.result = Some(r);
        self.failure = None;
        self.failure_reason = None;
        self.finish_reason = None;
        r
    }

    /// A result without the precision asked for: published, but not `Converged`.
    fn finish(&mut self, r: CalibrationResult, reason: FinishReason) -> CalibrationResult {
        self.converge(r);
        self.state = SessionState::Finished;
        self.finish_reason = Some(reason);
        r
    }

    fn fail(&mut self, reason: FailureReason, message: String) {
        self.state = SessionState::Failed;
        self.failure_reason = Some(reason);
        self.failure = Some(message);
        self.pending.clear();
    }

    fn check_timeout(&mut self, now_us: i64) {
        if self.state != SessionState::Collecting {
            return;
        }
        let Some(start) = self.started_us else {
            return;
        };
        if now_us.saturating_sub(start) <= self.config.convergence.timeout_us {
            return;
        }
        let r = &self.rejected;
        let seen =
            self.samples.len() as u64 + r.head_moving + r.reprojection_error + r.marker_too_small;
        let (reason, why) = if r.markers_not_seen() > seen {
            (
                FailureReason::MarkersNotSeen,
                format!(
                    "the camera did not see both markers ({} frames without the table marker, {} without the head marker)",
                    r.table_marker_not_seen, r.head_marker_not_seen
                ),
            )
        } else if r.head_moving > self.samples.len() as u64 {
            (
                FailureReason::HeadMoving,
                format!(
                    "the head moved too fast in {} frames: ask the user to stand still for a second",
                    r.head_moving
                ),
            )
        } else {
            (
                FailureReason::Timeout,
                format!(
                    "only {} usable samples (rejected: {} no VR pose, {} reprojection error, {} marker too small)",
                    self.samples.len(),
                    self.samples_without_vr_pose,
                    r.reprojection_error,
                    r.marker_too_small
                ),
            )
        };
        let secs = self.config.convergence.timeout_us as f64 * 1e-6;
        self.fail(
            reason,
            format!("no converged calibration after {secs:.1} s: {why}"),
        );
    }

    /// Ends collection now and calibrates with the samples collected so far
    /// (the end of a recorded session). Fails when there are none.
    pub fn finish_now(&mut self) -> Option<CalibrationResult> {
        if self.state != SessionState::Collecting {
            return None;
        }
        match self.calibrate_samples() {
            Ok(mut r) => {
                if precision_ratio(&self.config, &r) > 1.0 {
                    r.quality.warnings.precision_not_reached = true;
                    Some(self.finish(r, FinishReason::EndedWithRecording))
                } else {
                    Some(self.converge(r))
                }
            }
            Err(e) => {
                let reason = if self.samples.is_empty() && self.rejected.markers_not_seen() > 0 {
                    FailureReason::MarkersNotSeen
                } else if self.samples.is_empty() && self.rejected.head_moving > 0 {
                    FailureReason::HeadMoving
                } else {
                    FailureReason::Degenerate
                };
                self.fail(reason, e.to_string());
                None
            }
        }
    }

    /// Starts a new calibration. The last result stays available until a new one converges.
    pub fn begin(&mut self) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        self.config.validate()?;
        self.samples.clear();
        // Room for the sample limit now, on the caller's thread, so that the
        // samples and the convergence checks never allocate while collecting.
        let limit = self.config.sample_count;
        self.samples.reserve_exact(limit);
        self.scratch.reserve(limit);
        self.level_scratch.reserve(limit);
        self.pending.clear();
        self.samples_without_vr_pose = 0;
        self.rejected = RejectionCounts::default();
        self.started_us = None;
        self.latest = None;
        self.failure = None;
        self.failure_reason = None;
        self.finish_reason = None;
        self.state = SessionState::Collecting;
        Ok(())
    }

    pub fn cancel(&mut self) {
        if self.state == SessionState::Collecting {
            self.state = SessionState::Cancelled;
            self.pending.clear();
        }
    }

    pub fn status(&self) -> SessionStatus {
        let by_count = self.samples.len() as f64 / self.config.sample_count.max(1) as f64;
        let by_precision = self
            .latest
            .map_or(0.0, |r| 1.0 / precision_ratio(&self.config, &r).max(1.0));
        let progress = match self.state {
            SessionState::Converged | SessionState::Finished => 1.0,
            _ => by_count.max(by_precision).min(1.0),
        };
        SessionStatus {
            state: self.state,
            progress,
            observations_received: self.observations_received,
            samples_collected: self.samples.len(),
            samples_without_vr_pose: self.samples_without_vr_pose,
            rejected: self.rejected,
            failure_reason: self.failure_reason,
            finish_reason: self.finish_reason,
            failure: self.failure.clone(),
            position_std_error_mm: self.latest.and_then(|r| r.quality.position_std_error_mm),
            yaw_std_error_deg: self.latest.and_then(|r| r.quality.yaw_std_error_deg),
            position_ci95_mm: self.latest.and_then(|r| r.quality.position_ci95_mm),
            yaw_ci95_deg: self.latest.and_then(|r| r.quality.yaw_ci95_deg),
            hint: self.hint(),
        }
    }

    fn hint(&self) -> Option<Hint> {
        if self.state != SessionState::Collecting {
            return None;
        }
        let r = &self.rejected;
        let used = self.samples.len() as u64;
        if r.markers_not_seen() > used.max(5) {
            return Some(Hint::ShowMarkers);
        }
        if r.head_moving > used.max(5) {
            return Some(Hint::HoldStill);
        }
        let c = &self.config.convergence;
        let latest = self.latest?;
        let q = &latest.quality;
        let yaw_ratio =
            q.yaw_std_error_deg.unwrap_or(f64::INFINITY) / c.target_yaw_std_error_deg.max(1e-12);
        // Half the samples gone and the yaw still imprecise: motion will help it.
        let halfway = 2 * self.samples.len() >= self.config.sample_count;
        (halfway && yaw_ratio > 1.0 && q.head_motion_m < 0.05).then_some(Hint::StepTowardsCamera)
    }

    /// The last converged result, if any.
    pub fn result(&self) -> Option<&CalibrationResult> {
        self.result.as_ref()
    }

    /// The configuration and the last result, to be saved.
    pub fn to_saved(&self) -> SavedCalibration {
        SavedCalibration::new(self.config.clone(), self.result)
    }

    /// Takes the configuration and result of a loaded file, all or nothing: on
    /// error (a calibration running, an invalid configuration) nothing changes.
    pub fn apply_saved(&mut self, saved: &SavedCalibration) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        saved.config.validate()?;
        self.config = saved.config.clone();
        if let Some(r) = saved.result {
            self.result = Some(r);
            // A saved result keeps saying whether it met its targets.
            if r.quality.warnings.precision_not_reached {
                self.state = SessionState::Finished;
                self.finish_reason = Some(FinishReason::EndedWithRecording);
            } else {
                self.state = SessionState::Converged;
                self.finish_reason = None;
            }
        }
        Ok(())
    }

    /// The samples of the current (or last) calibration.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }
}

/// How far the standard errors are from the targets: ≤ 1 means both are
/// met; ∞ when there is no standard error yet (too few samples).
fn precision_ratio(config: &CalibrationConfig, r: &CalibrationResult) -> f64 {
    let c = &config.convergence;
    let q = &r.quality;
    let (Some(pos), Some(yaw)) = (q.position_std_error_mm, q.yaw_std_error_deg) else {
        return f64::INFINITY;
    };
    let pos = pos / c.target_position_std_error_mm.max(1e-12);
    let yaw = yaw / c.target_yaw_std_error_deg.max(1e-12);
    pos.max(yaw)
}

/// A standard error for a sentence: the number, or "(none: too few samples)".
fn fmt_se(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(
        || "(none: too few samples)".to_string(),
        |v| format!("{v:.decimals$}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::level::level_samples;
    use crate::calibration::{calibrate, Convergence, Method};
    use crate::synth::rig::{PoseNoise, SimRig};
    use nalgebra::{UnitQuaternion, Vector3};

    /// The convergence check as the one-shot functions compute it: the level
    /// report with its sentences, a levelled copy of the samples, fresh buffers.
    fn one_shot(s: &CalibrationSession) -> Result<CalibrationResult, CalibrationError> {
        let level = s.level_report().ok();
        let wanted = s.config.level_with_gravity;
        let mut r = match (&level, wanted) {
            (Some(l), true) => calibrate(
                &s.config,
                &level_samples(&s.samples, &l.check.levelling_rotation()),
            )?,
            _ => calibrate(&s.config, &s.samples)?,
        };
        let q = &mut r.quality;
        q.level_angle_deg = level.as_ref().map(|l| l.check.angle_deg);
        q.level_readings = level.as_ref().map_or(0, |l| l.readings);
        q.levelled_with_gravity = wanted && level.is_some();
        q.warnings.table_marker_tilted = level.as_ref().is_some_and(|l| l.warning.is_some());
        q.warnings.levelling_not_applied = wanted && level.is_none();
        Ok(r)
    }

    struct Case {
        name: &'static str,
        method: Method,
        frames: usize,
        pitch_deg: f64,
        tilt_deg: f64,
        accel: bool,
        level_with_gravity: bool,
        /// Every sample carries the other planar solution of both markers,
        /// and some samples have the wrong one as their best.
        ambiguous: bool,
        /// Every 7th head-marker position 10 cm off (flips come with the noise).
        outliers: bool,
    }

    const CASE: Case = Case {
        name: "",
        method: Method::WorldYaw,
        frames: 30,
        pitch_deg: 0.0,
        tilt_deg: 0.0,
        accel: false,
        level_with_gravity: false,
        ambiguous: false,
        outliers: false,
    };

    fn observed(best: Pose, other: Option<Pose>, swap: bool) -> ObservedPose {
        let (best, alternative) = match other {
            Some(o) if swap => (o, Some(best)),
            o => (best, o),
        };
        ObservedPose {
            best,
            alternative,
            reprojection_error_px: 0.0,
            alternative_reprojection_error_px: f64::INFINITY,
            width_px: f64::INFINITY,
            ambiguous: alternative.is_some(),
            noise: None,
            alternative_noise: None,
        }
    }

    const MIN_SAMPLES: usize = 5;

    #[test]
    fn the_convergence_check_in_the_sessions_buffers_is_the_one_shot_calibration_bit_for_bit() {
        let cases = [
            Case {
                name: "world-yaw, levelling asked for, no accelerometer at all",
                level_with_gravity: true,
                ..CASE
            },
            Case {
                name: "world-yaw, pitched head, outliers",
                frames: 40,
                pitch_deg: 25.0,
                outliers: true,
                ..CASE
            },
            Case {
                name: "paper, pitched head",
                method: Method::Paper,
                frames: 12,
                pitch_deg: 10.0,
                ..CASE
            },
            Case {
                name: "world-yaw, ambiguous poses",
                ambiguous: true,
                ..CASE
            },
            Case {
                name: "paper, ambiguous poses, outliers",
                method: Method::Paper,
                frames: 45,
                ambiguous: true,
                outliers: true,
                ..CASE
            },
            Case {
                name: "full",
                method: Method::Full,
                frames: 20,
                ..CASE
            },
            Case {
                name: "tilted table, accelerometer, level check only",
                tilt_deg: 1.5,
                accel: true,
                ..CASE
            },
            Case {
                name: "tilted table, accelerometer, levelled, ambiguous poses",
                tilt_deg: 1.5,
                accel: true,
                level_with_gravity: true,
                ambiguous: true,
                outliers: true,
                ..CASE
            },
            Case {
                name: "levelling asked for, readings only from earlier calibrations",
                frames: 15,
                tilt_deg: 0.8,
                level_with_gravity: true,
                ..CASE
            },
        ];
        // One session for all: each calibration starts with the buffers the
        // previous ones left (larger and smaller sample sets, other methods).
        let mut session = CalibrationSession::new(CalibrationConfig::default());
        let (mut checks, mut levelled, mut tilted, mut rejected) = (0, 0, 0, 0);
        for (k, case) in cases.iter().enumerate() {
            let mut rig = SimRig::lab(40 + k as u64);
            rig.noise = PoseNoise::typical();
            rig.head.pitch = case.pitch_deg.to_radians();
            rig.set_table_tilt_deg(case.tilt_deg);
            let mut config = rig.config.clone();
            config.method = case.method;
            config.sample_count = 50;
            config.level_with_gravity = case.level_with_gravity;
            // Targets of 0: the calibration keeps collecting to the last frame
            // (from a few samples on; one sample fits exactly).
            config.convergence = Convergence {
                target_position_std_error_mm: 0.0,
                target_yaw_std_error_deg: 0.0,
                min_samples: MIN_SAMPLES,
                timeout_us: 3_600_000_000,
            };
            session.set_config(config).unwrap();
            session.begin().unwrap();
            // Calibrations 10 s apart on one clock.
            let start_us = 10_000_000 * k as i64;
            let mut last_accel = start_us;
            let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.4);
            for i in 0..case.frames {
                let f = rig.frame(i, start_us);
                if case.accel {
                    let readings = rig.accel_samples(last_accel, f.timestamp_us);
                    session.feed_accel(&readings).unwrap();
                    last_accel = f.timestamp_us + 1;
                }
                session
                    .feed_vr_pose(f.timestamp_us, f.world_from_rig, f.rig_from_center_eye)
                    .unwrap();
                let mut head = f.camera_from_head_marker;
                if case.outliers && i % 7 == 3 {
                    head.translation += Vector3::new(0.1, 0.0, 0.0);
                }
                let other = |p: Pose| {
                    case.ambiguous
                        .then(|| Pose::new(p.rotation * flip, p.translation))
                };
                let table = f.camera_from_table_marker;
                let done = session
                    .feed_marker_poses(
                        f.timestamp_us,
                        observed(table, other(table), i % 4 == 1),
                        observed(head, other(head), i % 3 == 2),
                    )
                    .unwrap();
                assert_eq!(done, None, "{}: must keep collecting", case.name);
                assert_eq!(session.samples.len(), i + 1, "{}", case.name);
                let ours = session.calibrate_samples();
                let reference = one_shot(&session);
                // Debug prints every f64 exactly (and -0 apart from 0).
                assert_eq!(
                    format!("{ours:?}"),
                    format!("{reference:?}"),
                    "{}, {} samples",
                    case.name,
                    i + 1
                );
                // The check the session ran itself gave the same.
                if i + 1 >= MIN_SAMPLES {
                    assert_eq!(
                        format!("{:?}", session.latest),
                        format!("{:?}", reference.as_ref().ok()),
                        "{}, {} samples",
                        case.name,
                        i + 1
                    );
                }
                if let Ok(r) = ours {
                    checks += 1;
                    levelled += usize::from(r.quality.levelled_with_gravity);
                    tilted += usize::from(r.quality.warnings.table_marker_tilted);
                    rejected += usize::from(r.quality.samples_rejected > 0);
                }
            }
            session.cancel();
        }
        // The cases went where they were meant to.
        assert!(checks > 200, "{checks}");
        assert!(levelled > 20, "{levelled}");
        assert!(tilted > 40, "{tilted}");
        assert!(rejected > 20, "{rejected}");
    }
}
