//! Pairs a camera frame with the VR tracking at its capture time, for the
//! drift watch.

use super::watch_types::WatchInput;
use super::{CalibrationSession, ObservedPose};

/// How a frame pairs with the VR tracking (see [`pair`]). Returned by value
/// once per frame: boxing the input would allocate on the hot path.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Pairing {
    Ready(WatchInput),
    /// No VR pose newer than the frame yet: feed it again after the next pose.
    Wait,
    /// The frame is outside the buffered VR poses (or in a gap of them).
    NoVrPose,
}

/// Pairs a frame (its timestamp as stamped, before latency compensation)
/// with the session's VR tracking at its capture time.
pub fn pair(
    session: &CalibrationSession,
    frame_timestamp_us: i64,
    table: Option<ObservedPose>,
    head: ObservedPose,
) -> Pairing {
    let Some(captured) = frame_timestamp_us.checked_sub(session.config().camera_latency_us) else {
        return Pairing::NoVrPose;
    };
    if session
        .latest_vr_timestamp_us()
        .is_none_or(|t| t < captured)
    {
        return Pairing::Wait;
    }
    match session.vr_pose_at(captured) {
        Some(vr) => Pairing::Ready(WatchInput {
            timestamp_us: captured,
            rig_from_center_eye: vr.rig_from_center_eye,
            head_speed: session.head_speed_at(captured),
            table,
            head,
        }),
        None => Pairing::NoVrPose,
    }
}
