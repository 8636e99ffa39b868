//! The live head-offset procedure: collects the head marker's views and the
//! VR head poses while the user turns and nods, shows how much of the needed
//! motion is covered, and solves once there is enough.

use super::model::{
    HeadMarkerView, HeadOffsetError, HeadOffsetOptions, HeadOffsetResult, HeadPose, MotionCoverage,
};
use super::track::motion_coverage;
use serde::Serialize;

/// Most VR poses and views kept: 60 s at 120 Hz and 60 fps.
const MAX_POSES: usize = 7200;
const MAX_VIEWS: usize = 3600;
/// Time slack of the minimum duration (µs): see `advance`.
const DURATION_SLACK_US: i64 = 50_000;
/// Coverage is recomputed every this many views (it walks all poses).
const COVERAGE_EVERY: usize = 5;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeadOffsetState {
    Idle,
    Collecting,
    /// Enough motion and time: the estimate runs on the next [`HeadOffsetProcedure::solve_if_ready`].
    Ready,
    Done,
    Failed,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeadOffsetStatus {
    pub state: HeadOffsetState,
    /// 0–1: the smaller of the time collected and the motion covered.
    pub progress: f64,
    pub views: usize,
    pub vr_poses: usize,
    pub coverage: MotionCoverage,
    /// What the user should do now (or why it failed), for people.
    pub guidance: String,
}

#[derive(Debug, Clone)]
pub struct HeadOffsetProcedure {
    options: HeadOffsetOptions,
    /// Collect at least this long (µs of VR time) before solving.
    min_duration_us: i64,
    /// Give up after this long without enough motion.
    max_duration_us: i64,
    state: HeadOffsetState,
    poses: Vec<HeadPose>,
    views: Vec<HeadMarkerView>,
    coverage: MotionCoverage,
    result: Option<HeadOffsetResult>,
    failure: Option<String>,
    /// Counts `begin`s: an outcome solved for an older one is dropped.
    generation: u64,
}

/// Everything the estimator needs, detached from the procedure.
#[derive(Debug, Clone)]
pub struct HeadOffsetProblem {
    pub views: Vec<HeadMarkerView>,
    pub poses: Vec<HeadPose>,
    pub options: HeadOffsetOptions,
}

impl HeadOffsetProblem {
    pub fn solve(&self) -> Result<HeadOffsetResult, HeadOffsetError> {
        super::estimate_head_offset(&self.views, &self.poses, &self.options)
    }
}

impl HeadOffsetProcedure {
    pub fn new(options: HeadOffsetOptions) -> Self {
        HeadOffsetProcedure {
            options,
            min_duration_us: 4_000_000,
            max_duration_us: 30_000_000,
            state: HeadOffsetState::Idle,
            poses: Vec::new(),
            views: Vec::new(),
            coverage: motion_coverage(&[], &options).0,
            result: None,
            failure: None,
            generation: 0,
        }
    }

    /// Starts collecting (again), keeping the last result until a new one replaces it.
    pub fn begin(
        &mut self,
        options: HeadOffsetOptions,
        min_duration_us: i64,
        max_duration_us: i64,
    ) {
        self.options = options;
        self.min_duration_us = min_duration_us.max(0);
        self.max_duration_us = max_duration_us.max(self.min_duration_us);
        self.state = HeadOffsetState::Collecting;
        self.generation += 1;
        self.poses.clear();
        self.views.clear();
        self.coverage = motion_coverage(&[], &options).0;
        self.failure = None;
    }

    pub fn cancel(&mut self) {
        if matches!(
            self.state,
            HeadOffsetState::Collecting | HeadOffsetState::Ready
        ) {
            self.state = HeadOffsetState::Idle;
        }
    }

    pub fn state(&self) -> HeadOffsetState {
        self.state
    }

    pub fn result(&self) -> Option<&HeadOffsetResult> {
        self.result.as_ref()
    }

    /// A VR head pose; out-of-order ones are an error (the caller's clock went back).
    pub fn feed_head_pose(&mut self, pose: HeadPose) -> Result<(), HeadOffsetError> {
        if self.state != HeadOffsetState::Collecting {
            return Ok(());
        }
        if !pose.rig_from_center_eye.is_finite() {
            return Err(HeadOffsetError::InvalidInput(
                "VR pose contains NaN or infinity".into(),
            ));
        }
        if self
            .poses
            .last()
            .is_some_and(|p| pose.timestamp_us < p.timestamp_us)
        {
            return Err(HeadOffsetError::InvalidInput(format!(
                "VR pose timestamp {} µs is older than the previous one",
                pose.timestamp_us
            )));
        }
        if self.poses.len() == MAX_POSES {
            self.fail("the VR pose buffer is full (60 s): nothing more can be collected".into());
            return Ok(());
        }
        self.poses.push(pose);
        self.advance();
        Ok(())
    }

    /// A frame with the head marker seen.
    pub fn feed_view(&mut self, view: HeadMarkerView) -> Result<(), HeadOffsetError> {
        if self.state != HeadOffsetState::Collecting {
            return Ok(());
        }
        if self
            .views
            .last()
            .is_some_and(|v| view.timestamp_us < v.timestamp_us)
        {
            return Err(HeadOffsetError::InvalidInput(format!(
                "frame timestamp {} µs is older than the previous one",
                view.timestamp_us
            )));
        }
        if self.views.len() == MAX_VIEWS {
            self.fail("the frame buffer is full: nothing more can be collected".into());
            return Ok(());
        }
        self.views.push(view);
        if self.views.len() % COVERAGE_EVERY == 0 {
            let rotations: Vec<_> = self
                .poses
                .iter()
                .map(|p| p.rig_from_center_eye.rotation)
                .collect();
            self.coverage = motion_coverage(&rotations, &self.options).0;
        }
        self.advance();
        Ok(())
    }

    fn span_us(&self) -> i64 {
        match (self.views.first(), self.views.last()) {
            (Some(a), Some(b)) => b.timestamp_us.saturating_sub(a.timestamp_us),
            _ => 0,
        }
    }

    fn advance(&mut self) {
        if self.state != HeadOffsetState::Collecting {
            return;
        }
        let span = self.span_us();
        // "4 s at 30 fps" is 120 frames, whose first-to-last span is one
        // interval short: a little slack so that the count a user asks for is enough.
        if span.saturating_add(DURATION_SLACK_US) >= self.min_duration_us
            && self.coverage.fraction >= 1.0
            && self.views.len() >= self.options.min_views
        {
            self.state = HeadOffsetState::Ready;
        } else if span >= self.max_duration_us {
            // Out of time: solved anyway (on the caller's worker), and the
            // estimator's own refusal names the missing motion.
            self.state = HeadOffsetState::Ready;
        }
    }

    /// When [`HeadOffsetState::Ready`]: a copy of what the estimator needs and
    /// the generation it belongs to, so that a worker can solve without
    /// holding the procedure (whose status the host keeps reading).
    pub fn take_problem(&self) -> Option<(u64, HeadOffsetProblem)> {
        (self.state == HeadOffsetState::Ready).then(|| {
            (
                self.generation,
                HeadOffsetProblem {
                    views: self.views.clone(),
                    poses: self.poses.clone(),
                    options: self.options,
                },
            )
        })
    }

    /// Stores the outcome of [`Self::take_problem`]'s problem, unless the
    /// procedure was cancelled or restarted meanwhile.
    pub fn complete(
        &mut self,
        generation: u64,
        outcome: Result<HeadOffsetResult, HeadOffsetError>,
    ) {
        if generation != self.generation || self.state != HeadOffsetState::Ready {
            return;
        }
        match outcome {
            Ok(r) => self.finish(r),
            Err(e) => self.fail(e.to_string()),
        }
    }

    /// Runs the estimate now when the procedure is [`HeadOffsetState::Ready`],
    /// or also while collecting when `force` (the caller ends collection).
    /// Heavy (tens of ms): for a worker thread or a command line.
    pub fn solve_if_ready(&mut self, force: bool) -> Option<Result<HeadOffsetResult, String>> {
        if force && self.state == HeadOffsetState::Collecting {
            self.state = HeadOffsetState::Ready;
        }
        let (generation, problem) = self.take_problem()?;
        let outcome = problem.solve();
        let reply = outcome.clone().map_err(|e| e.to_string());
        self.complete(generation, outcome);
        Some(reply)
    }

    fn finish(&mut self, r: HeadOffsetResult) {
        self.result = Some(r);
        self.state = HeadOffsetState::Done;
        self.failure = None;
    }

    fn fail(&mut self, message: String) {
        self.state = HeadOffsetState::Failed;
        self.failure = Some(message);
    }

    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }

    pub fn status(&self) -> HeadOffsetStatus {
        let time = if self.min_duration_us > 0 {
            (self.span_us() as f64 / self.min_duration_us as f64).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let c = &self.coverage;
        let o = &self.options;
        let guidance = match self.state {
            HeadOffsetState::Idle => "not running".to_string(),
            HeadOffsetState::Failed => self.failure.clone().unwrap_or_default(),
            HeadOffsetState::Done => "done: the head-marker offset is measured".to_string(),
            HeadOffsetState::Ready => "enough motion: measuring".to_string(),
            HeadOffsetState::Collecting if self.views.is_empty() => {
                "face the camera so that it sees the head marker".to_string()
            }
            HeadOffsetState::Collecting if c.first_axis_rms_deg < o.min_first_axis_rms_deg => {
                "slowly turn your head left and right and nod it up and down, facing the camera"
                    .to_string()
            }
            HeadOffsetState::Collecting if c.second_axis_rms_deg < o.min_second_axis_rms_deg => {
                if c.turn_range_deg >= c.nod_range_deg {
                    "nod as well as turn".to_string()
                } else {
                    "turn as well as nod".to_string()
                }
            }
            HeadOffsetState::Collecting => "keep turning and nodding slowly".to_string(),
        };
        HeadOffsetStatus {
            state: self.state,
            progress: match self.state {
                HeadOffsetState::Done => 1.0,
                HeadOffsetState::Idle => 0.0,
                _ => time.min(c.fraction),
            },
            views: self.views.len(),
            vr_poses: self.poses.len(),
            coverage: *c,
            guidance,
        }
    }
}
