use super::CalibrationConfig;
use crate::geometry::Pose;

/// One camera frame with both markers seen, paired with the VR pose at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub timestamp_us: i64,
    /// As the detector gives it, converted to Unity convention.
    pub camera_from_table_marker: Pose,
    pub camera_from_head_marker: Pose,
    /// VR tracking at the frame's timestamp.
    pub world_from_rig: Pose,
    pub rig_from_center_eye: Pose,
}

impl Sample {
    /// Real branch (DESIGN §2): the camera's own pose cancels out.
    pub fn world_from_real_head_marker(&self, config: &CalibrationConfig) -> Pose {
        config.world_from_table_marker
            * self.camera_from_table_marker.inverse()
            * self.camera_from_head_marker
    }

    /// Virtual branch with a given rig pose (the sample's own, or a common reference).
    pub fn world_from_virtual_head_marker(
        &self,
        config: &CalibrationConfig,
        world_from_rig: &Pose,
    ) -> Pose {
        *world_from_rig * self.rig_from_center_eye * config.center_eye_from_head_marker
    }
}
