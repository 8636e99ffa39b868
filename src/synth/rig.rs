//! A simulated rig at the pose level: true and current rig, a head that moves,
//! a camera on a tripod, and the marker poses a detector would report, with
//! optional noise and IPPE-style flips. Drives the demo and the calibration tests.

use crate::calibration::{AccelSample, CalibrationConfig};
use crate::geometry::level::{cv_to_unity_vector, STANDARD_GRAVITY};
use crate::geometry::{yaw_rotation, Pose};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Marker-pose noise as a detector on a real camera produces it.
#[derive(Debug, Clone, Copy)]
pub struct PoseNoise {
    /// Standard deviation along the camera ray (depth), metres.
    pub depth_m: f64,
    /// Standard deviation across the ray, metres.
    pub lateral_m: f64,
    /// Rotation standard deviation per axis, radians.
    pub rotation_rad: f64,
    /// Probability that a pose is replaced by its IPPE mirror solution.
    pub flip_probability: f64,
}

impl PoseNoise {
    pub const NONE: PoseNoise = PoseNoise {
        depth_m: 0.0,
        lateral_m: 0.0,
        rotation_rad: 0.0,
        flip_probability: 0.0,
    };

    /// Typical of a 15 cm / 8 cm marker at 2–2.5 m: a few mm, 1–2°, a flip now and then.
    pub fn typical() -> PoseNoise {
        PoseNoise {
            depth_m: 0.004,
            lateral_m: 0.001,
            rotation_rad: 1.5f64.to_radians(),
            flip_probability: 0.03,
        }
    }
}

/// The camera's accelerometer (a D435i's BMI055): rate, white noise and a
/// constant bias, in the colour camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelModel {
    pub rate_hz: f64,
    /// White noise per reading and axis (m/s²).
    pub noise_m_s2: f64,
    /// Constant bias (m/s², colour camera frame, OpenCV axes).
    pub bias_m_s2: Vector3<f64>,
}

impl AccelModel {
    /// 200 Hz, 0.02 m/s² noise, no bias.
    pub fn d435i() -> AccelModel {
        AccelModel {
            rate_hz: 200.0,
            noise_m_s2: 0.02,
            bias_m_s2: Vector3::zeros(),
        }
    }
}

/// How the simulated head moves during calibration.
#[derive(Debug, Clone, Copy)]
pub struct HeadMotion {
    /// Head orientation in the rig: yaw, pitch (about +X), roll (about +Z), radians.
    pub yaw: f64,
    pub pitch: f64,
    pub roll: f64,
    /// Head position in the rig, metres.
    pub position: Vector3<f64>,
    /// Sway amplitude (m) and angular sway amplitude (rad); 0 for a still head.
    pub sway_m: f64,
    pub sway_rad: f64,
    /// A step (e.g. towards the camera) during the session.
    pub step: Option<HeadStep>,
    /// A burst of fast motion during the session.
    pub shake: Option<HeadShake>,
    /// Turning and nodding (the head-offset procedure's motion).
    pub turn_nod: Option<TurnNod>,
}

/// The head turning (about its vertical) and nodding (about its left-right
/// axis) sinusoidally, with different periods so that the two are not locked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnNod {
    /// Amplitudes (±), radians, and periods, seconds.
    pub turn_rad: f64,
    pub nod_rad: f64,
    pub turn_period_s: f64,
    pub nod_period_s: f64,
}

impl TurnNod {
    /// (yaw offset, pitch offset) at time `t`.
    pub fn offset(&self, t: f64) -> (f64, f64) {
        let tau = std::f64::consts::TAU;
        (
            self.turn_rad * (tau * t / self.turn_period_s).sin(),
            self.nod_rad * (tau * t / self.nod_period_s + 0.5).sin(),
        )
    }
}

/// A smooth displacement of the head: a minimum-jerk profile (zero velocity and
/// acceleration at both ends), as a person's step is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadStep {
    pub start_s: f64,
    pub duration_s: f64,
    /// Total displacement, in the rig frame, metres.
    pub displacement: Vector3<f64>,
}

impl HeadStep {
    /// Fraction of the displacement done at time `t`: 0 before, 1 after.
    pub fn progress(&self, t: f64) -> f64 {
        let s = ((t - self.start_s) / self.duration_s).clamp(0.0, 1.0);
        s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    }
}

/// Fast head motion for a while: the head shakes about the vertical and sways
/// sideways, under a sin² envelope so it starts and ends at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadShake {
    pub start_s: f64,
    pub duration_s: f64,
    pub frequency_hz: f64,
    /// Yaw amplitude, radians.
    pub yaw_rad: f64,
    /// Sideways amplitude, in the rig frame, metres.
    pub lateral: Vector3<f64>,
}

impl HeadShake {
    /// (yaw offset, position offset) at time `t`; zero outside the burst.
    pub fn offset(&self, t: f64) -> (f64, Vector3<f64>) {
        let tau = t - self.start_s;
        if !(tau > 0.0 && tau < self.duration_s) {
            return (0.0, Vector3::zeros());
        }
        let envelope = (std::f64::consts::PI * tau / self.duration_s).sin().powi(2);
        let phase = 2.0 * std::f64::consts::PI * self.frequency_hz * tau;
        (
            self.yaw_rad * envelope * phase.sin(),
            self.lateral * (envelope * phase.sin()),
        )
    }
}

impl HeadMotion {
    pub fn level(position: Vector3<f64>, yaw: f64) -> Self {
        HeadMotion {
            yaw,
            pitch: 0.0,
            roll: 0.0,
            position,
            sway_m: 0.0,
            sway_rad: 0.0,
            step: None,
            shake: None,
            turn_nod: None,
        }
    }
}

/// One simulated instant: what Unity reports and what the camera sees.
#[derive(Debug, Clone, Copy)]
pub struct RigFrame {
    pub timestamp_us: i64,
    pub world_from_rig: Pose,
    pub rig_from_center_eye: Pose,
    pub camera_from_table_marker: Pose,
    pub camera_from_head_marker: Pose,
}

#[derive(Debug, Clone)]
pub struct SimRig {
    pub config: CalibrationConfig,
    /// Where the rig really is relative to the real world (= the Unity world, which holds the table twin).
    pub world_from_rig_true: Pose,
    /// Where Unity currently has it: off by a yaw and a translation.
    pub world_from_rig_current: Pose,
    pub world_from_camera: Pose,
    pub head: HeadMotion,
    pub noise: PoseNoise,
    pub frame_interval_us: i64,
    /// How the physical table marker is mounted relative to its virtual twin:
    /// `world_from_real_table_marker = world_from_table_marker · table_mounting`
    /// (a rotation about the marker's centre; identity = mounted exactly).
    pub table_mounting: UnitQuaternion<f64>,
    pub accel: AccelModel,
    /// How the physical head marker is mounted relative to its configured pose:
    /// `center_eye_from_real_head_marker = center_eye_from_head_marker · head_mounting`
    /// (identity = mounted exactly as configured).
    pub head_mounting: Pose,
    rng: rand::rngs::StdRng,
    accel_rng: rand::rngs::StdRng,
}

/// The rotation of a head with the given yaw, pitch and roll (applied yaw · pitch · roll).
pub fn head_rotation(yaw: f64, pitch: f64, roll: f64) -> UnitQuaternion<f64> {
    yaw_rotation(yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
}

/// A Unity camera at `eye` looking at `target` with +Y up.
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> Pose {
    let forward = (target - eye).normalize();
    // Left-handed Unity frame: right = up × forward.
    let right = Vector3::y().cross(&forward).normalize();
    let up = forward.cross(&right);
    let m = nalgebra::Matrix3::from_columns(&[right, up, forward]);
    Pose::from_matrix(&m, eye)
}

impl SimRig {
    /// The lab of the seed paper: table marker flat-ish facing the camera on a table,
    /// camera 2 m in front, user behind the table facing the camera, tracking space off by
    /// a random yaw (any) and translation (±2 m).
    pub fn lab(seed: u64) -> SimRig {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let config = CalibrationConfig {
            // Table marker standing upright on the table edge, printed face towards the camera (−Z).
            world_from_table_marker: Pose::new(yaw_rotation(0.0), Vector3::new(0.0, 0.9, 0.0)),
            ..CalibrationConfig::default()
        };
        // The camera looks along +Z at the table from 2 m in front (on the −Z side).
        let world_from_camera = look_at(Vector3::new(0.1, 1.2, -2.0), Vector3::new(0.0, 1.1, 0.3));
        // The user stands 0.5 m behind the table, facing the camera (head yaw 180° in world).
        let world_from_rig_true = Pose::new(
            yaw_rotation(rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)),
            Vector3::new(rng.gen_range(-2.0..2.0), 0.0, rng.gen_range(-2.0..2.0)),
        );
        let correction = Pose::new(
            yaw_rotation(rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI)),
            Vector3::new(
                rng.gen_range(-2.0..2.0),
                rng.gen_range(-0.2..0.2),
                rng.gen_range(-2.0..2.0),
            ),
        );
        let world_from_rig_current = correction * world_from_rig_true;
        // Head at (0, 1.6, 0.5) in world, facing −Z (towards the camera), expressed in the true rig.
        let world_from_head = Pose::new(
            yaw_rotation(std::f64::consts::PI),
            Vector3::new(0.0, 1.6, 0.5),
        );
        let rig_from_head = world_from_rig_true.inverse() * world_from_head;
        let head = HeadMotion {
            yaw: crate::geometry::yaw_of(&rig_from_head.rotation).unwrap_or(0.0),
            pitch: 0.0,
            roll: 0.0,
            position: rig_from_head.translation,
            sway_m: 0.01,
            sway_rad: 1f64.to_radians(),
            step: None,
            shake: None,
            turn_nod: None,
        };
        SimRig {
            config,
            world_from_rig_true,
            world_from_rig_current,
            world_from_camera,
            head,
            noise: PoseNoise::NONE,
            frame_interval_us: 33_333,
            table_mounting: UnitQuaternion::identity(),
            accel: AccelModel::d435i(),
            head_mounting: Pose::IDENTITY,
            rng,
            accel_rng: rand::rngs::StdRng::seed_from_u64(seed ^ 0xacce1),
        }
    }

    /// The head-offset procedure's motion: the user steps to `distance_m` from
    /// the camera (along the line from the camera to the head), faces it, and
    /// turns by ±`turn_rad` and nods by ±`nod_rad` (periods 2 s and 1.6 s),
    /// without sway.
    pub fn set_head_offset_motion(&mut self, turn_rad: f64, nod_rad: f64, distance_m: f64) {
        let camera = self.world_from_camera.translation;
        let head_world = self.world_from_rig_true * Pose::from_translation(self.head.position);
        let towards = (head_world.translation - camera).normalize();
        let position = camera + towards * distance_m;
        let world_from_head = Pose::new(yaw_rotation(std::f64::consts::PI), position);
        let rig_from_head = self.world_from_rig_true.inverse() * world_from_head;
        self.head.position = rig_from_head.translation;
        self.head.yaw = crate::geometry::yaw_of(&rig_from_head.rotation).unwrap_or(0.0);
        self.head.pitch = 0.0;
        self.head.roll = 0.0;
        self.head.sway_m = 0.0;
        self.head.sway_rad = 0.0;
        self.head.step = None;
        self.head.shake = None;
        self.head.turn_nod = Some(TurnNod {
            turn_rad,
            nod_rad,
            turn_period_s: 2.0,
            nod_period_s: 1.6,
        });
    }

    /// Mounts the physical table marker tilted by `tilt_deg` relative to its
    /// twin, about the horizontal world axis through its centre that is
    /// perpendicular to the camera's view (the marker leans towards the camera).
    pub fn set_table_tilt_deg(&mut self, tilt_deg: f64) {
        let view = self.camera_axis();
        let axis = Vector3::y().cross(&Vector3::new(view.x, 0.0, view.z));
        let world_tilt =
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), tilt_deg.to_radians());
        let twin = self.config.world_from_table_marker.rotation;
        self.table_mounting = twin.inverse() * world_tilt * twin;
    }

    /// Where the physical table marker is (the twin, with the mounting error).
    pub fn world_from_real_table_marker(&self) -> Pose {
        self.config.world_from_table_marker * Pose::from_rotation(self.table_mounting)
    }

    /// The exact specific force the camera's accelerometer feels at rest
    /// (m/s², colour camera frame, OpenCV axes): gravity's reaction, "up".
    pub fn accel_true_cv(&self) -> Vector3<f64> {
        let up_camera = self.world_from_camera.rotation.inverse() * Vector3::y();
        cv_to_unity_vector(&up_camera) * STANDARD_GRAVITY
    }

    /// The accelerometer's readings from `from_us` to `to_us` (inclusive) at
    /// its rate, with its noise and bias.
    pub fn accel_samples(&mut self, from_us: i64, to_us: i64) -> Vec<AccelSample> {
        let interval_us = (1e6 / self.accel.rate_hz).round().max(1.0) as i64;
        let truth = self.accel_true_cv() + self.accel.bias_m_s2;
        let sigma = self.accel.noise_m_s2;
        let g = Normal::new(0.0, sigma.max(0.0)).expect("valid sigma");
        let mut out = Vec::new();
        let mut t = from_us;
        while t <= to_us {
            let noise = if sigma > 0.0 {
                Vector3::new(
                    g.sample(&mut self.accel_rng),
                    g.sample(&mut self.accel_rng),
                    g.sample(&mut self.accel_rng),
                )
            } else {
                Vector3::zeros()
            };
            out.push(AccelSample {
                timestamp_us: t,
                camera_cv: truth + noise,
            });
            t += interval_us;
        }
        out
    }

    /// `rig_from_center_eye` at time `t` (seconds): the head pose with a slow
    /// sway, the step and the fast burst. The single source of the head pose:
    /// the VR poses and the rendered frames both come from here.
    pub fn rig_from_center_eye(&self, t: f64) -> Pose {
        let h = &self.head;
        let s1 = (t * 2.0 * std::f64::consts::PI * 0.3).sin();
        let s2 = (t * 2.0 * std::f64::consts::PI * 0.47).cos();
        let mut yaw = h.yaw + h.sway_rad * s2;
        let mut position =
            h.position + Vector3::new(h.sway_m * s1, 0.3 * h.sway_m * s2, h.sway_m * s2);
        if let Some(step) = &h.step {
            position += step.displacement * step.progress(t);
        }
        if let Some(shake) = &h.shake {
            let (dyaw, dp) = shake.offset(t);
            yaw += dyaw;
            position += dp;
        }
        let mut pitch = h.pitch + h.sway_rad * s1;
        if let Some(m) = &h.turn_nod {
            let (dyaw, dpitch) = m.offset(t);
            yaw += dyaw;
            pitch += dpitch;
        }
        Pose::new(head_rotation(yaw, pitch, h.roll), position)
    }

    /// A horizontal direction in the rig frame (unit): `world_direction` with its
    /// vertical part removed, seen from the true rig.
    pub fn rig_direction(&self, world_direction: Vector3<f64>) -> Vector3<f64> {
        let flat = Vector3::new(world_direction.x, 0.0, world_direction.z);
        self.world_from_rig_true.rotation.inverse() * flat.normalize()
    }

    /// The camera's viewing direction (its +Z) in the world.
    pub fn camera_axis(&self) -> Vector3<f64> {
        self.world_from_camera.rotation * Vector3::z()
    }

    /// The camera's view of a marker, with this rig's noise model.
    fn observe(&mut self, camera_from_marker: Pose) -> Pose {
        let n = self.noise;
        let mut p = camera_from_marker;
        let ray = p.translation.normalize();
        if n.depth_m > 0.0 || n.lateral_m > 0.0 {
            let g = Normal::new(0.0, 1.0).expect("unit normal");
            let lateral = Vector3::new(
                g.sample(&mut self.rng),
                g.sample(&mut self.rng),
                g.sample(&mut self.rng),
            );
            let lateral = lateral - ray * lateral.dot(&ray);
            p.translation += ray * (n.depth_m * g.sample(&mut self.rng)) + lateral * n.lateral_m;
        }
        if n.rotation_rad > 0.0 {
            let g = Normal::new(0.0, n.rotation_rad).expect("valid sigma");
            let v = Vector3::new(
                g.sample(&mut self.rng),
                g.sample(&mut self.rng),
                g.sample(&mut self.rng),
            );
            p.rotation *= UnitQuaternion::from_scaled_axis(v);
        }
        if n.flip_probability > 0.0 && self.rng.gen_bool(n.flip_probability) {
            // The IPPE mirror: the face normal reflected about the line of sight.
            let normal = p.rotation * -Vector3::z(); // out of the printed face, in the camera frame
            let to_camera = -ray;
            let mirrored = to_camera * (2.0 * normal.dot(&to_camera)) - normal;
            if let Some(q) = UnitQuaternion::rotation_between(&normal, &mirrored) {
                p.rotation = q * p.rotation;
            } else {
                let axis = Unit::new_normalize(ray.cross(&Vector3::x()));
                p.rotation =
                    UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI) * p.rotation;
            }
        }
        p
    }

    /// Where the physical head marker is under the centre eye (the configured
    /// pose with the mounting error).
    pub fn center_eye_from_real_head_marker(&self) -> Pose {
        self.config.center_eye_from_head_marker * self.head_mounting
    }

    /// The exact (noise-free) `camera_from_head_marker` at time `t`.
    pub fn camera_from_head_marker_true(&self, t: f64) -> Pose {
        self.world_from_camera.inverse()
            * self.world_from_rig_true
            * self.rig_from_center_eye(t)
            * self.center_eye_from_real_head_marker()
    }

    pub fn camera_from_table_marker_true(&self) -> Pose {
        self.world_from_camera.inverse() * self.world_from_real_table_marker()
    }

    /// Frame `i`: timestamps start at `start_us` and advance by `frame_interval_us`.
    pub fn frame(&mut self, i: usize, start_us: i64) -> RigFrame {
        let timestamp_us = start_us + i as i64 * self.frame_interval_us;
        let t = (timestamp_us - start_us) as f64 * 1e-6;
        let table = self.camera_from_table_marker_true();
        let head = self.camera_from_head_marker_true(t);
        RigFrame {
            timestamp_us,
            world_from_rig: self.world_from_rig_current,
            rig_from_center_eye: self.rig_from_center_eye(t),
            camera_from_table_marker: self.observe(table),
            camera_from_head_marker: self.observe(head),
        }
    }

    /// Head-position error (m) and yaw error (rad) of a rig estimate at time `t`,
    /// and its floor tilt relative to the true rig (deg).
    pub fn errors(&self, world_from_rig: &Pose, t: f64) -> (f64, f64, f64) {
        let eye = self.rig_from_center_eye(t) * self.config.center_eye_from_head_marker;
        let est = *world_from_rig * eye;
        let truth = self.world_from_rig_true * eye;
        let d = self.world_from_rig_true.rotation.inverse() * world_from_rig.rotation;
        let yaw_err = crate::geometry::yaw_of(&d)
            .unwrap_or(std::f64::consts::PI)
            .abs();
        (
            (est.translation - truth.translation).norm(),
            yaw_err,
            crate::geometry::up_axis_tilt_deg(
                &self.world_from_rig_true.rotation,
                &world_from_rig.rotation,
            ),
        )
    }
}
