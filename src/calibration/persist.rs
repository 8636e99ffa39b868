//! Saving and loading a calibration: the configuration plus the last result with
//! its quality and time, as versioned JSON written atomically.

use super::{CalibrationConfig, CalibrationResult};
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::Path;

pub const CALIBRATION_FORMAT: &str = "vrparity-calibration";
pub const CALIBRATION_VERSION: u32 = 1;

/// What a calibration file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedCalibration {
    pub format: String,
    pub version: u32,
    /// Seconds since the Unix epoch when the result was saved.
    pub saved_at_unix_s: u64,
    pub config: CalibrationConfig,
    pub result: Option<CalibrationResult>,
}

impl SavedCalibration {
    pub fn new(config: CalibrationConfig, result: Option<CalibrationResult>) -> Self {
        let saved_at_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        SavedCalibration {
            format: CALIBRATION_FORMAT.into(),
            version: CALIBRATION_VERSION,
            saved_at_unix_s,
            config,
            result,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain data serialises")
    }

    /// Parses and checks a file's text. Nothing is returned half-checked: a foreign,
    /// truncated, corrupt or newer file is an error naming what is wrong.
    pub fn from_json(text: &str) -> Result<Self, String> {
        // The format and version are checked before the rest, for a clear message.
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            version: Option<u32>,
        }
        let header: Header = serde_json::from_str(text)
            .map_err(|e| format!("not a vrparity calibration file (line {}: {e})", e.line()))?;
        match header.format.as_deref() {
            Some(CALIBRATION_FORMAT) => {}
            Some(other) => {
                return Err(format!(
                    "format is '{other}', expected '{CALIBRATION_FORMAT}'"
                ))
            }
            None => return Err(format!("no \"format\": not a {CALIBRATION_FORMAT} file")),
        }
        match header.version {
            Some(CALIBRATION_VERSION) => {}
            Some(v) => {
                return Err(format!(
                    "version {v} is not supported (this build reads version {CALIBRATION_VERSION})"
                ))
            }
            None => return Err("no \"version\"".into()),
        }
        let saved: SavedCalibration =
            serde_json::from_str(text).map_err(|e| format!("line {}: {e}", e.line()))?;
        saved.config.validate().map_err(|e| e.to_string())?;
        if let Some(r) = &saved.result {
            if !r.world_from_rig.is_finite() {
                return Err("result.world_from_rig contains NaN or infinity".into());
            }
        }
        Ok(saved)
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        write_atomic(path, self.to_json().as_bytes())
    }

    pub fn load(path: &Path) -> Result<Self, String> {
        let text = fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        Self::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Temporary file in the same folder, fsync, rename, fsync of the folder: the
/// file is either the old one or the whole new one, even after a power cut.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let name = path
        .file_name()
        .ok_or_else(|| format!("{}: not a file path", path.display()))?;
    let tmp = path.with_file_name(format!(".{}.tmp~", name.to_string_lossy()));
    let result = (|| -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            // Makes the rename durable; not possible on every platform, so best effort.
            if let Ok(d) = fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    result.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        format!("{}: cannot write: {e}", path.display())
    })
}
