//! Accelerometer plumbing of the level check: collects a source's
//! accelerometer samples while calibrating, and compares their mean with the
//! table marker's view of the virtual world's down ([`crate::geometry::level`]).

use super::AccelSample;
use crate::calibration::Sample;
use crate::geometry::level::{cv_to_unity_vector, level_check, mean_up, LevelCheck};
use crate::geometry::{mean_markley, Pose};
use nalgebra::Vector3;
use std::collections::VecDeque;

/// Above this tilt the physical table marker is reported as mounted tilted
/// relative to its virtual twin (0.5° ≈ 9 mm at 1 m).
pub const LEVEL_WARNING_DEG: f64 = 0.5;

/// The recent accelerometer readings of a source, in the colour camera's
/// frame (Unity convention), with their timestamps. A ring: the oldest go
/// first; a calibration of a few seconds at the D435i's 100–250 Hz fits many
/// times over. The check uses the readings taken while its samples were.
#[derive(Debug, Clone, Default)]
pub struct GravityAccumulator {
    readings: VecDeque<(i64, Vector3<f64>)>,
}

const MAX_READINGS: usize = 16_384;
/// Readings this close before the first or after the last sample still count (µs).
const WINDOW_MARGIN_US: i64 = 500_000;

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
        for s in samples {
            if self.readings.len() == MAX_READINGS {
                self.readings.pop_front();
            }
            self.readings
                .push_back((s.timestamp_us, cv_to_unity_vector(&s.camera_cv)));
        }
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

    /// Compares the mean gravity while `samples` were taken (their time span,
    /// ± 0.5 s) with the virtual down seen through the table marker in them
    /// (their mean `camera_from_table_marker` rotation).
    pub fn check(
        &self,
        world_from_table_marker: &Pose,
        samples: &[Sample],
    ) -> Result<LevelReport, String> {
        let first = samples.iter().map(|s| s.timestamp_us).min();
        let last = samples.iter().map(|s| s.timestamp_us).max();
        let (Some(first), Some(last)) = (first, last) else {
            return Err("level check: no calibration samples".into());
        };
        let window = first.saturating_sub(WINDOW_MARGIN_US)..=last.saturating_add(WINDOW_MARGIN_US);
        let readings: Vec<_> = self
            .readings
            .iter()
            .filter(|(t, _)| window.contains(t))
            .map(|(_, r)| *r)
            .collect();
        let up = mean_up(&readings).map_err(|e| match (self.readings.len(), readings.len()) {
            (0, _) => "no accelerometer readings: the source has no motion stream".to_owned(),
            (_, 0) => {
                "no accelerometer readings while the calibration samples were taken".to_owned()
            }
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
            readings: readings.len(),
            warning,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn sample(timestamp_us: i64) -> Sample {
        Sample {
            timestamp_us,
            camera_from_table_marker: Pose::IDENTITY,
            camera_from_head_marker: Pose::IDENTITY,
            camera_from_table_marker_alt: None,
            camera_from_head_marker_alt: None,
            world_from_rig: Pose::IDENTITY,
            rig_from_center_eye: Pose::IDENTITY,
        }
    }

    fn accel(timestamp_us: i64, up_unity: Vector3<f64>) -> AccelSample {
        AccelSample {
            timestamp_us,
            camera_cv: cv_to_unity_vector(&up_unity) * 9.81,
        }
    }

    #[test]
    fn only_readings_taken_during_the_samples_count() {
        // Marker and world aligned: virtual up is the camera's +Y.
        let tilted =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()) * Vector3::y();
        let mut g = GravityAccumulator::new();
        // Long before the calibration the camera stood tilted by 2°; level during it.
        g.add(&[accel(0, tilted), accel(1_000_000, tilted)]);
        g.add(&[
            accel(10_000_000, Vector3::y()),
            accel(10_500_000, Vector3::y()),
        ]);
        let report = g
            .check(&Pose::IDENTITY, &[sample(10_000_000), sample(10_400_000)])
            .unwrap();
        assert_eq!(report.readings, 2);
        assert!(report.check.angle_deg < 1e-9, "{}", report.check.angle_deg);
        assert_eq!(report.warning, None);
        let report = g.check(&Pose::IDENTITY, &[sample(500_000)]).unwrap();
        assert!((report.check.angle_deg - 2.0).abs() < 1e-9);
        assert!(report.warning.unwrap().contains("2.00°"));
        let e = g.check(&Pose::IDENTITY, &[sample(5_000_000)]).unwrap_err();
        assert!(
            e.contains("while the calibration samples were taken"),
            "{e}"
        );
        assert!(GravityAccumulator::new()
            .check(&Pose::IDENTITY, &[sample(0)])
            .unwrap_err()
            .contains("no motion stream"));
    }
}
