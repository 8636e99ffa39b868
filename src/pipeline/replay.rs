//! Runs frames and VR poses through the same detection and calibration path as
//! the plugin. [`Pipeline`] takes them one by one; [`replay`] feeds a recorded
//! session to it in timestamp order.

use crate::calibration::{
    AccelSample, CalibrationConfig, CalibrationResult, CalibrationSession, Convergence, Method,
    Sample, SessionStatus, VrPose, MAX_SAMPLE_COUNT,
};
use crate::camera::{GrayImage, RecordedSession};
use crate::geometry::CameraIntrinsics;
use crate::vision::{Dictionary, FrameProcessor};
use serde::Serialize;

/// Frames fed; why the others gave no sample is in the status (`rejected`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameCounts {
    pub frames: usize,
    /// Frames with both markers seen, handed to the calibration session.
    pub usable: usize,
    /// Usable frames where a marker pose was ambiguous (both solutions passed on).
    pub ambiguous_pose: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub method: Method,
    pub result: Option<CalibrationResult>,
    pub failure: Option<String>,
    pub frames: FrameCounts,
    pub status: SessionStatus,
    /// The configuration used and the samples collected (for reports and plots).
    #[serde(skip)]
    pub config: CalibrationConfig,
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// How to replay: the method, the sample limit (default: every frame) and the
/// camera latency to compensate (µs; see `CalibrationConfig::camera_latency_us`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReplayOptions {
    pub method: Method,
    pub sample_count: Option<usize>,
    pub camera_latency_us: i64,
    /// Level the real branch with the recorded accelerometer (`accel.csv`).
    pub level_with_gravity: bool,
    /// Samples collected before the calibration may stop at its precision
    /// targets (default: `Convergence::default().min_samples`); the session's
    /// length to calibrate on every frame.
    pub min_samples: Option<usize>,
}

/// Detection + calibration session, fed frame by frame.
pub struct Pipeline {
    processor: FrameProcessor,
    session: CalibrationSession,
    counts: FrameCounts,
    result: Option<CalibrationResult>,
}

impl Pipeline {
    /// Starts collecting right away.
    pub fn new(
        config: CalibrationConfig,
        dictionary: Dictionary,
        camera: CameraIntrinsics,
    ) -> Result<Self, String> {
        let processor =
            FrameProcessor::new(dictionary, camera, config.table_marker, config.head_marker)
                .map_err(|e| e.to_string())?;
        let mut session = CalibrationSession::new(config);
        session.begin().map_err(|e| e.to_string())?;
        Ok(Pipeline {
            processor,
            session,
            counts: FrameCounts::default(),
            result: None,
        })
    }

    /// The calibration session (its VR pose buffer pairs the watched frames).
    pub fn session(&self) -> &CalibrationSession {
        &self.session
    }

    pub fn processor_mut(&mut self) -> &mut FrameProcessor {
        &mut self.processor
    }

    /// The first converged result, once there is one.
    pub fn result(&self) -> Option<&CalibrationResult> {
        self.result.as_ref()
    }

    pub fn status(&self) -> SessionStatus {
        self.session.status()
    }

    pub fn counts(&self) -> FrameCounts {
        self.counts
    }

    pub fn feed_vr_pose(&mut self, pose: &VrPose) -> Result<(), String> {
        let r = self
            .session
            .feed_vr_pose(
                pose.timestamp_us,
                pose.world_from_rig,
                pose.rig_from_center_eye,
            )
            .map_err(|e| e.to_string())?;
        if self.result.is_none() {
            self.result = r;
        }
        Ok(())
    }

    /// Accelerometer readings, for the level check (see
    /// `CalibrationSession::feed_accel`).
    pub fn feed_accel(&mut self, readings: &[AccelSample]) -> Result<(), String> {
        self.session.feed_accel(readings).map_err(|e| e.to_string())
    }

    pub fn feed_frame(&mut self, timestamp_us: i64, image: &GrayImage) -> Result<(), String> {
        // As the plugin's worker: the same tracking decisions for the same frames.
        self.processor.begin_frame(timestamp_us);
        let observation = self.processor.process(image).map_err(|e| e.to_string())?;
        self.counts.frames += 1;
        match observation.sample_poses() {
            Ok((table, head)) => {
                self.counts.usable += 1;
                if table.alternative.is_some() || head.alternative.is_some() {
                    self.counts.ambiguous_pose += 1;
                }
                let r = self
                    .session
                    .feed_marker_poses(timestamp_us, table, head)
                    .map_err(|e| e.to_string())?;
                if self.result.is_none() {
                    self.result = r;
                }
            }
            Err(reason) => self.session.reject_frame(timestamp_us, reason),
        }
        Ok(())
    }

    /// Ends the calibration: one still collecting is finished with what it has.
    pub fn finish_calibration(&mut self) -> Option<&CalibrationResult> {
        if self.result.is_none() {
            self.result = self.session.finish_now();
        }
        self.result.as_ref()
    }

    /// Ends the input: a calibration still collecting is finished with what it has.
    pub fn finish(mut self, method: Method) -> ReplayReport {
        self.finish_calibration();
        let status = self.session.status();
        ReplayReport {
            method,
            result: self.result,
            failure: status.failure.clone(),
            frames: self.counts,
            status,
            config: self.session.config().clone(),
            samples: self.session.samples().to_vec(),
        }
    }
}

/// Replays `session`. A calibration still collecting when the frames run out is
/// finished with the samples it has. `progress` is called with the fraction of
/// frames done.
pub fn replay(
    session: &RecordedSession,
    options: ReplayOptions,
    mut progress: impl FnMut(f64),
) -> Result<ReplayReport, String> {
    let method = options.method;
    let config = session.info.calibration_config(&CalibrationConfig {
        method,
        sample_count: options
            .sample_count
            .unwrap_or(session.frames.len())
            .clamp(1, MAX_SAMPLE_COUNT),
        camera_latency_us: options.camera_latency_us,
        level_with_gravity: options.level_with_gravity,
        convergence: Convergence {
            min_samples: options
                .min_samples
                .unwrap_or(Convergence::default().min_samples)
                .max(1),
            ..Convergence::default()
        },
        ..CalibrationConfig::default()
    });
    let info_path = session.folder.join("session.json");
    let mut pipeline = Pipeline::new(config, session.info.dictionary, session.info.camera)
        .map_err(|e| format!("{}: {e}", info_path.display()))?;
    let mut next_pose = 0;
    let mut next_accel = 0;
    let n = session.frames.len();
    for (i, frame) in session.frames.iter().enumerate() {
        // The accelerometer readings up to the frame, as a live source delivers them.
        let upto =
            session.accel[next_accel..].partition_point(|a| a.timestamp_us <= frame.timestamp_us);
        pipeline
            .feed_accel(&session.accel[next_accel..next_accel + upto])
            .map_err(|e| format!("{}: {e}", session.folder.join("accel.csv").display()))?;
        next_accel += upto;
        // Every VR pose up to the frame's time, and one past it so it can be interpolated.
        while next_pose < session.vr_poses.len()
            && (next_pose == 0 || session.vr_poses[next_pose - 1].timestamp_us < frame.timestamp_us)
        {
            pipeline.feed_vr_pose(&session.vr_poses[next_pose])?;
            next_pose += 1;
        }
        let image = session.load_frame(i)?;
        pipeline
            .feed_frame(frame.timestamp_us, &image)
            .map_err(|e| format!("{}: {e}", session.folder.join(&frame.file).display()))?;
        progress((i + 1) as f64 / n.max(1) as f64);
        if pipeline.result().is_some() {
            break;
        }
    }
    // Observations may still wait for a later VR pose.
    while pipeline.result().is_none() && next_pose < session.vr_poses.len() {
        pipeline.feed_vr_pose(&session.vr_poses[next_pose])?;
        next_pose += 1;
    }
    Ok(pipeline.finish(method))
}
