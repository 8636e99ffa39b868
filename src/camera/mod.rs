//! Frame sources and the frame type handed to detection.

mod frame;

pub use frame::GrayImage;
