//! Simulated sessions: the pose-level rig of [`super::rig`] rendered frame by
//! frame with the exact renderer, written in the recorded-session format.

use super::rig::{HeadMotion, HeadShake, HeadStep, SimRig};
use super::{Clutter, Occluder, Scene, SceneMarker};
use crate::calibration::{AccelSample, VrPose};
use crate::camera::{GrayImage, SessionInfo, SessionWriter};
use crate::geometry::{yaw_of, yaw_rotation, CameraIntrinsics, Pose};
use crate::vision::{marker_pattern, Dictionary};
use nalgebra::{Vector2, Vector3};
use std::path::Path;
use std::str::FromStr;

/// VR tracking runs at 90 Hz.
pub const VR_INTERVAL_US: i64 = 11_111;

/// A simulated session's story. Names are kebab-case and stable: scripts and
/// recorded test data refer to them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// Level head, standing still.
    Still,
    /// Level head with a slow sway of about 1 cm and 1°.
    Sway,
    /// Head pitched 20° and rolled 5°, still.
    Pitched,
    /// Still, then a 0.3 m step towards the camera over 1 s ([`STEP_START_S`]),
    /// then still. The step runs along the camera's line of sight: the direction
    /// of the real displacement is then fixed by the marker's lateral position,
    /// which the camera measures far better than depth, so the trajectory
    /// carries the most yaw information.
    Step,
    /// Still, then 1.2 s of fast motion ([`FAST_START_S`]): the head shakes at
    /// up to about 150°/s and sways sideways at up to about 1 m/s; then still.
    /// A calibration must gate the fast part out.
    Fast,
    /// Swaying head hidden by a hand-sized occluder in every third frame
    /// (frames 2, 5, 8, …): those frames see no head marker.
    Occluded,
    /// Other markers of the same dictionary in the scene (ids 2, 7, 23 on the
    /// table and the back wall), and one of another dictionary with the head
    /// marker's id ([`DISTRACTOR_OTHER_DICTIONARY`]).
    Distractors,
    /// A swaying head (4 cm, 3°) filmed by a camera with 80 ms latency: frame
    /// timestamps are the capture time + [`LATENCY_SCENARIO_US`].
    Latency,
    /// Still head; the physical table marker is mounted [`TILTED_TABLE_DEG`]
    /// off its virtual twin (leaning towards the camera), and the camera's
    /// accelerometer is recorded: the level check sees the tilt, and
    /// levelling with gravity removes its error.
    TiltedTable,
    /// The head-offset procedure: the head marker mounted
    /// [`HEAD_OFFSET_MOUNTING_MM`] / [`HEAD_OFFSET_MOUNTING_DEG`] off its
    /// configured pose, the head turning ±30° and nodding ±18° about
    /// [`HEAD_OFFSET_DISTANCE_M`] from the camera (4 s at 30 fps by default).
    HeadOffset,
    /// Swaying head; at frame [`SimSession::event_frame`] the VR runtime
    /// recenters: the reported head pose jumps by [`RECENTER_M`] and
    /// [`RECENTER_DEG`] of yaw (about the head), the real head does not.
    Recenter,
    /// Swaying head; at the event frame the camera is bumped: it turns
    /// [`CAMERA_BUMP_DEG`] about the vertical and shifts [`CAMERA_BUMP_M`].
    CameraBump,
    /// Swaying head; at the event frame the table (its marker) is pushed by
    /// [`TABLE_MOVE_M`] and turned [`TABLE_MOVE_DEG`].
    TableMoved,
}

/// The mounting error of [`Scenario::HeadOffset`]: a translation in the
/// marker's frame (mm) and a rotation about the axis
/// [`HEAD_OFFSET_MOUNTING_AXIS`] (deg).
pub const HEAD_OFFSET_MOUNTING_MM: [f64; 3] = [8.0, -6.0, 5.0];
pub const HEAD_OFFSET_MOUNTING_DEG: f64 = 2.0;
pub const HEAD_OFFSET_MOUNTING_AXIS: [f64; 3] = [1.0, 1.0, 0.5];
/// Turning and nodding amplitudes of [`Scenario::HeadOffset`] (±, deg).
pub const HEAD_OFFSET_TURN_DEG: f64 = 30.0;
pub const HEAD_OFFSET_NOD_DEG: f64 = 18.0;
/// How far the user stands from the camera in [`Scenario::HeadOffset`] (m):
/// close enough that the 8 cm head marker is about 60 px wide at 1280x720.
pub const HEAD_OFFSET_DISTANCE_M: f64 = 1.2;

/// The mounting error of [`Scenario::HeadOffset`] as a pose.
pub fn head_offset_mounting() -> Pose {
    let [x, y, z] = HEAD_OFFSET_MOUNTING_MM;
    let [ax, ay, az] = HEAD_OFFSET_MOUNTING_AXIS;
    Pose::new(
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(ax, ay, az)),
            HEAD_OFFSET_MOUNTING_DEG.to_radians(),
        ),
        Vector3::new(x, y, z) * 1e-3,
    )
}

/// The recenter of [`Scenario::Recenter`]: 3.6 cm (horizontal, in the rig) and 2° of yaw.
pub const RECENTER_M: [f64; 3] = [0.03, 0.0, 0.02];
pub const RECENTER_DEG: f64 = 2.0;
/// The bump of [`Scenario::CameraBump`] (world frame).
pub const CAMERA_BUMP_M: [f64; 3] = [0.01, 0.0, 0.0];
pub const CAMERA_BUMP_DEG: f64 = 1.0;
/// The push of [`Scenario::TableMoved`] (world frame).
pub const TABLE_MOVE_M: [f64; 3] = [0.02, 0.0, 0.0];
pub const TABLE_MOVE_DEG: f64 = 1.0;
/// The frame of the drift scenarios' event when none is given.
pub const DEFAULT_EVENT_FRAME: usize = 75;

/// When the step of [`Scenario::Step`] starts and how long it takes (s), and its length (m).
pub const STEP_START_S: f64 = 0.5;
pub const STEP_DURATION_S: f64 = 1.0;
pub const STEP_LENGTH_M: f64 = 0.3;
/// When the fast part of [`Scenario::Fast`] starts and how long it lasts (s).
pub const FAST_START_S: f64 = 0.8;
pub const FAST_DURATION_S: f64 = 1.2;
/// The camera latency of [`Scenario::Latency`], µs.
pub const LATENCY_SCENARIO_US: i64 = 80_000;
/// The table marker's mounting tilt in [`Scenario::TiltedTable`] (deg).
pub const TILTED_TABLE_DEG: f64 = 1.5;
/// Same-dictionary distractor ids of [`Scenario::Distractors`].
pub const DISTRACTOR_IDS: [i32; 3] = [2, 7, 23];
/// The foreign marker of [`Scenario::Distractors`]: another dictionary, with the head marker's id.
pub const DISTRACTOR_OTHER_DICTIONARY: Dictionary = Dictionary::Aruco6x6_250;

impl Scenario {
    pub const ALL: [Scenario; 13] = [
        Scenario::Still,
        Scenario::Sway,
        Scenario::Pitched,
        Scenario::Step,
        Scenario::Fast,
        Scenario::Occluded,
        Scenario::Distractors,
        Scenario::Latency,
        Scenario::TiltedTable,
        Scenario::HeadOffset,
        Scenario::Recenter,
        Scenario::CameraBump,
        Scenario::TableMoved,
    ];

    /// Whether the scenario's story is a change during the session (for the
    /// drift watch) rather than a calibration.
    pub fn is_drift(self) -> bool {
        matches!(
            self,
            Scenario::Recenter | Scenario::CameraBump | Scenario::TableMoved
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            Scenario::Still => "still",
            Scenario::Sway => "sway",
            Scenario::Pitched => "pitched",
            Scenario::Step => "step",
            Scenario::Fast => "fast",
            Scenario::Occluded => "occluded",
            Scenario::Distractors => "distractors",
            Scenario::Latency => "latency",
            Scenario::TiltedTable => "tilted-table",
            Scenario::HeadOffset => "head-offset",
            Scenario::Recenter => "recenter",
            Scenario::CameraBump => "camera-bump",
            Scenario::TableMoved => "table-moved",
        }
    }

    /// One line for `--help` and error messages.
    pub fn description(self) -> &'static str {
        match self {
            Scenario::Still => "level head, standing still",
            Scenario::Sway => "level head, slow sway of about 1 cm and 1°",
            Scenario::Pitched => "head pitched 20° and rolled 5°, still",
            Scenario::Step => "still, a 0.3 m step towards the camera over 1 s, still",
            Scenario::Fast => "still, 1.2 s of fast head motion (~150°/s, ~1 m/s), still",
            Scenario::Occluded => "swaying head, head marker occluded in every third frame",
            Scenario::Distractors => "extra markers of the same and of another dictionary",
            Scenario::Latency => "swaying head, camera latency 80 ms in the frame timestamps",
            Scenario::TiltedTable => {
                "still head, table marker mounted 1.5° off its twin, accelerometer recorded"
            }
            Scenario::HeadOffset => {
                "head marker mounted ~11 mm / 2° off, head turning ±30° and nodding ±18° (head-offset procedure)"
            }
            Scenario::Recenter => "swaying head, VR recenter of 3.6 cm / 2° at the --at frame",
            Scenario::CameraBump => "swaying head, camera bumped 1 cm / 1° at the --at frame",
            Scenario::TableMoved => "swaying head, table pushed 2 cm / 1° at the --at frame",
        }
    }

    /// Frames (at 30 fps) that cover the whole story: the step and the fast
    /// scenarios need still parts before and after their motion.
    pub fn default_frames(self) -> usize {
        match self {
            Scenario::Step => 60,
            Scenario::Fast => 90,
            Scenario::HeadOffset => 120,
            Scenario::Recenter | Scenario::CameraBump | Scenario::TableMoved => 150,
            _ => 30,
        }
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Scenario::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| {
                let names: Vec<String> = Scenario::ALL
                    .iter()
                    .map(|x| format!("  {:<12} {}", x.name(), x.description()))
                    .collect();
                format!(
                    "unknown scenario '{s}'; expected one of:\n{}",
                    names.join("\n")
                )
            })
    }
}

/// Frames where an occluder hides the head marker: every `every`-th frame, from `first`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Occlusion {
    pub every: usize,
    pub first: usize,
}

impl Occlusion {
    pub fn hides(&self, frame: usize) -> bool {
        self.every > 0 && frame >= self.first && (frame - self.first) % self.every == 0
    }
}

/// The smallest simulated frame side, px.
pub const MIN_SIM_SIDE: u32 = 120;
/// The largest simulated frame side, px (4K; the cameras are at most 1920x1080).
pub const MAX_SIM_SIDE: u32 = 4096;

/// Checks a rendered frame size before anything is rendered or allocated:
/// the renderer's clutter and marker placement need room, and a frame is
/// rendered in f32 with scratch buffers (about 16 bytes a pixel).
pub fn check_frame_size(width: u32, height: u32) -> Result<(), String> {
    for (name, v) in [("width", width), ("height", height)] {
        if !(MIN_SIM_SIDE..=MAX_SIM_SIDE).contains(&v) {
            return Err(format!(
                "{name} {v} px is not between {MIN_SIM_SIDE} and {MAX_SIM_SIDE}"
            ));
        }
    }
    Ok(())
}

/// A rig, a camera and a renderer: everything a simulated session needs.
pub struct SimSession {
    pub rig: SimRig,
    pub dictionary: Dictionary,
    pub scene: Scene,
    /// Added to every frame's timestamp: the camera's latency (0 = none).
    pub latency_us: i64,
    /// Frames whose head marker is hidden by an occluder.
    pub occlusion: Option<Occlusion>,
    pub scenario: Scenario,
    /// Whether [`Self::write`] records the camera's accelerometer (`accel.csv`).
    pub accelerometer: bool,
    /// The frame of a drift scenario's event (from its capture time on).
    pub event_frame: usize,
    /// The recenter's jump of the reported head pose (`rig_from_center_eye`
    /// becomes `recenter · rig_from_center_eye`), fixed when the session is made.
    recenter: Pose,
}

/// Indices of the table and head markers in `scene.markers`.
const TABLE_MARKER: usize = 0;
const HEAD_MARKER: usize = 1;
/// The headset's black plastic around the head marker's quiet zone: how far
/// it reaches, in marker cells, and its reflectance (0 black, 1 white).
pub const HEADSET_SURROUND_CELLS: f64 = 3.0;
pub const HEADSET_SURROUND_LEVEL: f64 = 0.05;

impl SimSession {
    /// The lab of [`SimRig::lab`] seen by a D435i-like camera at the given resolution,
    /// rendered with blur σ 0.8 px, noise σ 2 grey levels and some background clutter.
    pub fn new(scenario: Scenario, width: u32, height: u32, seed: u64) -> Result<Self, String> {
        let mut rig = SimRig::lab(seed);
        let mut latency_us = 0;
        let mut occlusion = None;
        match scenario {
            Scenario::Still => {
                rig.head.sway_m = 0.0;
                rig.head.sway_rad = 0.0;
            }
            Scenario::Sway | Scenario::Distractors => {}
            Scenario::Pitched => {
                rig.head.sway_m = 0.0;
                rig.head.sway_rad = 0.0;
                rig.head.pitch = 20f64.to_radians();
                rig.head.roll = 5f64.to_radians();
            }
            Scenario::Step => {
                // Breathing-level sway only: the step is the motion.
                rig.head.sway_m = 0.002;
                rig.head.sway_rad = 0.2f64.to_radians();
                rig.head.step = Some(HeadStep {
                    start_s: STEP_START_S,
                    duration_s: STEP_DURATION_S,
                    displacement: rig.rig_direction(-rig.camera_axis()) * STEP_LENGTH_M,
                });
            }
            Scenario::Fast => {
                rig.head.sway_m = 0.002;
                rig.head.sway_rad = 0.2f64.to_radians();
                let sideways = rig.rig_direction(Vector3::y().cross(&rig.camera_axis()));
                // Peak rates 2π·f·A: 2π·1.5·18° ≈ 170°/s and 2π·1.5·0.11 m ≈ 1 m/s at the envelope's top.
                rig.head.shake = Some(HeadShake {
                    start_s: FAST_START_S,
                    duration_s: FAST_DURATION_S,
                    frequency_hz: 1.5,
                    yaw_rad: 18f64.to_radians(),
                    lateral: sideways * 0.11,
                });
            }
            Scenario::Occluded => {
                occlusion = Some(Occlusion { every: 3, first: 2 });
            }
            Scenario::Latency => {
                rig.head.sway_m = 0.04;
                rig.head.sway_rad = 3f64.to_radians();
                latency_us = LATENCY_SCENARIO_US;
            }
            Scenario::TiltedTable => {
                rig.head.sway_m = 0.0;
                rig.head.sway_rad = 0.0;
                rig.set_table_tilt_deg(TILTED_TABLE_DEG);
            }
            Scenario::HeadOffset => {
                rig.set_head_offset_motion(
                    HEAD_OFFSET_TURN_DEG.to_radians(),
                    HEAD_OFFSET_NOD_DEG.to_radians(),
                    HEAD_OFFSET_DISTANCE_M,
                );
                rig.head_mounting = head_offset_mounting();
            }
            Scenario::Recenter | Scenario::CameraBump | Scenario::TableMoved => {}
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
            rig.world_from_real_table_marker(),
        ));
        scene.markers.push(SceneMarker::new(
            marker_pattern(dictionary, c.head_marker.id)?,
            c.head_marker.size_m,
            Pose::IDENTITY,
        ));
        if scenario == Scenario::Distractors {
            for (id, size_m, position, yaw_deg) in [
                // On the table beside the table marker, and on the wall behind the user.
                (DISTRACTOR_IDS[0], 0.10, Vector3::new(0.45, 0.9, 0.05), 10.0),
                (DISTRACTOR_IDS[1], 0.20, Vector3::new(-0.9, 1.5, 2.5), -5.0),
                (DISTRACTOR_IDS[2], 0.15, Vector3::new(0.9, 1.1, 2.5), 0.0),
            ] {
                scene.markers.push(SceneMarker::new(
                    marker_pattern(dictionary, id)?,
                    size_m,
                    Pose::new(yaw_rotation(f64::to_radians(yaw_deg)), position),
                ));
            }
            scene.markers.push(SceneMarker::new(
                marker_pattern(DISTRACTOR_OTHER_DICTIONARY, c.head_marker.id)?,
                0.10,
                Pose::new(yaw_rotation(0.0), Vector3::new(-0.45, 0.92, 0.05)),
            ));
        }
        // Printed the standard way: a white quiet zone of exactly one cell
        // (the official tag images). The head marker sits on the headset's
        // black plastic, which touches its quiet zone; the table marker on
        // the table, which the background stands for.
        for m in &mut scene.markers {
            m.quiet_zone_cells = 1.0;
        }
        let head = &mut scene.markers[HEAD_MARKER];
        head.surround_cells = HEADSET_SURROUND_CELLS;
        head.surround_level = HEADSET_SURROUND_LEVEL;
        let mut sim = SimSession {
            rig,
            dictionary,
            scene,
            latency_us,
            occlusion,
            scenario,
            accelerometer: scenario == Scenario::TiltedTable,
            event_frame: DEFAULT_EVENT_FRAME,
            recenter: Pose::IDENTITY,
        };
        sim.set_event_frame(DEFAULT_EVENT_FRAME);
        Ok(sim)
    }

    /// Moves a drift scenario's event to frame `frame`.
    pub fn set_event_frame(&mut self, frame: usize) {
        self.event_frame = frame;
        // About the head at the event: the virtual head moves by exactly
        // RECENTER_M and turns RECENTER_DEG, wherever the rig's origin is.
        let head = self
            .rig
            .rig_from_center_eye(self.event_time_s())
            .translation;
        let r = yaw_rotation(RECENTER_DEG.to_radians());
        let t = Vector3::from(RECENTER_M);
        self.recenter = Pose::new(r, head + t - r * head);
    }

    fn event_time_s(&self) -> f64 {
        (self.event_frame as i64 * self.rig.frame_interval_us) as f64 * 1e-6
    }

    /// Whether the drift event has happened at capture time `t` (s).
    fn after_event(&self, t: f64) -> bool {
        self.scenario.is_drift() && t >= self.event_time_s() - 1e-9
    }

    /// Where the camera is at capture time `t` (s): bumped after the event of
    /// [`Scenario::CameraBump`].
    pub fn world_from_camera_at(&self, t: f64) -> Pose {
        if self.scenario == Scenario::CameraBump && self.after_event(t) {
            let c = self.rig.world_from_camera;
            let r = yaw_rotation(CAMERA_BUMP_DEG.to_radians());
            Pose::new(r * c.rotation, c.translation + Vector3::from(CAMERA_BUMP_M))
        } else {
            self.rig.world_from_camera
        }
    }

    /// Where the physical table marker is at capture time `t` (s).
    pub fn world_from_table_marker_at(&self, t: f64) -> Pose {
        let m = self.rig.world_from_real_table_marker();
        if self.scenario == Scenario::TableMoved && self.after_event(t) {
            let r = yaw_rotation(TABLE_MOVE_DEG.to_radians());
            Pose::new(r * m.rotation, m.translation + Vector3::from(TABLE_MOVE_M))
        } else {
            m
        }
    }

    /// Mounts the physical table marker tilted by `tilt_deg` (see
    /// [`SimRig::set_table_tilt_deg`]), in the rig and in the rendered scene.
    pub fn set_table_tilt_deg(&mut self, tilt_deg: f64) {
        self.rig.set_table_tilt_deg(tilt_deg);
        self.scene.markers[TABLE_MARKER].world_from_marker =
            self.rig.world_from_real_table_marker();
    }

    /// The accelerometer readings of a session of `frames` frames (from 0 to
    /// the last frame's timestamp), on the frames' clock.
    pub fn accel_readings(&mut self, frames: usize) -> Vec<AccelSample> {
        let end_us = frames.saturating_sub(1) as i64 * self.rig.frame_interval_us + self.latency_us;
        self.rig.accel_samples(0, end_us)
    }

    pub fn info(&self) -> SessionInfo {
        SessionInfo::new(self.scene.intrinsics, self.dictionary, &self.rig.config)
    }

    /// The VR pose Unity reports at time `timestamp_us`.
    pub fn vr_pose(&self, timestamp_us: i64) -> VrPose {
        let t = timestamp_us as f64 * 1e-6;
        let mut rig_from_center_eye = self.rig.rig_from_center_eye(t);
        if self.scenario == Scenario::Recenter && self.after_event(t) {
            rig_from_center_eye = self.recenter * rig_from_center_eye;
        }
        VrPose {
            timestamp_us,
            world_from_rig: self.rig.world_from_rig_current,
            rig_from_center_eye,
        }
    }

    /// Frame `i`, captured at `i / 30 s` and stamped `latency_us` later.
    pub fn render_frame(&mut self, i: usize, out: &mut GrayImage) -> i64 {
        let captured_us = i as i64 * self.rig.frame_interval_us;
        let t = captured_us as f64 * 1e-6;
        self.scene.markers[HEAD_MARKER].world_from_marker = self.world_from_head_marker(t);
        self.scene.markers[TABLE_MARKER].world_from_marker = self.world_from_table_marker_at(t);
        self.scene.world_from_camera = self.world_from_camera_at(t);
        self.scene.occluders.clear();
        if self.occlusion.is_some_and(|o| o.hides(i)) {
            if let Some(corners) = self.scene.marker_corners_px(HEAD_MARKER) {
                // A hand in front of the headset: the marker's quad, grown about its centre.
                let centre = corners.iter().sum::<Vector2<f64>>() / 4.0;
                self.scene.occluders.push(Occluder {
                    polygon: corners
                        .iter()
                        .map(|c| centre + (c - centre) * 1.8)
                        .collect(),
                    level: 0.55,
                });
            }
        }
        self.scene.seed = self.scene.seed.wrapping_add(1);
        self.scene.render_into(out);
        captured_us + self.latency_us
    }

    /// Where the real head marker is at capture time `t` (s), in the world.
    pub fn world_from_head_marker(&self, t: f64) -> Pose {
        self.rig.world_from_rig_true
            * self.rig.rig_from_center_eye(t)
            * self.rig.center_eye_from_real_head_marker()
    }

    /// Whether frame `i` has its head marker hidden.
    pub fn is_occluded(&self, i: usize) -> bool {
        self.occlusion.is_some_and(|o| o.hides(i))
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
        if self.accelerometer {
            for a in self.accel_readings(frames) {
                writer.add_accel(&a);
            }
        }
        writer.finish()?;
        Ok(())
    }

    /// The seed paper's Figure 7 as a session: a level camera 2 m in front
    /// of two 15 cm markers facing it, B (the head marker) offset from A (the
    /// table marker) by (0.2, 0.2, 0.105) m in the camera's axes; the true
    /// head holds B there, still. `seed` varies the rig offsets and the noise.
    pub fn figure_seven(width: u32, height: u32, seed: u64) -> Result<Self, String> {
        let mut s = SimSession::new(Scenario::Still, width, height, seed)?;
        // Camera level, looking along world +Z from 2 m in front of marker A.
        let world_from_camera = Pose::from_translation(Vector3::new(0.0, 1.2, -2.0));
        let camera_from_a = Pose::from_translation(Vector3::new(-0.1, -0.1, 2.0));
        let camera_from_b =
            Pose::from_translation(camera_from_a.translation + Vector3::new(0.2, 0.2, 0.105));
        let world_from_a = world_from_camera * camera_from_a;
        let world_from_b = world_from_camera * camera_from_b;
        let rig = &mut s.rig;
        rig.world_from_camera = world_from_camera;
        rig.config.world_from_table_marker = world_from_a;
        rig.config.head_marker.size_m = 0.15;
        // The true head puts the head marker exactly at B.
        let rig_from_center_eye = rig.world_from_rig_true.inverse()
            * world_from_b
            * rig.config.center_eye_from_head_marker.inverse();
        let yaw = yaw_of(&rig_from_center_eye.rotation)
            .map_err(|e| format!("Figure 7: the head marker's pose: {e}"))?;
        rig.head = HeadMotion::level(rig_from_center_eye.translation, yaw);
        s.scene.world_from_camera = world_from_camera;
        s.scene.markers[0].world_from_marker = world_from_a;
        s.scene.markers[1].size_m = 0.15;
        Ok(s)
    }

    /// Head-position error (m), yaw error (rad) and floor tilt (deg) of a rig estimate.
    pub fn errors(&self, world_from_rig: &Pose) -> (f64, f64, f64) {
        self.rig.errors(world_from_rig, 0.0)
    }
}
