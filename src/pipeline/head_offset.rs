//! A recorded session through detection into the head-offset estimator
//! (`vrparity head-offset`): the same detector as the plugin's worker.

use crate::calibration::head_offset::{
    estimate_head_offset, HeadMarkerView, HeadOffsetError, HeadOffsetOptions, HeadOffsetResult,
    HeadPose,
};
use crate::camera::RecordedSession;
use crate::vision::FrameProcessor;
use serde::Serialize;

/// Frames read and what became of them before the estimator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct HeadOffsetFrames {
    pub frames: usize,
    /// Frames with one head marker and its pose: the estimator's views.
    pub with_head_marker: usize,
    /// Frames without a head-marker pose (not seen, not refined, or two of its id).
    pub head_marker_not_seen: usize,
}

#[derive(Debug, Clone)]
pub struct HeadOffsetReport {
    pub frames: HeadOffsetFrames,
    pub outcome: Result<HeadOffsetResult, HeadOffsetError>,
}

/// Detects the head marker in every frame of `session` and estimates its
/// mounting and the camera latency. The session's own
/// `center_eye_from_head_marker` is not used: the estimator needs no guess.
pub fn head_offset_from_session(
    session: &RecordedSession,
    latency_max_us: i64,
    mut progress: impl FnMut(f64),
) -> Result<HeadOffsetReport, String> {
    let info = &session.info;
    let info_path = session.folder.join("session.json");
    let mut processor = FrameProcessor::new(
        info.dictionary,
        info.camera,
        info.table_marker,
        info.head_marker,
    )
    .map_err(|e| format!("{}: {e}", info_path.display()))?;
    let mut frames = HeadOffsetFrames::default();
    let mut views: Vec<HeadMarkerView> = Vec::new();
    let n = session.frames.len();
    for (i, frame) in session.frames.iter().enumerate() {
        let image = session.load_frame(i)?;
        processor.begin_frame(frame.timestamp_us);
        let observation = processor
            .process(&image)
            .map_err(|e| format!("{}: {e}", session.folder.join(&frame.file).display()))?;
        frames.frames += 1;
        match observation.head_marker_view(frame.timestamp_us) {
            Some(v) => {
                frames.with_head_marker += 1;
                views.push(v);
            }
            None => frames.head_marker_not_seen += 1,
        }
        progress((i + 1) as f64 / n.max(1) as f64);
    }
    // Frames are listed in time order by the format; sort defensively for the estimator.
    views.sort_by_key(|v| v.timestamp_us);
    let poses: Vec<HeadPose> = session
        .vr_poses
        .iter()
        .map(|p| HeadPose {
            timestamp_us: p.timestamp_us,
            rig_from_center_eye: p.rig_from_center_eye,
        })
        .collect();
    let mut options = HeadOffsetOptions::new(info.camera, info.head_marker.size_m);
    options.latency_max_us = latency_max_us;
    Ok(HeadOffsetReport {
        frames,
        outcome: estimate_head_offset(&views, &poses, &options),
    })
}
