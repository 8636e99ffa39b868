//! Accelerometer plumbing of the level check: collects a source's
//! accelerometer samples while calibrating, and compares their mean with the
//! table marker's view of the virtual world's down ([`crate::geometry::level`]).

use super::AccelSample;
use crate::calibration::Sample;
use crate::geometry::level::{cv_to_unity_vector, level_check, mean_up, LevelCheck};
use crate::geometry::{mean_markley, Pose};
use nalgebra::Vector3;

/// Above this tilt the physical table marker is reported as mounted tilted
/// relative to its virtual twin (0.5° ≈ 9 mm at 1 m).
pub const LEVEL_WARNING_DEG: f64 = 0.5;

/// The accelerometer readings of one calibration, in the colour camera's
/// frame (Unity convention). Bounded: a calibration of a few seconds at the
/// D435i's 100–250 Hz fits many times over.
#[derive(Debug, Clone, Default)]
pub struct GravityAccumulator {
    readings: Vec<Vector3<f64>>,
}

const MAX_READINGS: usize = 16_384;

/// The level check's outcome, ready for a quality report.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelReport {
    pub check: LevelCheck,
    pub readings: usize,
    /// Set when the marker is tilted by more than [`LEVEL_WARNING_DEG`].
    pub warning: Option<String>,
}

impl GravityAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add(&mut self, samples: &[AccelSample]) {
        let room = MAX_READINGS.saturating_sub(self.readings.len());
        self.readings.extend(
            samples
                .iter()
                .take(room)
                .map(|s| cv_to_unity_vector(&s.camera_cv)),
        );
    }

    pub fn len(&self) -> usize {
        self.readings.len()
    }

    pub fn is_empty(&self) -> bool {
        self.readings.is_empty()
    }

    pub fn clear(&mut self) {
        self.readings.clear();
    }

    /// Compares the mean gravity with the virtual down seen through the table
    /// marker in `samples` (their mean `camera_from_table_marker` rotation).
    pub fn check(
        &self,
        world_from_table_marker: &Pose,
        samples: &[Sample],
    ) -> Result<LevelReport, String> {
        let up = mean_up(&self.readings).map_err(|e| match self.readings.len() {
            0 => "no accelerometer readings: the source has no motion stream".to_owned(),
            _ => format!("level check: {e}"),
        })?;
        let rotations: Vec<_> = samples
            .iter()
            .map(|s| s.camera_from_table_marker.rotation)
            .collect();
        let rotation = mean_markley(&rotations, None)
            .map_err(|e| format!("level check: table marker poses: {e}"))?;
        let camera_from_table_marker = Pose::new(rotation, Vector3::zeros());
        let check = level_check(up, world_from_table_marker, &camera_from_table_marker);
        let warning = (check.angle_deg > LEVEL_WARNING_DEG).then(|| {
            format!(
                "the table marker is mounted {:.2}° off its virtual twin relative to gravity \
                 (≈ {:.0} mm at 1 m): level it, or move its twin in the scene",
                check.angle_deg,
                check.error_mm_at(1.0)
            )
        });
        Ok(LevelReport {
            check,
            readings: self.readings.len(),
            warning,
        })
    }
}
