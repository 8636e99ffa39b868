//! A calibration session: buffers VR poses, pairs each observation with the VR
//! pose interpolated at its timestamp, and calibrates once enough samples are in.

use super::{
    calibrate, CalibrationConfig, CalibrationError, CalibrationResult, ObservedPose, Sample,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SessionState {
    Idle,
    Collecting,
    Converged,
    Failed,
    Cancelled,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionStatus {
    pub state: SessionState,
    /// 0–1 while collecting; 1 once converged.
    pub progress: f64,
    pub observations_received: u64,
    pub samples_collected: usize,
    /// Observations outside the buffered VR poses' time span (or in a gap of them).
    pub samples_without_vr_pose: u64,
    pub failure: Option<String>,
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
        let span = (b.timestamp_us - a.timestamp_us) as f64;
        let s = if span > 0.0 {
            (timestamp_us - a.timestamp_us) as f64 / span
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
    result: Option<CalibrationResult>,
    failure: Option<String>,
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
            result: None,
            failure: None,
        }
    }

    pub fn config(&self) -> &CalibrationConfig {
        &self.config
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
        self.process_pending()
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

    /// Like [`Self::feed_observation`], with each marker's alternative planar solution.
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
        self.process_pending()
    }

    /// The VR pose at `timestamp_us`, interpolated; `None` outside the buffered span or in a gap.
    pub fn vr_pose_at(&self, timestamp_us: i64) -> Option<VrPose> {
        let first = self.vr_poses.front()?;
        let last = self.vr_poses.back()?;
        if timestamp_us < first.timestamp_us || timestamp_us > last.timestamp_us {
            return None;
        }
        // First pose with a timestamp >= t.
        let i = self
            .vr_poses
            .partition_point(|p| p.timestamp_us < timestamp_us);
        let b = &self.vr_poses[i];
        if b.timestamp_us == timestamp_us {
            return Some(*b);
        }
        let a = &self.vr_poses[i - 1];
        if b.timestamp_us - a.timestamp_us > MAX_VR_GAP_US {
            return None;
        }
        Some(VrPose::interpolate(a, b, timestamp_us))
    }

    fn process_pending(&mut self) -> Result<Option<CalibrationResult>, CalibrationError> {
        let latest = match self.vr_poses.back() {
            Some(p) => p.timestamp_us,
            None => return Ok(None),
        };
        let mut completed = None;
        while let Some(obs) = self.pending.front().copied() {
            if obs.timestamp_us > latest {
                break; // wait for a VR pose newer than the frame
            }
            self.pending.pop_front();
            if self.state != SessionState::Collecting {
                continue;
            }
            match self.vr_pose_at(obs.timestamp_us) {
                Some(vr) => self.samples.push(Sample {
                    timestamp_us: obs.timestamp_us,
                    camera_from_table_marker: obs.table.best,
                    camera_from_head_marker: obs.head.best,
                    camera_from_table_marker_alt: obs.table.alternative,
                    camera_from_head_marker_alt: obs.head.alternative,
                    world_from_rig: vr.world_from_rig,
                    rig_from_center_eye: vr.rig_from_center_eye,
                }),
                None => self.samples_without_vr_pose += 1,
            }
            if self.samples.len() >= self.config.sample_count {
                completed = self.finish();
            }
        }
        Ok(completed)
    }

    fn finish(&mut self) -> Option<CalibrationResult> {
        match calibrate(&self.config, &self.samples) {
            Ok(result) => {
                self.state = SessionState::Converged;
                self.result = Some(result);
                self.failure = None;
                Some(result)
            }
            Err(e) => {
                self.state = SessionState::Failed;
                self.failure = Some(e.to_string());
                None
            }
        }
    }

    /// Starts collecting `sample_count` new samples. The last result stays
    /// available until a new one converges.
    pub fn begin(&mut self) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        self.config.validate()?;
        self.samples.clear();
        self.pending.clear();
        self.samples_without_vr_pose = 0;
        self.failure = None;
        self.state = SessionState::Collecting;
        Ok(())
    }

    /// Ends collection now and calibrates with the samples collected so far
    /// (the end of a recorded session). Fails when there are none.
    pub fn finish_now(&mut self) -> Option<CalibrationResult> {
        if self.state != SessionState::Collecting {
            return None;
        }
        if self.samples.is_empty() {
            self.state = SessionState::Failed;
            self.failure =
                Some(CalibrationError::NotEnoughSamples { needed: 1, got: 0 }.to_string());
            return None;
        }
        self.finish()
    }

    pub fn cancel(&mut self) {
        if self.state == SessionState::Collecting {
            self.state = SessionState::Cancelled;
            self.pending.clear();
        }
    }

    pub fn status(&self) -> SessionStatus {
        let progress = match self.state {
            SessionState::Converged => 1.0,
            _ => (self.samples.len() as f64 / self.config.sample_count.max(1) as f64).min(1.0),
        };
        SessionStatus {
            state: self.state,
            progress,
            observations_received: self.observations_received,
            samples_collected: self.samples.len(),
            samples_without_vr_pose: self.samples_without_vr_pose,
            failure: self.failure.clone(),
        }
    }

    /// The last converged result, if any.
    pub fn result(&self) -> Option<&CalibrationResult> {
        self.result.as_ref()
    }

    /// The samples of the current (or last) calibration.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }
}
