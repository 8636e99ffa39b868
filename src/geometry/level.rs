//! The accelerometer level check: does the physical table marker sit as its
//! virtual twin does relative to gravity?
//!
//! The calibration takes the world's orientation from the table marker: the
//! camera sees the marker, and the scene says where the marker is. The
//! virtual world's down is −Y, so the camera *believes* up is
//! `camera_from_world · (0, 1, 0)` with
//! `camera_from_world = camera_from_table_marker · inverse(world_from_table_marker)`.
//! An accelerometer on the camera measures the real up (the specific force
//! at rest points away from the Earth). The angle between the two is how far
//! the printed marker is tilted relative to its twin: every degree moves the
//! head about 17 mm at 1 m from the marker, and tilts the real branch.

use super::{GeometryError, Pose};
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Standard gravity (m/s²); a mean specific force far from it means the
/// camera moved (or the readings are not an accelerometer's).
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// The mean "up" direction of accelerometer readings (specific force, any
/// unit-consistent frame): the direction of their mean. Errors for no
/// readings, non-finite ones, or a mean whose magnitude is not within 20 % of
/// standard gravity (the camera was moving or shaking).
pub fn mean_up(readings: &[Vector3<f64>]) -> Result<Unit<Vector3<f64>>, GeometryError> {
    mean_up_of(readings).map(|(up, _)| up)
}

/// [`mean_up`] of readings given by an iterator (e.g. a time window of a ring
/// buffer, so they need not be collected first), walked once; with the
/// number of readings averaged.
pub fn mean_up_of<'a>(
    readings: impl IntoIterator<Item = &'a Vector3<f64>>,
) -> Result<(Unit<Vector3<f64>>, usize), GeometryError> {
    let (mut sum, mut count, mut finite) = (Vector3::zeros(), 0usize, true);
    for r in readings {
        finite &= r.iter().all(|v| v.is_finite());
        sum += r;
        count += 1;
    }
    if count == 0 {
        return Err(GeometryError::Empty);
    }
    if !finite {
        return Err(GeometryError::Degenerate(
            "an accelerometer reading is not finite",
        ));
    }
    let mean = sum / count as f64;
    let g = mean.norm();
    if !(0.8 * STANDARD_GRAVITY..=1.2 * STANDARD_GRAVITY).contains(&g) {
        return Err(GeometryError::Degenerate(
            "the mean acceleration is not gravity: the camera moved while it was measured",
        ));
    }
    Ok((Unit::new_normalize(mean), count))
}

/// The comparison of measured and virtual up, in the camera frame (Unity convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelCheck {
    /// Up as the accelerometer measures it.
    pub measured_up_camera: Unit<Vector3<f64>>,
    /// Up as the virtual world, seen through the table marker, puts it.
    pub virtual_up_camera: Unit<Vector3<f64>>,
    /// The angle between them (degrees).
    pub angle_deg: f64,
}

impl LevelCheck {
    /// Millimetres of error the tilt causes at `distance_m` from the marker.
    pub fn error_mm_at(&self, distance_m: f64) -> f64 {
        self.angle_deg.to_radians().tan() * distance_m * 1000.0
    }

    /// The smallest rotation, in the camera frame, that takes the measured up
    /// onto the virtual one: `world_from_camera · levelling` is the camera
    /// pose levelled with gravity (for an option that levels the real branch).
    pub fn levelling_rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::rotation_between_axis(&self.measured_up_camera, &self.virtual_up_camera)
            // Antiparallel (180°): any horizontal axis; never reached by a real check.
            .unwrap_or_else(|| {
                let axis = self.measured_up_camera.cross(&Vector3::x());
                let axis = if axis.norm() > 1e-6 {
                    axis
                } else {
                    self.measured_up_camera.cross(&Vector3::z())
                };
                UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), std::f64::consts::PI)
            })
    }
}

/// Compares the measured up (camera frame, Unity convention: +Y up) with
/// the virtual world's up seen from the table marker.
pub fn level_check(
    measured_up_camera: Unit<Vector3<f64>>,
    world_from_table_marker: &Pose,
    camera_from_table_marker: &Pose,
) -> LevelCheck {
    let camera_from_world =
        camera_from_table_marker.rotation * world_from_table_marker.rotation.inverse();
    let virtual_up_camera = Unit::new_normalize(camera_from_world * Vector3::y());
    let (a, b) = (
        measured_up_camera.into_inner(),
        virtual_up_camera.into_inner(),
    );
    // atan2 keeps precision near 0°, where acos of the dot product would not.
    let angle_deg = a.cross(&b).norm().atan2(a.dot(&b)).to_degrees();
    LevelCheck {
        measured_up_camera,
        virtual_up_camera,
        angle_deg,
    }
}

/// Accelerometer readings cross from the OpenCV camera frame with the same
/// flip as every other camera-frame vector.
pub use super::convention::cv_to_unity_vector;

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> (Pose, Pose) {
        // A camera 2 m in front of the table, looking back at it, pitched down 15°.
        let world_from_camera = Pose::new(
            UnitQuaternion::from_euler_angles(0.0, std::f64::consts::PI, 0.0)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 15f64.to_radians()),
            Vector3::new(0.2, 1.4, 2.0),
        );
        let world_from_table_marker = Pose::new(
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.3)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -1.2),
            Vector3::new(0.0, 0.8, 0.0),
        );
        (world_from_camera, world_from_table_marker)
    }

    #[test]
    fn a_level_marker_checks_at_zero_and_a_tilted_one_at_its_tilt() {
        let (world_from_camera, world_from_table_marker) = rig();
        // True up in the camera frame.
        let up = Unit::new_normalize(world_from_camera.rotation.inverse() * Vector3::y());
        let seen = world_from_camera.inverse() * world_from_table_marker;
        let level = level_check(up, &world_from_table_marker, &seen);
        assert!(level.angle_deg < 1e-9, "{}", level.angle_deg);

        // The printed marker is mounted tilted by 2° about its own X axis: the
        // camera sees it so, while the scene still says it is level.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2f64.to_radians());
        let seen_tilted =
            world_from_camera.inverse() * world_from_table_marker * Pose::from_rotation(tilt);
        let level = level_check(up, &world_from_table_marker, &seen_tilted);
        assert!((level.angle_deg - 2.0).abs() < 1e-9, "{}", level.angle_deg);
        assert!(
            (level.error_mm_at(1.0) - 34.9).abs() < 0.1,
            "{}",
            level.error_mm_at(1.0)
        );

        // Levelling takes the measured up onto the virtual one.
        let q = level.levelling_rotation();
        let moved = q * level.measured_up_camera.into_inner();
        assert!((moved - level.virtual_up_camera.into_inner()).norm() < 1e-12);
    }

    #[test]
    fn mean_up_averages_and_rejects_what_is_not_gravity() {
        let up = mean_up(&[
            Vector3::new(0.1, 9.8, 0.0),
            Vector3::new(-0.1, 9.8, 0.0),
            Vector3::new(0.0, 9.81, 0.2),
            Vector3::new(0.0, 9.81, -0.2),
        ])
        .unwrap();
        assert!((up.into_inner() - Vector3::y()).norm() < 1e-12);
        assert_eq!(mean_up(&[]), Err(GeometryError::Empty));
        assert!(mean_up(&[Vector3::new(0.0, 3.0, 0.0)]).is_err());
        assert!(mean_up(&[Vector3::new(f64::NAN, 9.8, 0.0)]).is_err());
        assert_eq!(
            cv_to_unity_vector(&Vector3::new(1.0, -9.8, 2.0)),
            Vector3::new(1.0, 9.8, 2.0)
        );
    }
}
