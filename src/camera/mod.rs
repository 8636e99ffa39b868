//! Frame sources and the frame type handed to detection.

mod frame;
pub mod recorded;
pub mod replay;

pub use frame::GrayImage;
pub use recorded::{RecordedSession, SessionInfo, SessionWriter};
