//! Saving and loading a calibration: the configuration plus the last result with
//! its quality and time, as versioned JSON with a checksum, written atomically.
//! Also the bounded file reads and the atomic write every file reader and
//! writer of the crate uses (see docs/reliability.md).

use super::{CalibrationConfig, CalibrationResult};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

pub const CALIBRATION_FORMAT: &str = "vrparity-calibration";
pub const CALIBRATION_VERSION: u32 = 1;
/// The largest calibration file read (one is about 3 KiB).
pub const MAX_CALIBRATION_FILE_BYTES: u64 = 1 << 20;

/// What a calibration file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedCalibration {
    pub format: String,
    pub version: u32,
    /// Seconds since the Unix epoch when the result was saved.
    pub saved_at_unix_s: u64,
    pub config: CalibrationConfig,
    pub result: Option<CalibrationResult>,
    /// `crc32:<8 hex digits>` of the compact JSON of every other field, as
    /// written. Files from before the checksum have none and still load; a
    /// file that has one loads only if its content matches it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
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
            checksum: None,
        }
    }

    /// The checksum of the content: the compact JSON of the fields other than
    /// `checksum`. Recomputed from the parsed values on load, so any change to
    /// a value (or a field lost to a default) is a mismatch, whatever the layout.
    pub fn content_checksum(&self) -> String {
        let content = SavedCalibration {
            checksum: None,
            ..self.clone()
        };
        let json = serde_json::to_string(&content).expect("plain data serialises");
        format!("crc32:{:08x}", crc32fast::hash(json.as_bytes()))
    }

    /// The file's text, with the checksum of the content.
    pub fn to_json(&self) -> String {
        let with_checksum = SavedCalibration {
            checksum: Some(self.content_checksum()),
            ..self.clone()
        };
        serde_json::to_string_pretty(&with_checksum).expect("plain data serialises")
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
        // Editors on Windows may add a byte-order mark; it is not content.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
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
        if let Some(stored) = &saved.checksum {
            let actual = saved.content_checksum();
            if *stored != actual {
                return Err(format!(
                    "checksum mismatch (the file says {stored}, its content is {actual}): \
                     the file was changed or damaged after it was saved"
                ));
            }
        }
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
        let text = read_text_limited(path, MAX_CALIBRATION_FILE_BYTES)?;
        Self::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Checks that `path` (after symbolic links) is a regular file no larger than
/// `max_bytes` and returns its size. A FIFO, device or directory would block
/// or never end: refused before it is opened.
pub fn check_regular_file(path: &Path, max_bytes: u64) -> Result<u64, String> {
    let shown = path.display();
    let meta = fs::metadata(path).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a FIFO, socket or device?)"
        };
        return Err(format!("{shown}: cannot read: {kind}"));
    }
    if meta.len() > max_bytes {
        return Err(format!(
            "{shown}: cannot read: {} bytes is more than the {max_bytes} bytes allowed for this file",
            meta.len()
        ));
    }
    Ok(meta.len())
}

/// Reads a whole regular file of at most `max_bytes` (checked before and
/// while reading, so a file growing meanwhile is refused too).
pub fn read_limited(path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    let shown = path.display();
    let size = check_regular_file(path, max_bytes)?;
    let file = fs::File::open(path).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    // Checked again on the open file: it may have been replaced meanwhile.
    if !file.metadata().map(|m| m.is_file()).unwrap_or(false) {
        return Err(format!("{shown}: cannot read: not a regular file"));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{shown}: cannot read: {e}"))?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!(
            "{shown}: cannot read: more than the {max_bytes} bytes allowed for this file"
        ));
    }
    Ok(bytes)
}

/// [`read_limited`] as UTF-8 text, without a leading byte-order mark.
pub fn read_text_limited(path: &Path, max_bytes: u64) -> Result<String, String> {
    let bytes = read_limited(path, max_bytes)?;
    let text = String::from_utf8(bytes).map_err(|e| {
        format!(
            "{}: not UTF-8 text (byte {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_owned(),
        None => text,
    })
}

/// The file a write to `path` must replace: symbolic links are followed (to a
/// target that may not exist yet), so saving through a link updates the
/// linked file instead of replacing the link.
fn write_target(path: &Path) -> Result<PathBuf, String> {
    let mut target = path.to_path_buf();
    for _ in 0..40 {
        match fs::symlink_metadata(&target) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = fs::read_link(&target)
                    .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
                target = match target.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(target),
        }
    }
    Err(format!(
        "{}: cannot write: too many levels of symbolic links",
        path.display()
    ))
}

/// One lock per destination file (by its canonical folder and name), held
/// for a whole save: two saves of one file in this process happen one after
/// the other. Across processes the unique temporary file and the atomic
/// rename suffice: the last rename wins, every reader sees a whole file.
fn path_lock(key: PathBuf) -> Arc<Mutex<()>> {
    static LOCKS: OnceLock<Mutex<HashMap<PathBuf, Arc<Mutex<()>>>>> = OnceLock::new();
    let mut locks = LOCKS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    // Forget locks nobody holds, so the map stays as small as the saves in flight.
    locks.retain(|_, l| Arc::strong_count(l) > 1);
    locks.entry(key).or_default().clone()
}

/// Writes `bytes` to a new uniquely named temporary file in the destination's
/// folder (created exclusively: a file or link placed there beforehand is
/// never followed), fsyncs it, renames it over the destination and fsyncs the
/// folder: the file is the old one or the whole new one, even after a crash
/// or a power cut, and concurrent saves of one path are serialised.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let fail = |e: &dyn std::fmt::Display| format!("{}: cannot write: {e}", path.display());
    let target = write_target(path)?;
    let name = target
        .file_name()
        .ok_or_else(|| format!("{}: not a file path", path.display()))?
        .to_owned();
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let dir = fs::canonicalize(&dir).map_err(|e| fail(&e))?;
    let lock = path_lock(dir.join(&name));
    let _guard = lock.lock().unwrap_or_else(|p| p.into_inner());

    let mut tmp = tempfile::Builder::new()
        .prefix(&format!(".{}.", name.to_string_lossy()))
        .suffix(".tmp~")
        .tempfile_in(&dir)
        .map_err(|e| fail(&e))?;
    // Keep the permissions of the file being replaced (a new one gets the
    // usual rw-r--r--, not the temporary file's private rw-------).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = fs::metadata(&target).map_or(0o644, |m| m.permissions().mode() & 0o7777);
        let _ = tmp
            .as_file()
            .set_permissions(fs::Permissions::from_mode(mode));
    }
    tmp.write_all(bytes).map_err(|e| fail(&e))?;
    tmp.as_file().sync_all().map_err(|e| fail(&e))?;
    // On failure the temporary file is removed when `tmp` is dropped.
    tmp.persist(dir.join(&name)).map_err(|e| fail(&e.error))?;
    // Makes the rename durable; not possible on every platform, so best effort.
    if let Ok(d) = fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}
