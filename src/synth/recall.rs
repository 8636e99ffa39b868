//! The recall test set (issue 12): single views of standard-layout markers
//! under the conditions that make real detectors miss them — a quiet zone of
//! exactly one cell, dark or cluttered surroundings touching it, heavy blur
//! and noise, JPEG, uneven light and glare, tags of 15–30 px, and a corner
//! hidden. Each view holds two AprilTag 36h11 markers at random poses; the
//! truth corners come from the renderer.

use super::{Lighting, Occluder, Scene, SceneMarker};
use crate::calibration::MarkerSpec;
use crate::camera::{jpeg_roundtrip, GrayImage};
use crate::geometry::CameraIntrinsics;
use crate::geometry::Pose;
use crate::vision::{marker_pattern, Dictionary, FrameProcessor, VisionError};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use std::fmt;

/// What makes a view hard. Every condition uses the standard 1-cell quiet zone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RecallCondition {
    /// Mid-grey background with some clutter, blur σ 0.8 px, noise σ 2.
    Standard,
    /// Black plastic (reflectance 0.03, 4 cells wide) touching the quiet
    /// zone, as around a head marker on a headset.
    DarkSurround,
    /// Dense clutter (dark and light shapes, text) touching the quiet zone.
    Clutter,
    /// Blur σ 1.5 px.
    Blur,
    /// Sensor noise σ 5 grey levels.
    Noise,
    /// JPEG quality 75 (after blur and noise, like a webcam or photo).
    Jpeg,
    /// Illumination falling to 30 % across the image.
    Gradient,
    /// A glare spot (specular reflection off the print) on the first marker.
    Glare,
    /// Tags whose shortest side is 15–30 px.
    Small,
    /// One corner of each marker hidden by a blob: the marker must be
    /// dropped or given its true corners, never wrong ones.
    OccludedCorner,
}

impl RecallCondition {
    pub const ALL: [RecallCondition; 10] = [
        RecallCondition::Standard,
        RecallCondition::DarkSurround,
        RecallCondition::Clutter,
        RecallCondition::Blur,
        RecallCondition::Noise,
        RecallCondition::Jpeg,
        RecallCondition::Gradient,
        RecallCondition::Glare,
        RecallCondition::Small,
        RecallCondition::OccludedCorner,
    ];

    pub fn name(self) -> &'static str {
        match self {
            RecallCondition::Standard => "standard",
            RecallCondition::DarkSurround => "dark-surround",
            RecallCondition::Clutter => "clutter",
            RecallCondition::Blur => "blur-1.5",
            RecallCondition::Noise => "noise-5",
            RecallCondition::Jpeg => "jpeg-75",
            RecallCondition::Gradient => "gradient",
            RecallCondition::Glare => "glare",
            RecallCondition::Small => "small-15-30px",
            RecallCondition::OccludedCorner => "occluded-corner",
        }
    }

    /// Whether its markers are fully visible (counted for recall), as
    /// opposed to partly hidden (counted only for wrong corners).
    pub fn fully_visible(self) -> bool {
        self != RecallCondition::OccludedCorner
    }
}

impl fmt::Display for RecallCondition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One rendered view and its truth.
pub struct RecallView {
    pub image: GrayImage,
    /// Per marker: id and true corners (OpenCV order and pixel convention).
    pub markers: Vec<(i32, [Vector2<f64>; 4])>,
}

/// Ids of the two markers in a view (of AprilTag 36h11).
pub const RECALL_IDS: [i32; 2] = [0, 1];

/// The dictionary of the recall set.
pub const RECALL_DICTIONARY: Dictionary = Dictionary::AprilTag36h11;

/// The plugin's detection path for the recall set at `width × height`: a
/// frame processor with the set's two ids (10 cm) as table and head markers.
pub fn recall_processor(width: u32, height: u32) -> Result<FrameProcessor, VisionError> {
    let spec = |id| MarkerSpec { id, size_m: 0.1 };
    FrameProcessor::new(
        RECALL_DICTIONARY,
        CameraIntrinsics::d435i_like(width, height),
        spec(RECALL_IDS[0]),
        spec(RECALL_IDS[1]),
    )
}

/// Renders view `seed` of `condition` at `width × height` (D435i-like intrinsics).
pub fn recall_view(
    condition: RecallCondition,
    width: u32,
    height: u32,
    seed: u64,
) -> Result<RecallView, String> {
    let mut rng = StdRng::seed_from_u64(seed ^ (condition as u64) << 40 ^ u64::from(width) << 20);
    let mut scene = Scene::d435i_like(width, height);
    scene.seed = rng.gen();
    scene.background = rng.gen_range(0.3..0.7);
    scene.blur_sigma_px = 0.8;
    scene.noise_sigma = 2.0;
    scene.clutter.count = 12;
    scene.clutter.max_size_px = width as f64 / 8.0;
    let fx = scene.intrinsics.fx;
    let (w, h) = (width as f64, height as f64);
    let size_m = 0.1;
    // Two markers side by side: left and right halves of the image, each
    // fully inside its half with its quiet zone (drawn again until it is).
    let cells = RECALL_DICTIONARY.cells() as f64;
    for (k, &id) in RECALL_IDS.iter().enumerate() {
        let mut placed = false;
        for _ in 0..100 {
            let width_px = if condition == RecallCondition::Small {
                rng.gen_range(15.0..30.0)
            } else {
                // Shortest side ≥ 20 px, up to a tenth of the frame width (at least 60 px).
                rng.gen_range(20.0..(w / 10.0).max(60.0))
            };
            let z = fx * size_m / width_px;
            let half = w / 2.0;
            let u = rng.gen_range(k as f64 * half..(k as f64 + 1.0) * half);
            let v = rng.gen_range(0.0..h);
            let cam = &scene.intrinsics;
            let x = (u - cam.cx) / cam.fx * z;
            let y = -(v - cam.cy) / cam.fy * z;
            let rotation =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.gen_range(-3.2..3.2))
                    * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), rng.gen_range(-0.8..0.8))
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.gen_range(-0.8..0.8));
            let mut m = SceneMarker::new(
                marker_pattern(RECALL_DICTIONARY, id)?,
                size_m,
                Pose::new(rotation, Vector3::new(x, y, z)),
            );
            if condition == RecallCondition::DarkSurround {
                m.surround_cells = 4.0;
                m.surround_level = 0.03;
            }
            scene.markers.push(m);
            let i = scene.markers.len() - 1;
            // The drawn width is the *shortest* side seen (tilt
            // foreshortens): move the marker along its line of sight until it is.
            if let Some(c) = scene.marker_corners_px(i) {
                let shortest = (0..4)
                    .map(|k| (c[(k + 1) % 4] - c[k]).norm())
                    .fold(f64::MAX, f64::min);
                scene.markers[i].world_from_marker.translation *= shortest / width_px;
            }
            let inside = scene.marker_corners_px(i).is_some_and(|c| {
                let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
                c.iter().all(|p| {
                    let q = centre + (p - centre) * (cells + 2.0) / cells;
                    q.x >= k as f64 * half + 3.0
                        && q.x <= (k as f64 + 1.0) * half - 3.0
                        && q.y >= 3.0
                        && q.y <= h - 4.0
                })
            });
            if inside {
                placed = true;
                break;
            }
            scene.markers.pop();
        }
        if !placed {
            return Err(format!(
                "recall view {seed}: no room for marker {id} at {width}x{height}"
            ));
        }
    }
    match condition {
        RecallCondition::Clutter => {
            scene.clutter.count = 120;
            scene.clutter.max_size_px = w / 12.0;
        }
        RecallCondition::Blur => scene.blur_sigma_px = 1.5,
        RecallCondition::Noise => scene.noise_sigma = 5.0,
        RecallCondition::Gradient => {
            scene.lighting = Lighting {
                gradient: 0.7,
                gradient_angle: rng.gen_range(0.0..std::f64::consts::TAU),
                glare: None,
            };
        }
        _ => {}
    }
    let mut markers = Vec::new();
    for (i, &id) in RECALL_IDS.iter().enumerate() {
        let c = scene
            .marker_corners_px(i)
            .ok_or_else(|| format!("recall view {seed}: marker {id} does not project"))?;
        markers.push((id, c));
    }
    if condition == RecallCondition::Glare {
        // Glare on the first marker, off its centre: up to 70 % of white
        // added at its peak (a matte print under a lamp; a laminated one can
        // saturate, which no detector reads).
        let c = markers[0].1;
        let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
        let side = (c[1] - c[0]).norm();
        let spot = centre + (c[rng.gen_range(0..4)] - centre) * rng.gen_range(0.0..0.8);
        scene.lighting.glare = Some((spot, 0.25 * side, rng.gen_range(0.3..0.7)));
    }
    if condition == RecallCondition::OccludedCorner {
        for (_, c) in &markers {
            let corner = c[rng.gen_range(0..4)];
            let radius = 0.12 * (c[1] - c[0]).norm() + 2.0;
            let polygon = (0..12)
                .map(|k| {
                    let a = k as f64 / 12.0 * std::f64::consts::TAU;
                    corner + Vector2::new(a.cos(), a.sin()) * radius * rng.gen_range(0.8..1.2)
                })
                .collect();
            scene.occluders.push(Occluder {
                polygon,
                level: rng.gen_range(0.0..1.0),
            });
        }
    }
    scene.validate()?;
    let mut image = scene.render();
    if condition == RecallCondition::Jpeg {
        image = jpeg_roundtrip(&image, 75)?;
    }
    Ok(RecallView { image, markers })
}

/// How one detector did on one marker of a view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RecallOutcome {
    /// The right id at the marker's place, its corners within
    /// [`WRONG_CORNERS_PX`] of the truth; the largest corner error, px.
    Found(f64),
    /// The right id at the marker's place, but a corner further off than
    /// [`WRONG_CORNERS_PX`]: a wrong quad (part of the quiet zone, an
    /// occluder's edge), worse than no detection.
    WrongCorners(f64),
    Missed,
}

/// A detection whose worst corner is further than this from the truth has
/// wrong corners, px (OpenCV's unrefined corners are within about a pixel).
pub const WRONG_CORNERS_PX: f64 = 2.0;

/// Scores `found` (id and corners per detection) against marker `truth`: the
/// detection of its id nearest to its centre (within half a side) counts.
pub fn score(
    found: &[(i32, [Vector2<f64>; 4])],
    truth: &(i32, [Vector2<f64>; 4]),
) -> RecallOutcome {
    let Some(differences) = corner_differences(found, truth) else {
        return RecallOutcome::Missed;
    };
    let worst = differences.into_iter().fold(0.0, f64::max);
    if worst <= WRONG_CORNERS_PX {
        RecallOutcome::Found(worst)
    } else {
        RecallOutcome::WrongCorners(worst)
    }
}

/// How far each corner of the detection of `truth`'s id nearest to its
/// centre (within half its first side) is from `truth`'s same corner, px, in
/// corner order (a detection turned by a quarter counts as far off); `None`
/// when no detection of that id is there. Also what the real photographs are
/// scored by (tests/photo.rs, `cargo bench --bench recall`), where the truth
/// is another detector's.
pub fn corner_differences(
    found: &[(i32, [Vector2<f64>; 4])],
    truth: &(i32, [Vector2<f64>; 4]),
) -> Option<[f64; 4]> {
    let centre = |c: &[Vector2<f64>; 4]| c.iter().sum::<Vector2<f64>>() / 4.0;
    let side = (truth.1[1] - truth.1[0]).norm();
    let (_, c) = found
        .iter()
        .filter(|(id, _)| *id == truth.0)
        .map(|(_, c)| ((centre(c) - centre(&truth.1)).norm(), c))
        .filter(|(d, _)| *d < 0.5 * side)
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    Some(std::array::from_fn(|k| (c[k] - truth.1[k]).norm()))
}
