//! The stable status codes returned by every fallible function.

use crate::calibration::CalibrationError;
use std::ffi::CStr;

/// Result of a vrparity call. Values are stable across ABI versions;
/// new codes may be added, existing ones never change meaning.
/// On any status but `VRP_STATUS_OK` from a call taking a context,
/// `vrp_last_error` gives a message naming the function and the argument;
/// `vrp_get_transform`, `vrp_last_error` and `vrp_calibration_failure` leave
/// the last error unchanged (except on a panic).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpStatus {
    /// Success.
    Ok = 0,
    /// A required pointer argument was NULL (or misaligned).
    NullPointer = 1,
    /// An argument is out of range (unknown enum value, bad size, ...).
    InvalidArgument = 2,
    /// A number was NaN or infinite.
    NotFinite = 3,
    /// A quaternion's norm differs from 1 by more than 1e-3.
    NotUnitQuaternion = 4,
    /// The operation is not allowed while a calibration is collecting
    /// (or, for `vrp_get_transform`, the transform was being updated: retry next frame).
    Busy = 5,
    /// No calibration has converged yet.
    NoResult = 6,
    /// Not enough usable samples to calibrate.
    NotEnoughSamples = 7,
    /// The calibration failed (degenerate geometry, inconsistent input, ...).
    CalibrationFailed = 8,
    /// The caller's buffer was too small; the output was truncated.
    BufferTooSmall = 9,
    /// The configuration was rejected.
    InvalidConfig = 10,
    /// `vrp_feed_frame` was called before `vrp_set_camera`.
    CameraNotSet = 11,
    /// A waiting call (`vrp_flush`) gave up after its timeout.
    Timeout = 12,
    /// A file or folder could not be read or written (missing, no permission,
    /// disk full, ...); the message names it and the system's reason.
    IoError = 13,
    /// A file was read but is not a valid vrparity file (corrupt, truncated,
    /// another format, a newer version, an invalid configuration); the message
    /// names the file and what is wrong. Nothing was changed.
    BadFile = 14,
    /// This build of the plugin lacks the feature asked for (for example
    /// RealSense support); the message names it.
    NotSupported = 15,
    /// A Rust panic was caught at the boundary. The context stays usable.
    Panic = 100,
    /// An internal error that should not happen; please report it.
    Internal = 101,
}

impl VrpStatus {
    pub(crate) fn name(self) -> &'static CStr {
        match self {
            VrpStatus::Ok => c"VRP_STATUS_OK",
            VrpStatus::NullPointer => c"VRP_STATUS_NULL_POINTER",
            VrpStatus::InvalidArgument => c"VRP_STATUS_INVALID_ARGUMENT",
            VrpStatus::NotFinite => c"VRP_STATUS_NOT_FINITE",
            VrpStatus::NotUnitQuaternion => c"VRP_STATUS_NOT_UNIT_QUATERNION",
            VrpStatus::Busy => c"VRP_STATUS_BUSY",
            VrpStatus::NoResult => c"VRP_STATUS_NO_RESULT",
            VrpStatus::NotEnoughSamples => c"VRP_STATUS_NOT_ENOUGH_SAMPLES",
            VrpStatus::CalibrationFailed => c"VRP_STATUS_CALIBRATION_FAILED",
            VrpStatus::BufferTooSmall => c"VRP_STATUS_BUFFER_TOO_SMALL",
            VrpStatus::InvalidConfig => c"VRP_STATUS_INVALID_CONFIG",
            VrpStatus::CameraNotSet => c"VRP_STATUS_CAMERA_NOT_SET",
            VrpStatus::Timeout => c"VRP_STATUS_TIMEOUT",
            VrpStatus::IoError => c"VRP_STATUS_IO_ERROR",
            VrpStatus::BadFile => c"VRP_STATUS_BAD_FILE",
            VrpStatus::NotSupported => c"VRP_STATUS_NOT_SUPPORTED",
            VrpStatus::Panic => c"VRP_STATUS_PANIC",
            VrpStatus::Internal => c"VRP_STATUS_INTERNAL",
        }
    }

    /// All codes, for the name lookup of a raw value coming from C.
    pub(crate) const ALL: [VrpStatus; 18] = [
        VrpStatus::Ok,
        VrpStatus::NullPointer,
        VrpStatus::InvalidArgument,
        VrpStatus::NotFinite,
        VrpStatus::NotUnitQuaternion,
        VrpStatus::Busy,
        VrpStatus::NoResult,
        VrpStatus::NotEnoughSamples,
        VrpStatus::CalibrationFailed,
        VrpStatus::BufferTooSmall,
        VrpStatus::InvalidConfig,
        VrpStatus::CameraNotSet,
        VrpStatus::Timeout,
        VrpStatus::IoError,
        VrpStatus::BadFile,
        VrpStatus::NotSupported,
        VrpStatus::Panic,
        VrpStatus::Internal,
    ];

    pub(crate) fn from_raw(raw: u32) -> Option<VrpStatus> {
        VrpStatus::ALL.iter().copied().find(|s| *s as u32 == raw)
    }
}

/// An error on its way out through the ABI: the code and the message stored as
/// the context's last error.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FfiError {
    pub status: VrpStatus,
    pub message: String,
}

impl FfiError {
    pub fn new(status: VrpStatus, message: impl Into<String>) -> Self {
        FfiError {
            status,
            message: message.into(),
        }
    }
}

impl From<CalibrationError> for FfiError {
    fn from(e: CalibrationError) -> Self {
        let status = match &e {
            CalibrationError::InvalidConfig(_) => VrpStatus::InvalidConfig,
            CalibrationError::InvalidInput(_) => VrpStatus::InvalidArgument,
            CalibrationError::Busy => VrpStatus::Busy,
            CalibrationError::NotEnoughSamples { .. } => VrpStatus::NotEnoughSamples,
            CalibrationError::Geometry(_) => VrpStatus::CalibrationFailed,
        };
        FfiError::new(status, e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_the_header_spelling_and_raw_values_roundtrip() {
        for s in VrpStatus::ALL {
            assert_eq!(VrpStatus::from_raw(s as u32), Some(s));
            let name = s.name().to_str().unwrap();
            assert!(name.starts_with("VRP_STATUS_"), "{name}");
            // The Debug name in SCREAMING_SNAKE_CASE is what cbindgen emits.
            let mut snake = String::new();
            for (i, ch) in format!("{s:?}").chars().enumerate() {
                if ch.is_uppercase() && i > 0 {
                    snake.push('_');
                }
                snake.push(ch.to_ascii_uppercase());
            }
            assert_eq!(name, format!("VRP_STATUS_{snake}"));
        }
        assert_eq!(VrpStatus::from_raw(12345), None);
    }
}
