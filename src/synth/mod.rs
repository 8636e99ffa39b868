//! The simulated rig (`rig`, pose level) and the renderer: draws printed markers seen by a pinhole camera with
//! OpenCV distortion, for the demo, the tests and the accuracy benchmarks.
//!
//! The renderer is *exact*: pixel values are the area coverage of each pixel
//! (OpenCV pixel convention, pixel (u, v) covers [u−½, u+½]×[v−½, v+½]), so an
//! edge lies where the analytic projection puts it. Exposure, blur and noise
//! are applied after that, in that order; near markers the blur comes before
//! the pixels' integration, as in a camera (on a finer grid, `view`).

mod marker_raster;
mod raster;
pub mod recall;
mod render;
pub mod rig;
pub mod session;
mod view;
pub mod watch;

pub use crate::vision::MarkerPattern;
pub use render::{Clutter, Exposure, Lighting, Occluder, Scene, SceneMarker};
pub use view::edge_pixel_dark_fraction;
