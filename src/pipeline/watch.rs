//! `vrparity watch`: calibrate on a recorded session's first frames, then
//! run the drift watch (issue 17) over the rest, as the plugin's worker does.

use super::Pipeline;
use crate::calibration::watch::{pair, Pairing};
use crate::calibration::{
    CalibrationConfig, CalibrationResult, Convergence, Detection, DriftWatch, Method, WatchFrame,
    WatchSettings, WatchStatus,
};
use crate::camera::RecordedSession;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct WatchReport {
    pub calibrate_frames: usize,
    pub calibration: CalibrationResult,
    /// Frames after the calibration's.
    pub frames_after_calibration: usize,
    /// Frames with the head marker that could not be paired with a VR pose.
    pub frames_without_vr_pose: u64,
    /// Frames without the head marker (nothing to test).
    pub frames_without_head_marker: u64,
    /// Timestamp (capture time) of the first detection, of any kind.
    pub first_drift_us: Option<i64>,
    pub threshold: f64,
    pub detections: Vec<Detection>,
    pub frames: Vec<WatchFrame>,
    pub status: WatchStatus,
}

/// Calibrates on the first `calibrate_frames` frames of `session` and watches the rest.
pub fn watch_recorded(
    session: &RecordedSession,
    calibrate_frames: usize,
    method: Method,
    settings: WatchSettings,
) -> Result<WatchReport, String> {
    let n = session.frames.len();
    if calibrate_frames == 0 || calibrate_frames >= n {
        return Err(format!(
            "--calibrate-frames {calibrate_frames} must be at least 1 and less than the session's {n} frames"
        ));
    }
    let config = session.info.calibration_config(&CalibrationConfig {
        method,
        sample_count: calibrate_frames.min(crate::calibration::MAX_SAMPLE_COUNT),
        // On all of them: not stopped at the precision targets after the
        // first 10 (the watch then learns its reference from more samples).
        convergence: Convergence {
            min_samples: calibrate_frames.min(crate::calibration::MAX_SAMPLE_COUNT),
            ..Convergence::default()
        },
        ..CalibrationConfig::default()
    });
    let info_path = session.folder.join("session.json");
    let mut pipeline = Pipeline::new(config.clone(), session.info.dictionary, session.info.camera)
        .map_err(|e| format!("{}: {e}", info_path.display()))?;
    let mut watch: Option<DriftWatch> = None;
    let mut next_pose = 0;
    let mut report_frames = Vec::new();
    let mut detections = Vec::new();
    let (mut without_vr, mut without_head) = (0, 0);
    for (i, frame) in session.frames.iter().enumerate() {
        while next_pose < session.vr_poses.len()
            && (next_pose == 0 || session.vr_poses[next_pose - 1].timestamp_us < frame.timestamp_us)
        {
            pipeline.feed_vr_pose(&session.vr_poses[next_pose])?;
            next_pose += 1;
        }
        let image = session.load_frame(i)?;
        let where_ = || session.folder.join(&frame.file).display().to_string();
        if i < calibrate_frames {
            pipeline
                .feed_frame(frame.timestamp_us, &image)
                .map_err(|e| format!("{}: {e}", where_()))?;
            continue;
        }
        if watch.is_none() {
            let Some(&result) = pipeline.finish_calibration() else {
                return Err(format!(
                    "{}: no calibration from the first {calibrate_frames} frames: {}",
                    session.folder.display(),
                    pipeline.status().failure.unwrap_or_default()
                ));
            };
            watch = Some(
                DriftWatch::from_calibration(
                    config.clone(),
                    result.world_from_rig,
                    pipeline.session().samples(),
                    settings,
                )
                .map_err(|e| e.to_string())?,
            );
        }
        let w = watch.as_mut().expect("created above");
        let processor = pipeline.processor_mut();
        processor.begin_frame(frame.timestamp_us);
        let observation = processor
            .process(&image)
            .map_err(|e| format!("{}: {e}", where_()))?;
        let (table, head) = observation.watch_poses();
        let Some(head) = head else {
            without_head += 1;
            continue;
        };
        match pair(pipeline.session(), frame.timestamp_us, table, head) {
            Pairing::Ready(input) => {
                let (f, d) = w
                    .observe(&input)
                    .map_err(|e| format!("{}: {e}", where_()))?;
                report_frames.extend(f);
                detections.extend(d);
            }
            Pairing::Wait | Pairing::NoVrPose => without_vr += 1,
        }
    }
    let w = watch.expect("calibrate_frames < frames");
    Ok(WatchReport {
        calibrate_frames,
        calibration: *pipeline.result().expect("calibrated"),
        frames_after_calibration: n - calibrate_frames,
        frames_without_vr_pose: without_vr,
        frames_without_head_marker: without_head,
        first_drift_us: detections.first().map(|d| d.timestamp_us),
        threshold: w.threshold(),
        detections,
        frames: report_frames,
        status: w.status(),
    })
}
