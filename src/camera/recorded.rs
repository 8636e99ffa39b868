//! The recorded-session folder (DESIGN §7): `session.json`, `frames.csv` with
//! PNG frames, `vr_poses.csv`, and — optional — `accel.csv` (the camera's
//! accelerometer). What the plugin records and `replay` reads.

use super::image_io::{read_image_sized, write_png};
pub use crate::calibration::write_atomic;
use crate::calibration::{AccelSample, CalibrationConfig, MarkerSpec, VrPose};
use crate::camera::GrayImage;
use crate::geometry::{CameraIntrinsics, Pose};
use crate::vision::Dictionary;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

pub const SESSION_FORMAT: &str = "vrparity-session";
pub const SESSION_VERSION: u32 = 1;
pub const VR_POSES_HEADER: &str = "timestamp_us,rig_px,rig_py,rig_pz,rig_qx,rig_qy,rig_qz,rig_qw,eye_px,eye_py,eye_pz,eye_qx,eye_qy,eye_qz,eye_qw";
pub const FRAMES_HEADER: &str = "timestamp_us,file";
/// `accel.csv` (optional: older sessions and cameras without an IMU have none):
/// the specific force in m/s² in the colour camera frame, OpenCV axes (+Y
/// down: a level camera at rest reads about (0, −9.8, 0)), on the frames' clock.
pub const ACCEL_HEADER: &str = "timestamp_us,ax,ay,az";

/// The largest `session.json` read (one is under 1 KiB).
pub const MAX_SESSION_JSON_BYTES: u64 = 1 << 20;
/// The largest CSV read: `vr_poses.csv` of an hour at 90 Hz is about 65 MB.
pub const MAX_CSV_BYTES: u64 = 128 << 20;
/// The largest position read from a session, m: the rig, the head, the table
/// marker and the head marker's mount are all within a room.
pub const MAX_POSITION_M: f64 = crate::calibration::MAX_POSITION_M;

/// The largest accelerometer reading accepted, m/s².
pub const MAX_ACCEL_M_S2: f64 = 1000.0;

/// `session.json`. Extra fields are ignored, so newer writers stay readable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    pub format: String,
    pub version: u32,
    pub camera: CameraIntrinsics,
    pub dictionary: Dictionary,
    pub table_marker: MarkerSpec,
    pub head_marker: MarkerSpec,
    pub world_from_table_marker: Pose,
    pub center_eye_from_head_marker: Pose,
}

impl SessionInfo {
    pub fn new(
        camera: CameraIntrinsics,
        dictionary: Dictionary,
        config: &CalibrationConfig,
    ) -> Self {
        SessionInfo {
            format: SESSION_FORMAT.into(),
            version: SESSION_VERSION,
            camera,
            dictionary,
            table_marker: config.table_marker,
            head_marker: config.head_marker,
            world_from_table_marker: config.world_from_table_marker,
            center_eye_from_head_marker: config.center_eye_from_head_marker,
        }
    }

    /// The calibration configuration this session describes (method and count as given).
    pub fn calibration_config(&self, base: &CalibrationConfig) -> CalibrationConfig {
        CalibrationConfig {
            table_marker: self.table_marker,
            head_marker: self.head_marker,
            world_from_table_marker: self.world_from_table_marker,
            center_eye_from_head_marker: self.center_eye_from_head_marker,
            ..base.clone()
        }
    }
}

/// One line of `frames.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEntry {
    pub timestamp_us: i64,
    /// Relative to the session folder.
    pub file: PathBuf,
}

/// A session folder, loaded and checked (frames are read lazily).
#[derive(Debug, Clone)]
pub struct RecordedSession {
    pub folder: PathBuf,
    pub info: SessionInfo,
    pub frames: Vec<FrameEntry>,
    pub vr_poses: Vec<VrPose>,
    /// `accel.csv`, empty when the session has none.
    pub accel: Vec<AccelSample>,
}

fn read_text(path: &Path, max_bytes: u64) -> Result<String, String> {
    crate::calibration::read_text_limited(path, max_bytes)
}

fn parse_i64(path: &Path, line: usize, name: &str, s: &str) -> Result<i64, String> {
    s.trim()
        .parse::<i64>()
        .map_err(|_| format!("{}:{line}: {name} '{s}' is not an integer", path.display()))
}

fn parse_f64(path: &Path, line: usize, name: &str, s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{}:{line}: {name} '{s}' is not a number", path.display()))?;
    if !v.is_finite() {
        return Err(format!("{}:{line}: {name} is {v}", path.display()));
    }
    Ok(v)
}

/// Data lines of a CSV with the given header: (line number, fields).
fn csv_rows<'a>(
    path: &'a Path,
    text: &'a str,
    header: &str,
) -> Result<impl Iterator<Item = (usize, Vec<&'a str>)> + 'a, String> {
    // A byte-order mark (spreadsheet exports) is not part of the header.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text.lines().enumerate();
    let first = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if first != header {
        // Printed escaped: an invisible character must show in the message.
        return Err(format!(
            "{}:1: expected the header '{header}', found {first:?}",
            path.display()
        ));
    }
    Ok(lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.split(',').collect())))
}

/// The text of a session folder's files, for [`RecordedSession::parse`].
#[derive(Debug, Clone, Copy)]
pub struct SessionTexts<'a> {
    pub session_json: &'a str,
    pub frames_csv: &'a str,
    pub vr_poses_csv: &'a str,
    /// None when the session has no `accel.csv`.
    pub accel_csv: Option<&'a str>,
}

impl RecordedSession {
    /// Reads and checks a session folder. Every file is read bounded
    /// ([`MAX_SESSION_JSON_BYTES`], [`MAX_CSV_BYTES`]) and must be a regular
    /// file; frames are only read by [`RecordedSession::load_frame`].
    pub fn load(folder: impl AsRef<Path>) -> Result<Self, String> {
        let folder = folder.as_ref();
        let session_json = read_text(&folder.join("session.json"), MAX_SESSION_JSON_BYTES)?;
        let frames_csv = read_text(&folder.join("frames.csv"), MAX_CSV_BYTES)?;
        let vr_poses_csv = read_text(&folder.join("vr_poses.csv"), MAX_CSV_BYTES)?;
        let accel_path = folder.join("accel.csv");
        // Absent means no file at all: a broken link or an unreadable file is an error.
        let accel_csv = match fs::symlink_metadata(&accel_path) {
            Ok(_) => Some(read_text(&accel_path, MAX_CSV_BYTES)?),
            Err(_) => None,
        };
        let texts = SessionTexts {
            session_json: &session_json,
            frames_csv: &frames_csv,
            vr_poses_csv: &vr_poses_csv,
            accel_csv: accel_csv.as_deref(),
        };
        Self::parse(folder, texts)
    }

    /// Checks a session from its files' text (messages name the files in
    /// `folder`); what [`RecordedSession::load`] does after reading.
    pub fn parse(folder: impl AsRef<Path>, texts: SessionTexts<'_>) -> Result<Self, String> {
        let folder = folder.as_ref().to_path_buf();
        let info_path = folder.join("session.json");
        let text = texts.session_json;
        let info: SessionInfo = serde_json::from_str(text.strip_prefix('\u{feff}').unwrap_or(text))
            .map_err(|e| format!("{}:{}: {e}", info_path.display(), e.line()))?;
        if info.format != SESSION_FORMAT {
            return Err(format!(
                "{}: format is '{}', expected '{SESSION_FORMAT}'",
                info_path.display(),
                info.format
            ));
        }
        if info.version != SESSION_VERSION {
            return Err(format!(
                "{}: version {} is not supported (this build reads version {SESSION_VERSION})",
                info_path.display(),
                info.version
            ));
        }
        info.camera
            .validate()
            .map_err(|e| format!("{}: {e}", info_path.display()))?;
        info.calibration_config(&CalibrationConfig::default())
            .validate()
            .map_err(|e| format!("{}: {e}", info_path.display()))?;

        let frames_path = folder.join("frames.csv");
        let mut frames = Vec::new();
        for (line, f) in csv_rows(&frames_path, texts.frames_csv, FRAMES_HEADER)? {
            if f.len() != 2 {
                return Err(format!(
                    "{}:{line}: expected 2 fields (timestamp_us,file), found {}",
                    frames_path.display(),
                    f.len()
                ));
            }
            let timestamp_us = parse_i64(&frames_path, line, "timestamp_us", f[0])?;
            let file = PathBuf::from(f[1].trim());
            if file.as_os_str().is_empty() {
                return Err(format!(
                    "{}:{line}: the file field is empty",
                    frames_path.display()
                ));
            }
            if file.is_absolute() || file.components().any(|c| c.as_os_str() == "..") {
                return Err(format!(
                    "{}:{line}: file '{}' must be relative to the session folder",
                    frames_path.display(),
                    file.display()
                ));
            }
            if let Some(prev) = frames.last().map(|p: &FrameEntry| p.timestamp_us) {
                if timestamp_us < prev {
                    return Err(format!(
                        "{}:{line}: timestamp {timestamp_us} is older than the previous frame's ({prev})",
                        frames_path.display()
                    ));
                }
            }
            frames.push(FrameEntry { timestamp_us, file });
        }

        let poses_path = folder.join("vr_poses.csv");
        let mut vr_poses: Vec<VrPose> = Vec::new();
        for (line, f) in csv_rows(&poses_path, texts.vr_poses_csv, VR_POSES_HEADER)? {
            if f.len() != 15 {
                return Err(format!(
                    "{}:{line}: expected 15 fields, found {}",
                    poses_path.display(),
                    f.len()
                ));
            }
            let names: Vec<&str> = VR_POSES_HEADER.split(',').collect();
            let timestamp_us = parse_i64(&poses_path, line, names[0], f[0])?;
            let mut v = [0.0; 14];
            for (k, slot) in v.iter_mut().enumerate() {
                *slot = parse_f64(&poses_path, line, names[k + 1], f[k + 1])?;
                // Positions (rig_p*, eye_p*) are within a room; rotations are normalised.
                if k % 7 < 3 && slot.abs() > MAX_POSITION_M {
                    return Err(format!(
                        "{}:{line}: {} = {:?} is beyond ±{MAX_POSITION_M} m",
                        poses_path.display(),
                        names[k + 1],
                        *slot
                    ));
                }
            }
            let pose = |o: usize, name: &str| {
                Pose::from_unity(
                    [v[o], v[o + 1], v[o + 2]],
                    [v[o + 3], v[o + 4], v[o + 5], v[o + 6]],
                )
                .map_err(|e| format!("{}:{line}: {name}: {e}", poses_path.display()))
            };
            let world_from_rig = pose(0, "world_from_rig")?;
            let rig_from_center_eye = pose(7, "rig_from_center_eye")?;
            if let Some(prev) = vr_poses.last() {
                if timestamp_us < prev.timestamp_us {
                    return Err(format!(
                        "{}:{line}: timestamp {timestamp_us} is older than the previous pose's ({})",
                        poses_path.display(),
                        prev.timestamp_us
                    ));
                }
            }
            vr_poses.push(VrPose {
                timestamp_us,
                world_from_rig,
                rig_from_center_eye,
            });
        }
        let accel_path = folder.join("accel.csv");
        let mut accel = Vec::new();
        if let Some(text) = texts.accel_csv {
            let names: Vec<&str> = ACCEL_HEADER.split(',').collect();
            for (line, f) in csv_rows(&accel_path, text, ACCEL_HEADER)? {
                if f.len() != 4 {
                    return Err(format!(
                        "{}:{line}: expected 4 fields ({ACCEL_HEADER}), found {}",
                        accel_path.display(),
                        f.len()
                    ));
                }
                let timestamp_us = parse_i64(&accel_path, line, names[0], f[0])?;
                let mut v = [0.0; 3];
                for (k, slot) in v.iter_mut().enumerate() {
                    *slot = parse_f64(&accel_path, line, names[k + 1], f[k + 1])?;
                    // An accelerometer at rest reads 9.8; ±16 g is the usual full scale.
                    if slot.abs() > MAX_ACCEL_M_S2 {
                        return Err(format!(
                            "{}:{line}: {} = {:?} is beyond ±{MAX_ACCEL_M_S2} m/s²",
                            accel_path.display(),
                            names[k + 1],
                            *slot
                        ));
                    }
                }
                accel.push(AccelSample {
                    timestamp_us,
                    camera_cv: v.into(),
                });
            }
            accel.sort_by_key(|a| a.timestamp_us);
        }
        Ok(RecordedSession {
            folder,
            info,
            frames,
            vr_poses,
            accel,
        })
    }

    /// Reads frame `i` as grey. The error names the file.
    pub fn load_frame(&self, i: usize) -> Result<GrayImage, String> {
        let entry = self
            .frames
            .get(i)
            .ok_or_else(|| format!("frame {i} is out of range"))?;
        let path = self.folder.join(&entry.file);
        let camera = (self.info.camera.width, self.info.camera.height);
        let image = read_image_sized(&path, Some(camera))?;
        if image.width != self.info.camera.width || image.height != self.info.camera.height {
            return Err(format!(
                "{}: image is {}x{}, but session.json says the camera is {}x{}",
                path.display(),
                image.width,
                image.height,
                self.info.camera.width,
                self.info.camera.height
            ));
        }
        Ok(image)
    }
}

/// Writes a session folder. Files are written to temporary names and renamed
/// at [`SessionWriter::finish`], so a reader never sees a half-written session.
pub struct SessionWriter {
    folder: PathBuf,
    frames_csv: String,
    poses_csv: String,
    accel_csv: String,
    frame_count: usize,
}

fn pose_fields(out: &mut String, p: &Pose) {
    let [x, y, z] = p.position_array();
    let [qx, qy, qz, qw] = p.rotation_xyzw();
    // {:?} prints the shortest representation that round-trips exactly.
    let _ = write!(out, ",{x:?},{y:?},{z:?},{qx:?},{qy:?},{qz:?},{qw:?}");
}

impl SessionWriter {
    pub fn create(folder: impl AsRef<Path>, info: &SessionInfo) -> Result<Self, String> {
        let folder = folder.as_ref().to_path_buf();
        fs::create_dir_all(folder.join("frames"))
            .map_err(|e| format!("{}: cannot create: {e}", folder.display()))?;
        let json = serde_json::to_string_pretty(info).map_err(|e| e.to_string())?;
        write_atomic(&folder.join("session.json"), json.as_bytes())?;
        Ok(SessionWriter {
            folder,
            frames_csv: format!("{FRAMES_HEADER}\n"),
            poses_csv: format!("{VR_POSES_HEADER}\n"),
            accel_csv: String::new(),
            frame_count: 0,
        })
    }

    pub fn add_frame(&mut self, timestamp_us: i64, image: &GrayImage) -> Result<(), String> {
        let name = format!("frames/{:06}.png", self.frame_count);
        write_png(image, self.folder.join(&name))?;
        let _ = writeln!(self.frames_csv, "{timestamp_us},{name}");
        self.frame_count += 1;
        Ok(())
    }

    pub fn add_vr_pose(&mut self, pose: &VrPose) {
        let _ = write!(self.poses_csv, "{}", pose.timestamp_us);
        pose_fields(&mut self.poses_csv, &pose.world_from_rig);
        pose_fields(&mut self.poses_csv, &pose.rig_from_center_eye);
        self.poses_csv.push('\n');
    }

    /// One accelerometer reading; `accel.csv` is written only if there is one.
    pub fn add_accel(&mut self, sample: &AccelSample) {
        if self.accel_csv.is_empty() {
            let _ = writeln!(self.accel_csv, "{ACCEL_HEADER}");
        }
        let v = sample.camera_cv;
        let _ = writeln!(
            self.accel_csv,
            "{},{:?},{:?},{:?}",
            sample.timestamp_us, v.x, v.y, v.z
        );
    }

    pub fn finish(self) -> Result<PathBuf, String> {
        if !self.accel_csv.is_empty() {
            write_atomic(&self.folder.join("accel.csv"), self.accel_csv.as_bytes())?;
        }
        write_atomic(&self.folder.join("vr_poses.csv"), self.poses_csv.as_bytes())?;
        write_atomic(&self.folder.join("frames.csv"), self.frames_csv.as_bytes())?;
        Ok(self.folder)
    }
}
