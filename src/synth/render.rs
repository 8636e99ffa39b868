//! The scene and its renderer: background, clutter, the markers (exactly, in
//! `marker_raster`), occluders, lighting and exposure, then the blur (before
//! the pixels' integration near markers, `view`), noise and 8-bit rounding.

use super::marker_raster::{corners_px, draw_markers, PixelBox};
use super::raster::{fill_polygon, gaussian_blur, Paint, Scratch, P2};
use super::view::View;
use crate::camera::GrayImage;
use crate::geometry::{CameraIntrinsics, Pose};
use crate::vision::MarkerPattern;
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Reflectance of black ink and white paper; exposure maps them to grey levels.
pub(super) const BLACK: f64 = 0.0;
pub(super) const WHITE: f64 = 1.0;
thread_local! {
    /// Per-thread working buffers (levels, blur scratch), reused across frames.
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> = const {
        std::cell::RefCell::new((Vec::new(), Vec::new()))
    };
}

/// One printed marker in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneMarker {
    pub pattern: MarkerPattern,
    /// Edge length of the outer black square, metres.
    pub size_m: f64,
    /// Unity marker frame (DESIGN §1): origin at the centre, +X to the right
    /// edge, +Y to the top edge, +Z into the printed face.
    pub world_from_marker: Pose,
    /// Width of the white quiet zone around the black square, in cells. The
    /// standard printed layout (the official tag images) has exactly 1.
    pub quiet_zone_cells: f64,
    /// Width (cells) of a surround beyond the quiet zone, touching it: the
    /// headset's black plastic, a dark table edge, a coloured mount. 0 = none
    /// (the background or clutter touches the quiet zone directly).
    pub surround_cells: f64,
    /// Reflectance of the surround (0 = black).
    pub surround_level: f64,
}

impl SceneMarker {
    /// A marker with the default quiet zone of one cell.
    pub fn new(pattern: MarkerPattern, size_m: f64, world_from_marker: Pose) -> Self {
        SceneMarker {
            pattern,
            size_m,
            world_from_marker,
            quiet_zone_cells: 1.0,
            surround_cells: 0.0,
            surround_level: 0.05,
        }
    }
}

/// Maps reflectance r (0 = black ink, 1 = white paper) to a grey level:
/// `gain · (black_level + r · (white_level − black_level))`, before noise and clipping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    pub gain: f64,
    pub black_level: f64,
    pub white_level: f64,
}

impl Default for Exposure {
    fn default() -> Self {
        Exposure {
            gain: 1.0,
            black_level: 20.0,
            white_level: 230.0,
        }
    }
}

impl Exposure {
    /// The grey level (before noise and quantisation) of reflectance `r`.
    pub fn grey(&self, r: f64) -> f64 {
        self.gain * (self.black_level + r * (self.white_level - self.black_level))
    }
}

/// Random image-space shapes behind the markers (rectangles, lines,
/// gradients, text-like blobs), drawn from the scene's seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clutter {
    /// Number of shapes; 0 = plain background.
    pub count: usize,
    /// Largest shape extent, pixels.
    pub max_size_px: f64,
}

impl Default for Clutter {
    fn default() -> Self {
        Clutter {
            count: 0,
            max_size_px: 200.0,
        }
    }
}

/// An image-space polygon (pixel coordinates, OpenCV convention) drawn over
/// everything, for partial occlusion; `level` is its reflectance.
#[derive(Debug, Clone, PartialEq)]
pub struct Occluder {
    pub polygon: Vec<Vector2<f64>>,
    pub level: f64,
}

/// A camera looking at markers. Render with [`Scene::render`].
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// OpenCV pinhole + distortion model and image size.
    pub intrinsics: CameraIntrinsics,
    /// Unity convention: the camera looks along its +Z, +Y up, +X right.
    pub world_from_camera: Pose,
    pub markers: Vec<SceneMarker>,
    /// Background reflectance where no marker is seen.
    pub background: f64,
    pub clutter: Clutter,
    pub occluders: Vec<Occluder>,
    /// Gaussian blur σ in pixels (0 = none), applied before noise.
    pub blur_sigma_px: f64,
    /// Gaussian sensor noise σ in grey levels (0 = none).
    pub noise_sigma: f64,
    pub exposure: Exposure,
    /// Uneven light over the image (gradient, glare); none by default.
    pub lighting: Lighting,
    pub seed: u64,
}

/// Light that is not uniform: a linear gradient of the illumination across
/// the image and a glare spot (specular reflection off the print), applied
/// to reflectance before exposure, blur and noise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lighting {
    /// Illumination falls linearly from 1 at one image edge to
    /// `1 − gradient` at the opposite one (0 = even light).
    pub gradient: f64,
    /// Direction of the fall, radians (0 = towards +u, the right edge).
    pub gradient_angle: f64,
    /// A glare spot: centre (px), Gaussian radius σ (px) and added reflectance at its peak.
    pub glare: Option<(Vector2<f64>, f64, f64)>,
}

impl Scene {
    /// An empty scene: camera at the world origin, grey background, no blur or noise.
    pub fn new(intrinsics: CameraIntrinsics) -> Self {
        Scene {
            intrinsics,
            world_from_camera: Pose::IDENTITY,
            markers: Vec::new(),
            background: 0.5,
            clutter: Clutter::default(),
            occluders: Vec::new(),
            blur_sigma_px: 0.0,
            noise_sigma: 0.0,
            exposure: Exposure::default(),
            lighting: Lighting::default(),
            seed: 0,
        }
    }

    /// An empty scene with D435i-like colour intrinsics ([`CameraIntrinsics::d435i_like`]).
    pub fn d435i_like(width: u32, height: u32) -> Self {
        Scene::new(CameraIntrinsics::d435i_like(width, height))
    }

    /// Checks every number; the message names what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        self.intrinsics.validate()?;
        if !self.world_from_camera.is_finite() {
            return Err("world_from_camera contains NaN or infinity".into());
        }
        for (i, m) in self.markers.iter().enumerate() {
            m.pattern
                .validate()
                .map_err(|e| format!("marker {i}: {e}"))?;
            if !(m.size_m.is_finite() && m.size_m > 0.0) {
                return Err(format!(
                    "marker {i}: size_m = {} must be positive",
                    m.size_m
                ));
            }
            if !(m.quiet_zone_cells.is_finite() && m.quiet_zone_cells >= 0.0) {
                return Err(format!(
                    "marker {i}: quiet_zone_cells = {} must be >= 0",
                    m.quiet_zone_cells
                ));
            }
            if !(m.surround_cells.is_finite()
                && m.surround_cells >= 0.0
                && m.surround_level.is_finite())
            {
                return Err(format!(
                    "marker {i}: surround_cells = {} must be >= 0 and surround_level = {} finite",
                    m.surround_cells, m.surround_level
                ));
            }
            if !m.world_from_marker.is_finite() {
                return Err(format!(
                    "marker {i}: world_from_marker contains NaN or infinity"
                ));
            }
        }
        for (name, v) in [
            ("background", self.background),
            ("blur_sigma_px", self.blur_sigma_px),
            ("noise_sigma", self.noise_sigma),
            ("exposure.gain", self.exposure.gain),
            ("exposure.black_level", self.exposure.black_level),
            ("exposure.white_level", self.exposure.white_level),
            ("clutter.max_size_px", self.clutter.max_size_px),
        ] {
            if !v.is_finite() {
                return Err(format!("scene {name} = {v} must be finite"));
            }
        }
        if self.blur_sigma_px < 0.0 || self.noise_sigma < 0.0 {
            return Err("blur and noise sigmas must be >= 0".into());
        }
        for (i, o) in self.occluders.iter().enumerate() {
            if o.polygon.len() < 3 {
                return Err(format!("occluder {i} has fewer than 3 vertices"));
            }
            if !o.level.is_finite()
                || o.polygon
                    .iter()
                    .any(|p| !(p.x.is_finite() && p.y.is_finite()))
            {
                return Err(format!("occluder {i} contains NaN or infinity"));
            }
        }
        Ok(())
    }

    /// `camera_from_marker` of marker `i`, Unity convention
    /// (`world_from_camera⁻¹ · world_from_marker`). Panics if `i` is out of range.
    pub fn camera_from_marker(&self, i: usize) -> Pose {
        self.world_from_camera.inverse() * self.markers[i].world_from_marker
    }

    /// The analytic pixel positions of marker `i`'s outer corners in OpenCV
    /// order (top-left, top-right, bottom-right, bottom-left as seen printed),
    /// or `None` if the index is out of range or a corner is behind the camera.
    pub fn marker_corners_px(&self, i: usize) -> Option<[Vector2<f64>; 4]> {
        let m = self.markers.get(i)?;
        corners_px(&self.intrinsics, &self.camera_from_marker(i), m)
    }

    /// Renders the scene into a new image.
    pub fn render(&self) -> GrayImage {
        let mut img = GrayImage::new(self.intrinsics.width, self.intrinsics.height);
        self.render_into(&mut img);
        img
    }

    /// Renders into `out`, reusing its pixel buffer (resized to the camera size).
    /// Invalid scene parts (see [`Scene::validate`]) are skipped, never a panic.
    pub fn render_into(&self, out: &mut GrayImage) {
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        out.width = self.intrinsics.width;
        out.height = self.intrinsics.height;
        out.pixels.resize(w * h, 0);
        SCRATCH.with(|cell| {
            let mut bufs = cell.borrow_mut();
            let (levels, tmp) = &mut *bufs;
            self.levels_into(levels, tmp);
            let noise = (self.noise_sigma.is_finite() && self.noise_sigma > 0.0)
                .then(|| Normal::new(0.0f32, self.noise_sigma as f32).ok())
                .flatten();
            let mut rng = StdRng::seed_from_u64(self.seed ^ 0x6e6f_6973_6521_0001);
            for (o, v) in out.pixels.iter_mut().zip(levels.iter()) {
                let n = noise.map_or(0.0, |d| d.sample(&mut rng));
                // The float→int cast saturates (and maps NaN to 0): round-half-up and clamp.
                *o = (v + n + 0.5) as u8;
            }
        });
    }

    /// The grey levels before noise and 8-bit quantisation (row-major,
    /// `width × height`), for checks that must not be limited by 8 bits.
    pub fn render_levels(&self) -> Vec<f32> {
        let mut levels = Vec::new();
        self.levels_into(&mut levels, &mut Vec::new());
        levels
    }

    fn levels_into(&self, buf: &mut Vec<f32>, tmp: &mut Vec<f32>) {
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        buf.clear();
        if self.intrinsics.validate().is_err() || !self.world_from_camera.is_finite() {
            buf.resize(w * h, 0.0);
            return;
        }
        buf.resize(w * h, 0.0);
        let mut scratch = Scratch::default();
        let boxes = self.paint(buf, &View::full(w, h), &self.intrinsics, &mut scratch);
        if self.blur_sigma_px.is_finite() {
            gaussian_blur(buf, tmp, w, h, self.blur_sigma_px);
            self.blur_before_integration(buf, &boxes, &mut scratch);
        }
    }

    /// Everything before the blur into `buf`, the `view`'s part of `cam`'s
    /// pixel grid (`cam` is the scene's camera or a finer copy, see
    /// `view`): background, clutter, markers, occluders, lighting, exposure.
    /// Returns the markers' pixel boxes in `cam`.
    pub(super) fn paint(
        &self,
        buf: &mut [f32],
        view: &View,
        cam: &CameraIntrinsics,
        scratch: &mut Scratch,
    ) -> Vec<PixelBox> {
        let bg = if self.background.is_finite() {
            self.background
        } else {
            0.5
        };
        buf.fill(bg as f32);
        self.draw_clutter(buf, view, scratch);
        let boxes = draw_markers(self, cam, view, buf, scratch);
        for o in &self.occluders {
            if o.level.is_finite() {
                let poly: Vec<P2> = o.polygon.iter().map(|p| (p.x, p.y)).collect();
                fill_in_view(buf, view, &poly, Paint::Solid(o.level), scratch);
            }
        }
        self.apply_lighting(buf, view);
        // Exposure is linear, so it commutes with the blur; clipping comes last.
        let e = &self.exposure;
        let (g0, g1) = (e.grey(BLACK) as f32, e.grey(WHITE) as f32);
        if g0.is_finite() && g1.is_finite() {
            buf.iter_mut().for_each(|v| *v = g0 + *v * (g1 - g0));
        }
        boxes
    }

    /// Lighting over `buf` (the `view`'s pixels), in the camera's pixel coordinates.
    fn apply_lighting(&self, buf: &mut [f32], view: &View) {
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        let l = &self.lighting;
        let gradient = if l.gradient.is_finite() {
            l.gradient.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let glare = l.glare.filter(|(c, r, a)| {
            c.x.is_finite() && c.y.is_finite() && *r > 0.0 && r.is_finite() && a.is_finite()
        });
        if gradient == 0.0 && glare.is_none() {
            return;
        }
        let (dx, dy) = (l.gradient_angle.cos(), l.gradient_angle.sin());
        // Projection of the image corners on the direction: the fall spans it.
        let proj: Vec<f64> = [
            (0.0, 0.0),
            (w as f64, 0.0),
            (0.0, h as f64),
            (w as f64, h as f64),
        ]
        .iter()
        .map(|&(x, y)| x * dx + y * dy)
        .collect();
        let lo = proj.iter().copied().fold(f64::MAX, f64::min);
        let span = (proj.iter().copied().fold(f64::MIN, f64::max) - lo).max(1.0);
        for j in 0..view.height {
            for i in 0..view.width {
                let (fx, fy) = view.camera_from_buffer(i, j);
                let idx = j * view.width + i;
                let mut v = buf[idx] as f64;
                v *= 1.0 - gradient * ((fx * dx + fy * dy - lo) / span);
                if let Some((c, r, a)) = glare {
                    let d2 = (fx - c.x).powi(2) + (fy - c.y).powi(2);
                    v += a * (-0.5 * d2 / (r * r)).exp();
                }
                buf[idx] = v as f32;
            }
        }
    }

    /// The clutter over `buf` (the `view`'s pixels); its shapes are drawn
    /// from the seed in the camera's pixel coordinates, whatever the view.
    fn draw_clutter(&self, buf: &mut [f32], view: &View, scratch: &mut Scratch) {
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        let mut rng = StdRng::seed_from_u64(self.seed ^ 0x636c_7574_7465_7200);
        // At least 8: the ranges below (4..max, 10..1.5·max) must not be empty.
        let max = self.clutter.max_size_px.max(8.0);
        for _ in 0..self.clutter.count {
            let c = (rng.gen_range(0.0..w as f64), rng.gen_range(0.0..h as f64));
            let angle: f64 = rng.gen_range(0.0..std::f64::consts::PI);
            let kind = rng.gen_range(0..4);
            let level = rng.gen_range(0.0..1.0);
            match kind {
                0 => {
                    let (a, b) = (rng.gen_range(4.0..max), rng.gen_range(4.0..max));
                    let poly = rotated_rect(c, a, b, angle);
                    fill_in_view(buf, view, &poly, Paint::Solid(level), scratch);
                }
                1 => {
                    let len = rng.gen_range(10.0..max * 1.5);
                    let width = rng.gen_range(1.0..4.0);
                    let poly = rotated_rect(c, len, width, angle);
                    fill_in_view(buf, view, &poly, Paint::Solid(level), scratch);
                }
                2 => {
                    let (a, b) = (rng.gen_range(10.0..max), rng.gen_range(10.0..max));
                    let poly = rotated_rect(c, a, b, angle);
                    let dir = (angle.cos(), angle.sin());
                    let paint = Paint::Linear {
                        origin: (c.0 - dir.0 * a / 2.0, c.1 - dir.1 * a / 2.0),
                        dir,
                        len: a,
                        l0: level,
                        l1: rng.gen_range(0.0..1.0),
                    };
                    fill_in_view(buf, view, &poly, paint, scratch);
                }
                _ => {
                    // Text-like: lines of small dark glyph blocks with gaps.
                    let glyph_h = rng.gen_range(5.0..14.0);
                    let lines = rng.gen_range(1..4);
                    let ink = rng.gen_range(0.0..0.35);
                    for l in 0..lines {
                        let mut x = c.0;
                        let y = c.1 + l as f64 * glyph_h * 1.6;
                        for _ in 0..rng.gen_range(3..15) {
                            let gw = rng.gen_range(0.3..0.9) * glyph_h;
                            let gh = rng.gen_range(0.5..1.0) * glyph_h;
                            let poly = rotated_rect((x + gw / 2.0, y), gw, gh, 0.0);
                            fill_in_view(buf, view, &poly, Paint::Solid(ink), scratch);
                            x += gw + rng.gen_range(0.15..0.6) * glyph_h;
                        }
                    }
                }
            }
        }
    }
}

/// [`fill_polygon`] of a polygon and paint given in the camera's pixel
/// coordinates, into the `view`'s buffer.
fn fill_in_view(buf: &mut [f32], view: &View, poly: &[P2], paint: Paint, scratch: &mut Scratch) {
    let poly: Vec<P2> = poly.iter().map(|&p| view.buffer_from_camera(p)).collect();
    let paint = match paint {
        Paint::Solid(l) => Paint::Solid(l),
        Paint::Linear {
            origin,
            dir,
            len,
            l0,
            l1,
        } => Paint::Linear {
            origin: view.buffer_from_camera(origin),
            dir,
            len: view.scale_length(len),
            l0,
            l1,
        },
    };
    fill_polygon(buf, view.width, view.height, &poly, paint, scratch);
}

fn rotated_rect(c: P2, a: f64, b: f64, angle: f64) -> Vec<P2> {
    let (ca, sa) = (angle.cos(), angle.sin());
    [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
        .iter()
        .map(|&(x, y)| {
            let (x, y) = (x * a, y * b);
            (c.0 + ca * x - sa * y, c.1 + sa * x + ca * y)
        })
        .collect()
}
