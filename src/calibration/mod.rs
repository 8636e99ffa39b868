//! PLACEHOLDER written on the `ffi` branch so the C ABI compiles and its tests run
//! before the real calibration core lands on main. It follows the agreed contract
//! (types and method signatures) with a minimal world-yaw computation. On merge,
//! main's `src/calibration/` replaces this file entirely.

use crate::geometry::{mean_position, mean_sign_aligned, restrict_y, GeometryError, Pose};
use nalgebra::Vector3;
use std::fmt;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    #[default]
    WorldYaw,
    Paper,
    Full,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerSpec {
    pub id: i32,
    pub size_m: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    pub table_marker: MarkerSpec,
    pub head_marker: MarkerSpec,
    pub world_from_table_marker: Pose,
    pub center_eye_from_head_marker: Pose,
    pub method: Method,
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
            center_eye_from_head_marker: Pose::from_unity([0.0, 0.03, 0.07], [0.0, 1.0, 0.0, 0.0])
                .unwrap_or(Pose::IDENTITY),
            method: Method::WorldYaw,
            sample_count: 30,
        }
    }
}

impl CalibrationConfig {
    pub fn validate(&self) -> Result<(), CalibrationError> {
        if self.sample_count == 0 {
            return Err(CalibrationError::InvalidConfig(
                "sample_count must be at least 1".into(),
            ));
        }
        for (name, m) in [("table", self.table_marker), ("head", self.head_marker)] {
            if !(m.size_m.is_finite() && m.size_m > 0.0) {
                return Err(CalibrationError::InvalidConfig(format!(
                    "{name} marker size must be a positive number of metres, got {}",
                    m.size_m
                )));
            }
            if m.id < 0 {
                return Err(CalibrationError::InvalidConfig(format!(
                    "{name} marker id must be non-negative, got {}",
                    m.id
                )));
            }
        }
        if self.table_marker.id == self.head_marker.id {
            return Err(CalibrationError::InvalidConfig(
                "table and head markers must have different ids".into(),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quality {
    pub samples_used: usize,
    pub samples_rejected: usize,
    pub position_residual_rms_mm: f64,
    pub yaw_spread_deg: f64,
    pub yaw_std_error_deg: f64,
    pub position_std_error_mm: f64,
    pub discarded_tilt_deg: f64,
    pub floor_tilt_deg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationResult {
    pub world_from_rig: Pose,
    pub quality: Quality,
    pub method: Method,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionState {
    Idle,
    Collecting,
    Converged,
    Failed,
    Cancelled,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SessionStatus {
    pub state: SessionState,
    pub progress: f64,
    pub observations_received: u64,
    pub samples_collected: usize,
    pub samples_without_vr_pose: u64,
    pub failure: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationError {
    InvalidConfig(String),
    InvalidInput(String),
    Busy,
    NotEnoughSamples,
    Geometry(GeometryError),
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalibrationError::InvalidConfig(m) => write!(f, "invalid configuration: {m}"),
            CalibrationError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            CalibrationError::Busy => write!(f, "a calibration is in progress"),
            CalibrationError::NotEnoughSamples => write!(f, "not enough samples"),
            CalibrationError::Geometry(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CalibrationError {}

struct VrPose {
    timestamp_us: i64,
    world_from_rig: Pose,
    rig_from_center_eye: Pose,
}

pub struct CalibrationSession {
    config: CalibrationConfig,
    state: SessionState,
    last_vr: Option<VrPose>,
    real: Vec<Pose>,
    virt: Vec<Pose>,
    world_from_rig_ref: Pose,
    observations_received: u64,
    samples_without_vr_pose: u64,
    failure: Option<String>,
    result: Option<CalibrationResult>,
}

/// The placeholder pairs an observation with the latest VR pose if it is this recent.
const MAX_VR_AGE_US: i64 = 50_000;

impl CalibrationSession {
    pub fn new(config: CalibrationConfig) -> Self {
        CalibrationSession {
            config,
            state: SessionState::Idle,
            last_vr: None,
            real: Vec::new(),
            virt: Vec::new(),
            world_from_rig_ref: Pose::IDENTITY,
            observations_received: 0,
            samples_without_vr_pose: 0,
            failure: None,
            result: None,
        }
    }

    pub fn config(&self) -> &CalibrationConfig {
        &self.config
    }

    pub fn set_config(&mut self, c: CalibrationConfig) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        c.validate()?;
        self.config = c;
        Ok(())
    }

    pub fn feed_vr_pose(
        &mut self,
        timestamp_us: i64,
        world_from_rig: Pose,
        rig_from_center_eye: Pose,
    ) -> Result<(), CalibrationError> {
        self.last_vr = Some(VrPose {
            timestamp_us,
            world_from_rig,
            rig_from_center_eye,
        });
        Ok(())
    }

    pub fn feed_observation(
        &mut self,
        timestamp_us: i64,
        camera_from_table_marker: Pose,
        camera_from_head_marker: Pose,
    ) -> Result<Option<CalibrationResult>, CalibrationError> {
        self.observations_received += 1;
        if self.state != SessionState::Collecting {
            return Ok(None);
        }
        let Some(vr) = self
            .last_vr
            .as_ref()
            .filter(|v| (v.timestamp_us - timestamp_us).abs() <= MAX_VR_AGE_US)
        else {
            self.samples_without_vr_pose += 1;
            return Ok(None);
        };
        let cfg = &self.config;
        let real = cfg.world_from_table_marker
            * camera_from_table_marker.inverse()
            * camera_from_head_marker;
        let virt = vr.world_from_rig * vr.rig_from_center_eye * cfg.center_eye_from_head_marker;
        self.world_from_rig_ref = vr.world_from_rig;
        self.real.push(real);
        self.virt.push(virt);
        if self.real.len() < cfg.sample_count {
            return Ok(None);
        }
        match self.solve() {
            Ok(r) => {
                self.state = SessionState::Converged;
                self.result = Some(r);
                Ok(Some(r))
            }
            Err(e) => {
                self.state = SessionState::Failed;
                self.failure = Some(e.to_string());
                Err(e)
            }
        }
    }

    fn solve(&self) -> Result<CalibrationResult, CalibrationError> {
        let c: Vec<_> = self
            .real
            .iter()
            .zip(&self.virt)
            .map(|(r, v)| (r * &v.inverse()).rotation)
            .collect();
        let mean = mean_sign_aligned(&c, None).map_err(CalibrationError::Geometry)?;
        let rot = match self.config.method {
            Method::Full => mean,
            _ => restrict_y(&mean).map_err(CalibrationError::Geometry)?,
        };
        let p_real: Vec<Vector3<f64>> = self.real.iter().map(|p| p.translation).collect();
        let p_virt: Vec<Vector3<f64>> = self.virt.iter().map(|p| p.translation).collect();
        let mr = mean_position(&p_real, None).map_err(CalibrationError::Geometry)?;
        let mv = mean_position(&p_virt, None).map_err(CalibrationError::Geometry)?;
        let correction = Pose::new(rot, mr - rot * mv);
        Ok(CalibrationResult {
            world_from_rig: correction * self.world_from_rig_ref,
            quality: Quality {
                samples_used: self.real.len(),
                ..Quality::default()
            },
            method: self.config.method,
        })
    }

    pub fn begin(&mut self) -> Result<(), CalibrationError> {
        if self.state == SessionState::Collecting {
            return Err(CalibrationError::Busy);
        }
        self.config.validate()?;
        self.state = SessionState::Collecting;
        self.real.clear();
        self.virt.clear();
        self.failure = None;
        Ok(())
    }

    pub fn cancel(&mut self) {
        if self.state == SessionState::Collecting {
            self.state = SessionState::Cancelled;
        }
    }

    pub fn status(&self) -> SessionStatus {
        SessionStatus {
            state: self.state,
            progress: match self.state {
                SessionState::Converged => 1.0,
                _ => (self.real.len() as f64 / self.config.sample_count.max(1) as f64).min(1.0),
            },
            observations_received: self.observations_received,
            samples_collected: self.real.len(),
            samples_without_vr_pose: self.samples_without_vr_pose,
            failure: self.failure.clone(),
        }
    }

    pub fn result(&self) -> Option<&CalibrationResult> {
        self.result.as_ref()
    }
}
