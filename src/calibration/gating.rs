//! Why a frame gives no sample, and the counts of each reason.

use serde::Serialize;

/// Why a camera frame did not become a calibration sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rejection {
    TableMarkerNotSeen,
    HeadMarkerNotSeen,
    /// The same id was decoded twice: which one is the real marker is unknown.
    DuplicateId,
    /// Outside the buffered VR poses' time span, or in a gap of them.
    NoVrPose,
    /// A marker pose reprojects worse than `gates.max_reprojection_error_px`.
    ReprojectionError,
    /// A marker is smaller in the image than `gates.min_marker_width_px`.
    MarkerTooSmall,
    /// Ambiguous pose while `gates.reject_ambiguous` is set.
    Ambiguous,
    /// The head moved or turned faster than the gates allow.
    HeadMoving,
    /// A marker was decoded but its sides could not be measured (partly
    /// hidden, cut by the image border): its corners are not precise enough.
    MarkerNotRefined,
}

/// Frames rejected, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct RejectionCounts {
    pub table_marker_not_seen: u64,
    pub head_marker_not_seen: u64,
    pub duplicate_id: u64,
    pub no_vr_pose: u64,
    pub reprojection_error: u64,
    pub marker_too_small: u64,
    pub ambiguous: u64,
    pub head_moving: u64,
    pub marker_not_refined: u64,
}

impl RejectionCounts {
    pub fn count(&mut self, r: Rejection) {
        *match r {
            Rejection::TableMarkerNotSeen => &mut self.table_marker_not_seen,
            Rejection::HeadMarkerNotSeen => &mut self.head_marker_not_seen,
            Rejection::DuplicateId => &mut self.duplicate_id,
            Rejection::NoVrPose => &mut self.no_vr_pose,
            Rejection::ReprojectionError => &mut self.reprojection_error,
            Rejection::MarkerTooSmall => &mut self.marker_too_small,
            Rejection::Ambiguous => &mut self.ambiguous,
            Rejection::HeadMoving => &mut self.head_moving,
            Rejection::MarkerNotRefined => &mut self.marker_not_refined,
        } += 1;
    }

    pub fn total(&self) -> u64 {
        self.table_marker_not_seen
            + self.head_marker_not_seen
            + self.duplicate_id
            + self.no_vr_pose
            + self.reprojection_error
            + self.marker_too_small
            + self.ambiguous
            + self.head_moving
            + self.marker_not_refined
    }

    /// Frames that did not see both markers.
    pub fn markers_not_seen(&self) -> u64 {
        self.table_marker_not_seen
            + self.head_marker_not_seen
            + self.duplicate_id
            + self.marker_not_refined
    }
}
