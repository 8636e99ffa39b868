use super::CalibrationError;
use crate::geometry::Pose;
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which formula turns samples into a rig correction (DESIGN §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Restrict in the world (gravity) frame: zero floor tilt for any head pose.
    #[default]
    WorldYaw,
    /// The seed paper's literal formula, kept for comparison: tilts the floor when the head is pitched.
    Paper,
    /// No restriction (diagnostics only): the floor may tilt.
    Full,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::WorldYaw, Method::Paper, Method::Full];

    pub fn name(self) -> &'static str {
        match self {
            Method::WorldYaw => "world-yaw",
            Method::Paper => "paper",
            Method::Full => "full",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown method '{s}' (expected world-yaw, paper or full)"))
    }
}

/// A physical marker: its id in the dictionary and the edge length of its outer black square.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerSpec {
    pub id: i32,
    pub size_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationConfig {
    pub table_marker: MarkerSpec,
    pub head_marker: MarkerSpec,
    /// Pose of the virtual table marker in the Unity scene.
    pub world_from_table_marker: Pose,
    /// Local pose of the head-marker Quad under the centre-eye camera.
    pub center_eye_from_head_marker: Pose,
    pub method: Method,
    /// The most samples one calibration collects; it stops earlier once converged.
    pub sample_count: usize,
    /// Which samples are used at all.
    #[serde(default)]
    pub gates: Gates,
    /// When a calibration is good enough to stop.
    #[serde(default)]
    pub convergence: Convergence,
    /// Camera latency (µs): a frame stamped `t` was captured at `t − camera_latency_us`,
    /// and is paired with the VR pose of that moment. Use 0 when frames are stamped with
    /// their capture time (the plugin's own RealSense source); a D435i's colour stream
    /// stamped on arrival is 60–140 ms late.
    #[serde(default)]
    pub camera_latency_us: i64,
    /// Level the real branch with gravity: rotate each `camera_from_table_marker`
    /// about the marker's centre so that the virtual world's up seen through it
    /// is the accelerometer's up (a D435i's IMU). Off by default: the IMU's own
    /// bias (a few mg, 0.1–0.3°) limits it. Needs accelerometer readings; without
    /// them the calibration runs unlevelled and its quality says so.
    #[serde(default)]
    pub level_with_gravity: bool,
}

/// Sample gating (DESIGN §6): each rejected frame is counted by reason.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Gates {
    /// Largest RMS reprojection error of a marker pose (px).
    pub max_reprojection_error_px: f64,
    /// Smallest marker side in the image (px): below it the pose is too noisy.
    pub min_marker_width_px: f64,
    /// Reject poses whose two planar solutions are about equally good, instead of
    /// resolving them against the other samples.
    pub reject_ambiguous: bool,
    /// Fastest head motion at which a sample is used (m/s): latency errors grow with speed.
    pub max_head_speed_m_s: f64,
    /// Fastest head rotation at which a sample is used (deg/s).
    pub max_head_angular_speed_deg_s: f64,
}

impl Default for Gates {
    fn default() -> Self {
        Gates {
            max_reprojection_error_px: 1.0,
            min_marker_width_px: 16.0,
            reject_ambiguous: false,
            max_head_speed_m_s: 0.6,
            max_head_angular_speed_deg_s: 45.0,
        }
    }
}

/// Stop when the standard errors are below the targets (after at least
/// `min_samples`), or at `sample_count`; fail after `timeout_us`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Convergence {
    pub target_position_std_error_mm: f64,
    pub target_yaw_std_error_deg: f64,
    pub min_samples: usize,
    /// From the first frame or VR pose after `begin` (µs on the feeding clock).
    pub timeout_us: i64,
}

impl Default for Convergence {
    fn default() -> Self {
        Convergence {
            target_position_std_error_mm: 0.5,
            target_yaw_std_error_deg: 0.05,
            min_samples: 10,
            timeout_us: 10_000_000,
        }
    }
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            table_marker: MarkerSpec {
                id: 0,
                size_m: 0.15,
            },
            head_marker: MarkerSpec {
                id: 1,
                size_m: 0.08,
            },
            world_from_table_marker: Pose::IDENTITY,
            // DESIGN §1: 3 cm above and 7 cm in front of the eyes, printed face looking forward.
            center_eye_from_head_marker: Pose::new(
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
                Vector3::new(0.0, 0.03, 0.07),
            ),
            method: Method::WorldYaw,
            sample_count: 30,
            gates: Gates::default(),
            convergence: Convergence::default(),
            camera_latency_us: 0,
            level_with_gravity: false,
        }
    }
}

/// At most this many samples per calibration: ten seconds at 100 fps.
pub const MAX_SAMPLE_COUNT: usize = 1000;
/// The largest coordinate of a configured position, m: the table marker and
/// the head marker's mount are within a room, and beyond this the f64 math
/// loses the sub-millimetre (or overflows to infinity near 1e308).
pub const MAX_POSITION_M: f64 = 1000.0;

/// Physical ranges of the gates and targets (issue 16 §5): beyond them a
/// threshold is a typo or garbage, not a setting. A marker pose worse than
/// 100 px RMS is not a pose.
pub const MAX_REPROJECTION_ERROR_PX: f64 = 100.0;
/// No frame is wider (`VRP_MAX_FRAME_SIDE`), so no marker either.
pub const MAX_FRAME_SIDE_PX: f64 = 16_384.0;
/// Far beyond a running head (a few m/s).
pub const MAX_HEAD_SPEED_M_S: f64 = 100.0;
/// Far beyond a shaken head (several hundred deg/s).
pub const MAX_HEAD_ANGULAR_SPEED_DEG_S: f64 = 10_000.0;
/// A day (µs): no calibration waits longer for its samples.
pub const MAX_TIMEOUT_US: i64 = 86_400_000_000;

impl CalibrationConfig {
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let bad = |m: String| Err(CalibrationError::InvalidConfig(m));
        for (name, m) in [
            ("table_marker", &self.table_marker),
            ("head_marker", &self.head_marker),
        ] {
            if m.id < 0 {
                return bad(format!("{name}.id = {} must not be negative", m.id));
            }
            if !(m.size_m.is_finite() && m.size_m > 0.0 && m.size_m < 10.0) {
                return bad(format!(
                    "{name}.size_m = {:?} must be in (0, 10) metres",
                    m.size_m
                ));
            }
        }
        if self.table_marker.id == self.head_marker.id {
            return bad(format!(
                "table and head markers both have id {}: they must differ",
                self.table_marker.id
            ));
        }
        for (name, p) in [
            ("world_from_table_marker", &self.world_from_table_marker),
            (
                "center_eye_from_head_marker",
                &self.center_eye_from_head_marker,
            ),
        ] {
            if !p.is_finite() {
                return bad(format!("{name} contains NaN or infinity"));
            }
            if let Some(v) = p.position_array().iter().find(|v| v.abs() > MAX_POSITION_M) {
                return bad(format!(
                    "{name}.position has {v:?}, beyond ±{MAX_POSITION_M} m"
                ));
            }
        }
        if !(1..=MAX_SAMPLE_COUNT).contains(&self.sample_count) {
            return bad(format!(
                "sample_count = {} must be between 1 and {MAX_SAMPLE_COUNT}",
                self.sample_count
            ));
        }
        let g = &self.gates;
        let c = &self.convergence;
        for (name, v, max, unit) in [
            (
                "gates.max_reprojection_error_px",
                g.max_reprojection_error_px,
                MAX_REPROJECTION_ERROR_PX,
                "px",
            ),
            (
                "gates.min_marker_width_px",
                g.min_marker_width_px,
                MAX_FRAME_SIDE_PX,
                "px",
            ),
            (
                "gates.max_head_speed_m_s",
                g.max_head_speed_m_s,
                MAX_HEAD_SPEED_M_S,
                "m/s",
            ),
            (
                "gates.max_head_angular_speed_deg_s",
                g.max_head_angular_speed_deg_s,
                MAX_HEAD_ANGULAR_SPEED_DEG_S,
                "deg/s",
            ),
            (
                "convergence.target_position_std_error_mm",
                c.target_position_std_error_mm,
                MAX_POSITION_M * 1000.0,
                "mm",
            ),
            (
                "convergence.target_yaw_std_error_deg",
                c.target_yaw_std_error_deg,
                180.0,
                "deg",
            ),
        ] {
            // `{:?}` prints 1e308 as 1e308, not as 309 digits.
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return bad(format!(
                    "{name} = {v:?} must be between 0 and {max:?} {unit}"
                ));
            }
        }
        if self.convergence.min_samples == 0 {
            return bad(
                "convergence.min_samples must be at least 1 (it is capped at sample_count)".into(),
            );
        }
        if !(1..=MAX_TIMEOUT_US).contains(&self.convergence.timeout_us) {
            return bad(format!(
                "convergence.timeout_us = {} must be positive and at most {MAX_TIMEOUT_US} (a day)",
                self.convergence.timeout_us
            ));
        }
        if !(0..=2_000_000).contains(&self.camera_latency_us) {
            return bad(format!(
                "camera_latency_us = {} must be between 0 and 2 s",
                self.camera_latency_us
            ));
        }
        Ok(())
    }
}
