//! Replays a recorded session through the same detection and calibration path
//! as the plugin: VR poses and frames are fed in timestamp order.

use super::RecordedSession;
use crate::calibration::{
    CalibrationConfig, CalibrationResult, CalibrationSession, Method, SessionStatus,
    MAX_SAMPLE_COUNT,
};
use crate::vision::{FrameProcessor, FrameRejection};
use serde::Serialize;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameCounts {
    pub frames: usize,
    pub usable: usize,
    pub table_marker_not_seen: usize,
    pub head_marker_not_seen: usize,
    pub duplicate_id: usize,
    pub ambiguous_pose: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub method: Method,
    pub result: Option<CalibrationResult>,
    pub failure: Option<String>,
    pub frames: FrameCounts,
    pub status: SessionStatus,
}

/// Replays `session`. `sample_count` defaults to every frame of the session; a
/// calibration still collecting when the frames run out is finished with the
/// samples it has. `progress` is called with the fraction of frames done.
pub fn replay(
    session: &RecordedSession,
    method: Method,
    sample_count: Option<usize>,
    mut progress: impl FnMut(f64),
) -> Result<ReplayReport, String> {
    let config = session.info.calibration_config(&CalibrationConfig {
        method,
        sample_count: sample_count
            .unwrap_or(session.frames.len())
            .clamp(1, MAX_SAMPLE_COUNT),
        ..CalibrationConfig::default()
    });
    let mut calibration = CalibrationSession::new(config);
    calibration.begin().map_err(|e| e.to_string())?;
    let info = &session.info;
    let mut processor = FrameProcessor::new(
        info.dictionary,
        info.camera,
        info.table_marker,
        info.head_marker,
    )
    .map_err(|e| format!("{}: {e}", session.folder.join("session.json").display()))?;
    let mut counts = FrameCounts::default();
    let mut result = None;
    let mut next_pose = 0;
    let n = session.frames.len();
    for (i, frame) in session.frames.iter().enumerate() {
        // Every VR pose up to the frame's time, and one past it so it can be interpolated.
        while next_pose < session.vr_poses.len()
            && (next_pose == 0 || session.vr_poses[next_pose - 1].timestamp_us < frame.timestamp_us)
        {
            let p = &session.vr_poses[next_pose];
            if let Some(r) = calibration
                .feed_vr_pose(p.timestamp_us, p.world_from_rig, p.rig_from_center_eye)
                .map_err(|e| e.to_string())?
            {
                result.get_or_insert(r);
            }
            next_pose += 1;
        }
        let image = session.load_frame(i)?;
        let observation = processor
            .process(&image)
            .map_err(|e| format!("{}: {e}", session.folder.join(&frame.file).display()))?;
        counts.frames += 1;
        match observation.sample_poses() {
            Ok((table, head)) => {
                counts.usable += 1;
                if let Some(r) = calibration
                    .feed_observation(frame.timestamp_us, table, head)
                    .map_err(|e| e.to_string())?
                {
                    result.get_or_insert(r);
                }
            }
            Err(FrameRejection::TableMarkerNotSeen) => counts.table_marker_not_seen += 1,
            Err(FrameRejection::HeadMarkerNotSeen) => counts.head_marker_not_seen += 1,
            Err(FrameRejection::DuplicateId) => counts.duplicate_id += 1,
            Err(FrameRejection::AmbiguousPose) => counts.ambiguous_pose += 1,
        }
        progress((i + 1) as f64 / n.max(1) as f64);
        if result.is_some() {
            break;
        }
    }
    // Observations still waiting for a later VR pose: feed the rest of the poses.
    while result.is_none() && next_pose < session.vr_poses.len() {
        let p = &session.vr_poses[next_pose];
        if let Some(r) = calibration
            .feed_vr_pose(p.timestamp_us, p.world_from_rig, p.rig_from_center_eye)
            .map_err(|e| e.to_string())?
        {
            result = Some(r);
        }
        next_pose += 1;
    }
    if result.is_none() {
        result = calibration.finish_now();
    }
    let status = calibration.status();
    Ok(ReplayReport {
        method,
        result,
        failure: status.failure.clone(),
        frames: counts,
        status,
    })
}
