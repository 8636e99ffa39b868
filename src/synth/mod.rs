//! The simulated rig (`rig`, pose level) and the renderer: draws printed markers seen by a pinhole camera with
//! OpenCV distortion, for the demo, the tests and the accuracy benchmarks.
//!
//! The renderer is *exact*: pixel values are the area coverage of each pixel
//! (OpenCV pixel convention, pixel (u, v) covers [u−½, u+½]×[v−½, v+½]), so an
//! edge lies where the analytic projection puts it. Blur, noise and exposure
//! are applied after that, in that order.

mod raster;
pub mod recall;
mod render;
pub mod rig;
pub mod session;
pub mod watch;

pub use crate::vision::MarkerPattern;
pub use render::{Clutter, Exposure, Lighting, Occluder, Scene, SceneMarker};
