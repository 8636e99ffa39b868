//! Simulated sessions: the pose-level rig of [`super::rig`] rendered frame by
//! frame with the exact renderer, written in the recorded-session format.

use super::rig::SimRig;
use super::{Clutter, Scene, SceneMarker};
use crate::calibration::VrPose;
use crate::camera::{GrayImage, SessionInfo, SessionWriter};
use crate::geometry::{CameraIntrinsics, Pose};
use crate::vision::{marker_pattern, Dictionary};
use std::path::Path;
use std::str::FromStr;

/// VR tracking runs at 90 Hz.
pub const VR_INTERVAL_US: i64 = 11_111;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// Level head, standing still.
    Still,
    /// Level head with a slow sway of about 1 cm and 1°.
    Sway,
    /// Head pitched 20° and rolled 5°, still.
    Pitched,
}

impl Scenario {
    pub const ALL: [Scenario; 3] = [Scenario::Still, Scenario::Sway, Scenario::Pitched];
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Still => "still",
            Scenario::Sway => "sway",
            Scenario::Pitched => "pitched",
        }
    }
}

impl FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Scenario::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Scenario::ALL.iter().map(|x| x.name()).collect();
                format!(
                    "unknown scenario '{s}' (expected one of: {})",
                    names.join(", ")
                )
            })
    }
}

/// A rig, a camera and a renderer: everything a simulated session needs.
pub struct SimSession {
    pub rig: SimRig,
    pub dictionary: Dictionary,
    pub scene: Scene,
    /// Added to every frame's timestamp: the camera's latency (0 = none).
    pub latency_us: i64,
}

impl SimSession {
    /// The lab of [`SimRig::lab`] seen by a D435i-like camera at the given resolution,
    /// rendered with blur σ 0.8 px, noise σ 2 grey levels and some background clutter.
    pub fn new(scenario: Scenario, width: u32, height: u32, seed: u64) -> Result<Self, String> {
        let mut rig = SimRig::lab(seed);
        match scenario {
            Scenario::Still => {
                rig.head.sway_m = 0.0;
                rig.head.sway_rad = 0.0;
            }
            Scenario::Sway => {}
            Scenario::Pitched => {
                rig.head.sway_m = 0.0;
                rig.head.sway_rad = 0.0;
                rig.head.pitch = 20f64.to_radians();
                rig.head.roll = 5f64.to_radians();
            }
        }
        let dictionary = Dictionary::default();
        let mut scene = Scene::new(CameraIntrinsics::d435i_like(width, height));
        scene.world_from_camera = rig.world_from_camera;
        scene.blur_sigma_px = 0.8;
        scene.noise_sigma = 2.0;
        scene.clutter = Clutter {
            count: 12,
            max_size_px: width as f64 / 8.0,
        };
        scene.seed = seed;
        let c = &rig.config;
        scene.markers.push(SceneMarker::new(
            marker_pattern(dictionary, c.table_marker.id)?,
            c.table_marker.size_m,
            c.world_from_table_marker,
        ));
        scene.markers.push(SceneMarker::new(
            marker_pattern(dictionary, c.head_marker.id)?,
            c.head_marker.size_m,
            Pose::IDENTITY,
        ));
        // A printed sheet leaves a white margin; with only one cell of it against a
        // mid-grey background OpenCV 4.6 misses the marker.
        for m in &mut scene.markers {
            m.quiet_zone_cells = 2.0;
        }
        Ok(SimSession {
            rig,
            dictionary,
            scene,
            latency_us: 0,
        })
    }

    pub fn info(&self) -> SessionInfo {
        SessionInfo::new(self.scene.intrinsics, self.dictionary, &self.rig.config)
    }

    /// The VR pose Unity reports at time `timestamp_us`.
    pub fn vr_pose(&self, timestamp_us: i64) -> VrPose {
        VrPose {
            timestamp_us,
            world_from_rig: self.rig.world_from_rig_current,
            rig_from_center_eye: self.rig.rig_from_center_eye(timestamp_us as f64 * 1e-6),
        }
    }

    /// Frame `i`, captured at `i / 30 s` and stamped `latency_us` later.
    pub fn render_frame(&mut self, i: usize, out: &mut GrayImage) -> i64 {
        let captured_us = i as i64 * self.rig.frame_interval_us;
        let t = captured_us as f64 * 1e-6;
        let head = self.rig.world_from_rig_true
            * self.rig.rig_from_center_eye(t)
            * self.rig.config.center_eye_from_head_marker;
        self.scene.markers[1].world_from_marker = head;
        self.scene.seed = self.scene.seed.wrapping_add(1);
        self.scene.render_into(out);
        captured_us + self.latency_us
    }

    /// Writes `frames` frames and the VR poses covering them to `folder`.
    pub fn write(&mut self, folder: &Path, frames: usize) -> Result<(), String> {
        let mut writer = SessionWriter::create(folder, &self.info())?;
        let mut image = GrayImage::new(self.scene.intrinsics.width, self.scene.intrinsics.height);
        let end_us = frames as i64 * self.rig.frame_interval_us + self.latency_us + VR_INTERVAL_US;
        let mut t = 0;
        while t <= end_us {
            writer.add_vr_pose(&self.vr_pose(t));
            t += VR_INTERVAL_US;
        }
        for i in 0..frames {
            let ts = self.render_frame(i, &mut image);
            writer.add_frame(ts, &image)?;
        }
        writer.finish()?;
        Ok(())
    }

    /// Head-position error (m), yaw error (rad) and floor tilt (deg) of a rig estimate.
    pub fn errors(&self, world_from_rig: &Pose) -> (f64, f64, f64) {
        self.rig.errors(world_from_rig, 0.0)
    }
}
