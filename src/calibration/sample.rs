use super::uncertainty::MarkerPoseNoise;
use super::CalibrationConfig;
use crate::geometry::Pose;

/// One camera frame with both markers seen, paired with the VR pose at that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub timestamp_us: i64,
    /// As the detector gives it, converted to Unity convention.
    pub camera_from_table_marker: Pose,
    pub camera_from_head_marker: Pose,
    /// The other planar (IPPE) solution of each marker, when the detector found one.
    /// A small or distant marker has two nearly equally good poses; `calibrate`
    /// picks, per sample, the one consistent with the rest (see `resolve_ambiguities`).
    pub camera_from_table_marker_alt: Option<Pose>,
    pub camera_from_head_marker_alt: Option<Pose>,
    /// VR tracking at the frame's timestamp.
    pub world_from_rig: Pose,
    pub rig_from_center_eye: Pose,
    /// The noise of each marker pose (and of its alternative), when the
    /// detector gave one: the error model of the standard errors. Without
    /// it the standard errors come from the samples' spread alone.
    pub table_noise: Option<MarkerPoseNoise>,
    pub head_noise: Option<MarkerPoseNoise>,
    pub table_noise_alt: Option<MarkerPoseNoise>,
    pub head_noise_alt: Option<MarkerPoseNoise>,
    /// What the detector saw of the two markers: the choice between the
    /// planar solutions and the error model's correlations use it.
    pub detection: SampleDetection,
}

/// Per sample, the detector's view of the two markers. The default (all 0,
/// or unknown) is what a pose fed from outside the plugin's detector has.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleDetection {
    /// RMS reprojection error of each marker's kept solution and of its
    /// alternative (px); an alternative's is ∞ when there was none, and both
    /// are 0 when unknown.
    pub table_reprojection_px: [f64; 2],
    pub head_reprojection_px: [f64; 2],
    /// Shortest side of the head marker in the image (px); 0 when unknown.
    pub head_width_px: f64,
}

impl SampleDetection {
    /// From the two observed poses of a frame.
    pub fn of(table: &ObservedPose, head: &ObservedPose) -> Self {
        let known = |w: f64| if w.is_finite() { w } else { 0.0 };
        SampleDetection {
            table_reprojection_px: [
                table.reprojection_error_px,
                table.alternative_reprojection_error_px,
            ],
            head_reprojection_px: [
                head.reprojection_error_px,
                head.alternative_reprojection_error_px,
            ],
            head_width_px: known(head.width_px),
        }
    }
}

/// A marker pose as a planar detector reports it: the best solution and, when
/// it found a distinct one, the alternative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedPose {
    pub best: Pose,
    pub alternative: Option<Pose>,
    /// RMS reprojection error of `best` (px); 0 when unknown.
    pub reprojection_error_px: f64,
    /// RMS reprojection error of `alternative` (px); ∞ when there is none.
    pub alternative_reprojection_error_px: f64,
    /// Shortest side of the marker in the image (px); infinite when unknown.
    pub width_px: f64,
    /// The two planar solutions explain the corners about equally well.
    pub ambiguous: bool,
    /// The noise of `best` and of `alternative` (see [`MarkerPoseNoise`]).
    pub noise: Option<MarkerPoseNoise>,
    pub alternative_noise: Option<MarkerPoseNoise>,
}

impl From<Pose> for ObservedPose {
    /// A pose from outside the plugin's detector: nothing known to gate on.
    fn from(best: Pose) -> Self {
        ObservedPose {
            best,
            alternative: None,
            reprojection_error_px: 0.0,
            alternative_reprojection_error_px: f64::INFINITY,
            width_px: f64::INFINITY,
            ambiguous: false,
            noise: None,
            alternative_noise: None,
        }
    }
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
