//! Frames and VR poses through detection into calibration: the layer above
//! `vision` (detection, poses) and `camera` (frame sources, recorded
//! sessions) that orchestrates them, for replay, the CLI and the tests.

mod head_offset;
mod replay;
mod watch;

pub use head_offset::{head_offset_from_session, HeadOffsetFrames, HeadOffsetReport};

pub use replay::{replay, FrameCounts, Pipeline, ReplayOptions, ReplayReport};
pub use watch::{watch_recorded, WatchReport};
