//! Frame sources and the frame type handed to detection.

mod frame;
pub mod recorded;
pub mod replay;

pub use frame::{luma_bt601, FrameLayout, GrayImage, PixelFormat};
pub use recorded::{RecordedSession, SessionInfo, SessionWriter};
