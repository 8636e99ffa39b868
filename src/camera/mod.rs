//! Frame sources and the frame type handed to detection.

pub mod clock;
mod frame;
pub mod intrinsics_file;
#[cfg(feature = "realsense")]
pub mod realsense;
pub mod recorded;
pub mod replay;
pub mod source;
#[cfg(feature = "uvc")]
pub mod uvc;

pub use frame::{luma_bt601, FrameLayout, GrayImage, PixelFormat};
pub use recorded::{RecordedSession, SessionInfo, SessionWriter};
pub use source::{
    open_source, realsense_devices, AccelSample, CaptureThread, ColorMode, FileClock, Frame,
    FrameSource, Pace, RealSenseDevice, RealSenseMode, SinkControl, SourceError, SourceKind,
    SourceOptions, SourceSpec, SourceState, SourceStatus,
};
