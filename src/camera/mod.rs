//! Frame sources and the frame type handed to detection.

pub mod clock;
mod frame;
pub mod image_io;
pub mod intrinsics_file;
mod open;
#[cfg(feature = "realsense")]
pub mod realsense;
pub mod recorded;
pub mod source;
#[cfg(feature = "uvc")]
pub mod uvc;

pub use frame::{luma_bt601, FrameLayout, GrayImage, PixelFormat};
pub use image_io::{decode_image, jpeg_roundtrip, read_image, read_image_sized, write_png};
pub use open::{open_source, realsense_devices};
pub use recorded::{RecordedSession, SessionInfo, SessionTexts, SessionWriter};
pub use source::{
    AccelSample, CaptureThread, ColorMode, FileClock, Frame, FrameSource, Pace, RealSenseDevice,
    RealSenseMode, SinkControl, SourceError, SourceKind, SourceOptions, SourceSpec, SourceState,
    SourceStatus,
};
