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
    /// Samples averaged per calibration.
    pub sample_count: usize,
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
        }
    }
}

/// At most this many samples per calibration: ten seconds at 100 fps.
pub const MAX_SAMPLE_COUNT: usize = 1000;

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
                    "{name}.size_m = {} must be in (0, 10) metres",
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
        }
        if !(1..=MAX_SAMPLE_COUNT).contains(&self.sample_count) {
            return bad(format!(
                "sample_count = {} must be between 1 and {MAX_SAMPLE_COUNT}",
                self.sample_count
            ));
        }
        Ok(())
    }
}
