//! The accelerometer level check of a calibration (D435i): collects the
//! camera's accelerometer readings while calibrating, compares their mean with
//! the table marker's view of the virtual world's down
//! ([`crate::geometry::level`]), and — as an option — levels the real branch
//! with gravity.
//!
//! Core math: no OpenCV, no pointers. The readings come from a source
//! (`camera::RealSenseSource`), a recorded session or the host (`vrp_feed_accel`).

use super::Sample;
use crate::geometry::level::{cv_to_unity_vector, level_check, mean_up_of, LevelCheck};
use crate::geometry::{mean_robust_in, AverageScratch, GeometryError, Pose};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::fmt;

/// Above this tilt the physical table marker is reported as mounted tilted
/// relative to its virtual twin (0.5° ≈ 9 mm at 1 m).
pub const LEVEL_WARNING_DEG: f64 = 0.5;

/// One accelerometer sample: the specific force (m/s², "up" at rest) in the
/// colour camera's frame, OpenCV convention (+X right, +Y down, +Z forward),
/// as librealsense reports it once rotated by the IMU→colour extrinsics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelSample {
    /// On the clock of the frames (the feeding clock).
    pub timestamp_us: i64,
    pub camera_cv: Vector3<f64>,
}

impl AccelSample {
    pub fn is_finite(&self) -> bool {
        self.camera_cv.iter().all(|v| v.is_finite())
    }
}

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
/// Table-marker rotations further than k·MAD from their median are left out
/// of the virtual up (a flipped planar pose).
const K_MAD: f64 = 3.0;
const ROTATION_FLOOR_RAD: f64 = 1e-6;

/// The level check's outcome, ready for a quality report.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelReport {
    pub check: LevelCheck,
    pub readings: usize,
    /// Set when the marker is tilted by more than [`LEVEL_WARNING_DEG`].
    pub warning: Option<String>,
}

/// The level check's outcome without its sentences: what a calibration's
/// convergence check needs, computed without allocating.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelSummary {
    pub check: LevelCheck,
    pub readings: usize,
    /// The marker is tilted by more than [`LEVEL_WARNING_DEG`].
    pub tilted: bool,
}

/// Why there is no level check; `Display` gives the sentence of
/// [`GravityAccumulator::check`].
#[derive(Debug, Clone, PartialEq)]
pub enum LevelFailure {
    NoSamples,
    /// No reading at all: the source has no motion stream.
    NoReadings,
    /// Readings, but none from the time the samples were taken.
    NoReadingsInWindow,
    /// The readings of the window do not give gravity.
    Readings(GeometryError),
    /// The table marker's poses have no robust mean.
    TableMarkerPoses(GeometryError),
}

impl fmt::Display for LevelFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LevelFailure::NoSamples => write!(f, "level check: no calibration samples"),
            LevelFailure::NoReadings => {
                write!(
                    f,
                    "no accelerometer readings: the source has no motion stream"
                )
            }
            LevelFailure::NoReadingsInWindow => write!(
                f,
                "no accelerometer readings while the calibration samples were taken"
            ),
            LevelFailure::Readings(e) => write!(f, "level check: {e}"),
            LevelFailure::TableMarkerPoses(e) => write!(f, "level check: table marker poses: {e}"),
        }
    }
}

/// Buffers of the level check, kept by a session that checks after every
/// sample: grown to the sample limit, the check allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct LevelScratch {
    rotations: Vec<UnitQuaternion<f64>>,
    average: AverageScratch,
}

impl LevelScratch {
    /// Grows the buffers to hold `samples` samples (never shrinks them).
    pub fn reserve(&mut self, samples: usize) {
        crate::geometry::reserve_total(&mut self.rotations, samples);
        self.average.reserve(samples);
    }
}

impl GravityAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add(&mut self, samples: &[AccelSample]) {
        if self.readings.capacity() == 0 && !samples.is_empty() {
            // The ring's full size at once: it fills in a minute at 250 Hz,
            // and doubling its way there would allocate on a dozen feeds.
            self.readings.reserve_exact(MAX_READINGS);
        }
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
    /// (the robust mean `camera_from_table_marker` rotation: a flipped pose
    /// does not move it).
    pub fn check(
        &self,
        world_from_table_marker: &Pose,
        samples: &[Sample],
    ) -> Result<LevelReport, String> {
        let summary = self
            .check_in(
                world_from_table_marker,
                samples,
                &mut LevelScratch::default(),
            )
            .map_err(|e| e.to_string())?;
        let check = summary.check;
        let warning = summary.tilted.then(|| {
            format!(
                "the table marker is mounted {:.2}° off its virtual twin relative to gravity \
                 (≈ {:.0} mm at 1 m): level it, or move its twin in the scene",
                check.angle_deg,
                check.error_mm_at(1.0)
            )
        });
        Ok(LevelReport {
            check,
            readings: summary.readings,
            warning,
        })
    }

    /// [`Self::check`] in the caller's buffers, without the sentences.
    pub fn check_in(
        &self,
        world_from_table_marker: &Pose,
        samples: &[Sample],
        scratch: &mut LevelScratch,
    ) -> Result<LevelSummary, LevelFailure> {
        let first = samples.iter().map(|s| s.timestamp_us).min();
        let last = samples.iter().map(|s| s.timestamp_us).max();
        let (Some(first), Some(last)) = (first, last) else {
            return Err(LevelFailure::NoSamples);
        };
        let window = first.saturating_sub(WINDOW_MARGIN_US)..=last.saturating_add(WINDOW_MARGIN_US);
        let in_window = self
            .readings
            .iter()
            .filter(|(t, _)| window.contains(t))
            .map(|(_, r)| r);
        let (up, readings) = mean_up_of(in_window).map_err(|e| match e {
            _ if self.readings.is_empty() => LevelFailure::NoReadings,
            // Only an empty window gives `Empty`.
            GeometryError::Empty => LevelFailure::NoReadingsInWindow,
            e => LevelFailure::Readings(e),
        })?;
        let s = scratch;
        s.rotations.clear();
        s.rotations
            .extend(samples.iter().map(|s| s.camera_from_table_marker.rotation));
        let rotation = mean_robust_in(&s.rotations, K_MAD, ROTATION_FLOOR_RAD, &mut s.average)
            .map_err(LevelFailure::TableMarkerPoses)?
            .mean;
        let camera_from_table_marker = Pose::new(rotation, Vector3::zeros());
        let check = level_check(up, world_from_table_marker, &camera_from_table_marker);
        Ok(LevelSummary {
            check,
            readings,
            tilted: check.angle_deg > LEVEL_WARNING_DEG,
        })
    }
}

/// The samples with the real branch levelled with gravity.
///
/// The physical marker is rotated about its own centre relative to its twin,
/// so each `camera_from_table_marker` (and its alternative planar solution)
/// keeps its translation and has its rotation pre-multiplied, in the camera
/// frame, by `levelling⁻¹`: with `levelling` taking the measured up onto the
/// virtual one ([`LevelCheck::levelling_rotation`]), the virtual up seen
/// through the levelled marker is the measured up, and
/// `world_from_camera = world_from_table_marker · camera_from_table_marker⁻¹`
/// maps the measured up onto world +Y. A common left factor keeps the
/// distances between the table solutions, so ambiguity resolution picks the
/// same ones.
pub fn level_samples(samples: &[Sample], levelling: &UnitQuaternion<f64>) -> Vec<Sample> {
    let mut out = samples.to_vec();
    level_in_place(&mut out, levelling);
    out
}

/// [`level_samples`] in place.
pub fn level_in_place(samples: &mut [Sample], levelling: &UnitQuaternion<f64>) {
    let inverse = levelling.inverse();
    let level = |p: Pose| Pose::new(inverse * p.rotation, p.translation);
    for s in samples {
        s.camera_from_table_marker = level(s.camera_from_table_marker);
        s.camera_from_table_marker_alt = s.camera_from_table_marker_alt.map(level);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::{calibrate, CalibrationConfig};
    use crate::geometry::yaw_rotation;
    use nalgebra::{Unit, UnitQuaternion};

    fn sample(timestamp_us: i64) -> Sample {
        Sample {
            timestamp_us,
            camera_from_table_marker: Pose::IDENTITY,
            camera_from_head_marker: Pose::IDENTITY,
            camera_from_table_marker_alt: None,
            camera_from_head_marker_alt: None,
            world_from_rig: Pose::IDENTITY,
            rig_from_center_eye: Pose::IDENTITY,
            table_noise: None,
            head_noise: None,
            table_noise_alt: None,
            head_noise_alt: None,
            detection: Default::default(),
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

    #[test]
    fn a_flipped_table_pose_does_not_move_the_check() {
        let mut g = GravityAccumulator::new();
        g.add(&[accel(0, Vector3::y())]);
        let mut samples: Vec<Sample> = (0..9).map(|i| sample(i * 1000)).collect();
        samples[4].camera_from_table_marker =
            Pose::from_rotation(UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.6));
        let report = g.check(&Pose::IDENTITY, &samples).unwrap();
        assert!(report.check.angle_deg < 1e-6, "{}", report.check.angle_deg);
    }

    /// Exact observations of a rig whose physical table marker is mounted
    /// tilted about a horizontal (world) axis through its centre, and the exact
    /// accelerometer reading of the camera.
    struct TiltedRig {
        config: CalibrationConfig,
        world_from_rig_true: Pose,
        samples: Vec<Sample>,
        gravity: GravityAccumulator,
    }

    fn tilted_rig(tilt_deg: f64) -> TiltedRig {
        let world_from_table_marker = Pose::new(
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.4)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -0.3),
            Vector3::new(0.1, 0.9, 0.0),
        );
        let config = CalibrationConfig {
            world_from_table_marker,
            ..CalibrationConfig::default()
        };
        let world_from_camera = Pose::new(
            UnitQuaternion::from_euler_angles(0.25, 0.1, 0.05),
            Vector3::new(0.2, 1.3, -2.0),
        );
        // The real marker: its twin rotated about its own centre by a tilt about
        // a horizontal world axis.
        let axis = Unit::new_normalize(Vector3::new(0.6, 0.0, 0.8));
        let world_tilt = UnitQuaternion::from_axis_angle(&axis, tilt_deg.to_radians());
        let world_from_real_table = Pose::new(
            world_tilt * world_from_table_marker.rotation,
            world_from_table_marker.translation,
        );
        let world_from_rig_true = Pose::new(yaw_rotation(1.1), Vector3::new(0.5, 0.0, 1.2));
        let world_from_rig_current = Pose::new(yaw_rotation(0.3), Vector3::new(-0.4, 0.1, 0.2));
        let camera_from_table = world_from_camera.inverse() * world_from_real_table;
        let samples: Vec<Sample> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.1;
                let rig_from_center_eye = Pose::new(
                    UnitQuaternion::from_euler_angles(0.1 * t.sin(), 2.0 + 0.2 * t, 0.05),
                    Vector3::new(0.3 * t, 1.6 + 0.02 * t.cos(), -0.1 * t),
                );
                let camera_from_head = world_from_camera.inverse()
                    * world_from_rig_true
                    * rig_from_center_eye
                    * config.center_eye_from_head_marker;
                Sample {
                    timestamp_us: i * 100_000,
                    camera_from_table_marker: camera_from_table,
                    camera_from_head_marker: camera_from_head,
                    camera_from_table_marker_alt: None,
                    camera_from_head_marker_alt: None,
                    world_from_rig: world_from_rig_current,
                    rig_from_center_eye,
                    table_noise: None,
                    head_noise: None,
                    table_noise_alt: None,
                    head_noise_alt: None,
                    detection: Default::default(),
                }
            })
            .collect();
        let up_camera = world_from_camera.rotation.inverse() * Vector3::y();
        let mut gravity = GravityAccumulator::new();
        gravity.add(&[AccelSample {
            timestamp_us: 0,
            camera_cv: cv_to_unity_vector(&up_camera) * 9.80665,
        }]);
        TiltedRig {
            config,
            world_from_rig_true,
            samples,
            gravity,
        }
    }

    fn rig_error(a: &Pose, b: &Pose) -> f64 {
        a.angle_to(b) + (a.translation - b.translation).norm()
    }

    #[test]
    fn levelling_exact_observations_of_a_tilted_marker_gives_the_exact_rig() {
        let rig = tilted_rig(1.5);
        let report = rig
            .gravity
            .check(&rig.config.world_from_table_marker, &rig.samples)
            .unwrap();
        assert!(
            (report.check.angle_deg - 1.5).abs() < 1e-9,
            "{}",
            report.check.angle_deg
        );
        assert!(report.warning.is_some());

        let unlevelled = calibrate(&rig.config, &rig.samples).unwrap();
        let err = rig_error(&unlevelled.world_from_rig, &rig.world_from_rig_true);
        assert!(err > 1e-2, "the tilt must matter: {err}");

        let levelled_samples = level_samples(&rig.samples, &report.check.levelling_rotation());
        // The levelled samples see the virtual up where gravity is.
        let again = rig
            .gravity
            .check(&rig.config.world_from_table_marker, &levelled_samples)
            .unwrap();
        assert!(again.check.angle_deg < 1e-9, "{}", again.check.angle_deg);
        let levelled = calibrate(&rig.config, &levelled_samples).unwrap();
        let err = rig_error(&levelled.world_from_rig, &rig.world_from_rig_true);
        assert!(err < 1e-9, "levelled result off by {err}");
        assert!(levelled.quality.discarded_tilt_deg < 1e-6);
        // Translations are kept; the alternative solution is levelled too.
        let s = &rig.samples[0];
        let with_alt = Sample {
            camera_from_table_marker_alt: Some(s.camera_from_table_marker),
            ..*s
        };
        let l = level_samples(&[with_alt], &report.check.levelling_rotation())[0];
        assert_eq!(
            l.camera_from_table_marker.translation,
            s.camera_from_table_marker.translation
        );
        assert_eq!(
            l.camera_from_table_marker_alt,
            Some(l.camera_from_table_marker)
        );
        assert_eq!(l.camera_from_head_marker, s.camera_from_head_marker);
    }

    #[test]
    fn levelling_an_untilted_marker_changes_nothing() {
        let rig = tilted_rig(0.0);
        let report = rig
            .gravity
            .check(&rig.config.world_from_table_marker, &rig.samples)
            .unwrap();
        assert!(report.check.angle_deg < 1e-9);
        assert_eq!(report.warning, None);
        let levelled = level_samples(&rig.samples, &report.check.levelling_rotation());
        let a = calibrate(&rig.config, &rig.samples).unwrap();
        let b = calibrate(&rig.config, &levelled).unwrap();
        assert!(rig_error(&a.world_from_rig, &b.world_from_rig) < 1e-9);
        assert!(rig_error(&a.world_from_rig, &rig.world_from_rig_true) < 1e-9);
    }
}
