//! The scene and its exact renderer.
//!
//! Pixels near a marker are classified by the marker-plane hit of their four
//! corners. A pixel whose corners fall in one cell lies wholly in that cell (a
//! cell is convex and, without distortion, so is the pixel's footprint). Any
//! other pixel gets its exact area coverage: the pixel→marker-plane map is a
//! homography (exactly so without distortion, to ~1e-7 px with it), fitted to
//! the four corners; the footprint is clipped against the cells in marker
//! space and mapped back to the pixel, where its area is measured. Rare
//! pixels (two markers, a horizon) fall back to supersampling. Tiny markers
//! (cells under 2 px) skip the one-cell shortcut: every pixel gets its coverage.

use super::raster::{
    apply_h, area, clip_rect, fill_polygon, gaussian_blur, is_convex_quad, square_to_quad, Paint,
    Scratch, P2,
};
use crate::camera::GrayImage;
use crate::geometry::{cv_to_unity_vector, unity_to_cv_vector, CameraIntrinsics, Pose};
use crate::vision::MarkerPattern;
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// Reflectance of black ink and white paper; exposure maps them to grey levels.
const BLACK: f64 = 0.0;
const WHITE: f64 = 1.0;
thread_local! {
    /// Per-thread working buffers (levels, blur scratch), reused across frames.
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> = const {
        std::cell::RefCell::new((Vec::new(), Vec::new()))
    };
}

thread_local! {
    /// Undistorted rays of pixel corners for the last distorted camera, filled lazily.
    static RAYS: std::cell::RefCell<Option<RayGrid>> = const { std::cell::RefCell::new(None) };
}

/// Largest corner grid cached (1080p needs 2.1 M corners, 33 MB).
const MAX_CACHED_CORNERS: usize = 4_200_000;

/// Cache of `unproject_cv` at pixel corners (u − ½, v − ½): undistortion is
/// iterative and dominates the cost of large markers seen through a lens.
struct RayGrid {
    camera: CameraIntrinsics,
    stride: usize,
    /// Normalised (x, y) of each corner; NaN until computed.
    rays: Vec<(f64, f64)>,
}

impl RayGrid {
    /// The cache for `cam`, reset when the camera changed; `None` when the camera
    /// has no distortion (unprojection is then trivial) or is too large to cache.
    fn for_camera<'g>(
        slot: &'g mut Option<RayGrid>,
        cam: &CameraIntrinsics,
    ) -> Option<&'g mut RayGrid> {
        let stride = cam.width as usize + 1;
        let n = stride.checked_mul(cam.height as usize + 1)?;
        if !cam.has_distortion() || n > MAX_CACHED_CORNERS {
            return None;
        }
        if slot.as_ref().is_none_or(|g| g.camera != *cam) {
            *slot = Some(RayGrid {
                camera: *cam,
                stride,
                rays: vec![(f64::NAN, f64::NAN); n],
            });
        }
        slot.as_mut()
    }

    fn ray(&mut self, cam: &CameraIntrinsics, cu: usize, cv: usize) -> Vector3<f64> {
        let slot = &mut self.rays[cv * self.stride + cu];
        if slot.0.is_nan() {
            let r = cam.unproject_cv(&Vector2::new(cu as f64 - 0.5, cv as f64 - 0.5));
            *slot = (r.x, r.y);
        }
        Vector3::new(slot.0, slot.1, 1.0)
    }
}

/// Sub-samples per axis in the supersampling fallback.
const FALLBACK_SAMPLES: usize = 16;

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
        self.marker_corners_px_of(&self.camera_from_marker(i), m)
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
        let bg = if self.background.is_finite() {
            self.background
        } else {
            0.5
        };
        buf.resize(w * h, bg as f32);
        let mut scratch = Scratch::default();
        self.draw_clutter(buf, &mut scratch);
        self.draw_markers(buf, &mut scratch);
        for o in &self.occluders {
            if o.level.is_finite() {
                let poly: Vec<P2> = o.polygon.iter().map(|p| (p.x, p.y)).collect();
                fill_polygon(buf, w, h, &poly, Paint::Solid(o.level), &mut scratch);
            }
        }
        self.apply_lighting(buf, w, h);
        // Exposure is linear, so it commutes with the blur; clipping comes last.
        let e = &self.exposure;
        let (g0, g1) = (e.grey(BLACK) as f32, e.grey(WHITE) as f32);
        if g0.is_finite() && g1.is_finite() {
            buf.iter_mut().for_each(|v| *v = g0 + *v * (g1 - g0));
        }
        if self.blur_sigma_px.is_finite() {
            gaussian_blur(buf, tmp, w, h, self.blur_sigma_px);
        }
    }

    fn apply_lighting(&self, buf: &mut [f32], w: usize, h: usize) {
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
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64, y as f64);
                let mut v = buf[y * w + x] as f64;
                v *= 1.0 - gradient * ((fx * dx + fy * dy - lo) / span);
                if let Some((c, r, a)) = glare {
                    let d2 = (fx - c.x).powi(2) + (fy - c.y).powi(2);
                    v += a * (-0.5 * d2 / (r * r)).exp();
                }
                buf[y * w + x] = v as f32;
            }
        }
    }

    fn draw_clutter(&self, buf: &mut [f32], scratch: &mut Scratch) {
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
                    fill_polygon(buf, w, h, &poly, Paint::Solid(level), scratch);
                }
                1 => {
                    let len = rng.gen_range(10.0..max * 1.5);
                    let width = rng.gen_range(1.0..4.0);
                    let poly = rotated_rect(c, len, width, angle);
                    fill_polygon(buf, w, h, &poly, Paint::Solid(level), scratch);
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
                    fill_polygon(buf, w, h, &poly, paint, scratch);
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
                            fill_polygon(buf, w, h, &poly, Paint::Solid(ink), scratch);
                            x += gw + rng.gen_range(0.15..0.6) * glyph_h;
                        }
                    }
                }
            }
        }
    }

    fn draw_markers(&self, buf: &mut [f32], scratch: &mut Scratch) {
        let w = self.intrinsics.width as usize;
        let preps: Vec<Prep> = RAYS.with(|cell| {
            let mut rays = cell.borrow_mut();
            let mut grid = RayGrid::for_camera(&mut rays, &self.intrinsics);
            self.markers
                .iter()
                .enumerate()
                .filter_map(|(i, m)| Prep::new(self, i, m, grid.as_deref_mut()))
                .collect()
        });
        if preps.is_empty() {
            return;
        }
        let mut done = vec![false; if preps.len() > 1 { buf.len() } else { 0 }];
        let mut touched: Vec<usize> = Vec::with_capacity(preps.len());
        for (pi, p) in preps.iter().enumerate() {
            for v in p.v0..=p.v1 {
                for u in p.u0..=p.u1 {
                    let idx = v * w + u;
                    if preps.len() > 1 {
                        if done[idx] {
                            continue;
                        }
                        done[idx] = true;
                    }
                    touched.clear();
                    if preps.len() == 1 {
                        if p.touches(u, v) {
                            touched.push(pi);
                        }
                    } else {
                        touched.extend((0..preps.len()).filter(|&k| preps[k].touches(u, v)));
                    }
                    let base = buf[idx] as f64;
                    let value = match touched.len() {
                        0 => continue,
                        1 => {
                            let q = &preps[touched[0]];
                            match q.uniform(u, v) {
                                Some(r) => r,
                                None => match q.coverage(u, v, scratch) {
                                    Some((region, quiet, black)) => {
                                        (1.0 - region) * base
                                            + (region - quiet) * q.surround_level
                                            + (quiet - black) * WHITE
                                            + black * BLACK
                                    }
                                    None => self.supersample(&preps, u, v, base),
                                },
                            }
                        }
                        _ => match front_uniform(&preps, &touched, u, v) {
                            Some(r) => r,
                            None => self.supersample(&preps, u, v, base),
                        },
                    };
                    buf[idx] = value as f32;
                }
            }
        }
    }

    /// Mean of FALLBACK_SAMPLES² exact ray casts over the pixel; background
    /// samples take the pixel's background value.
    fn supersample(&self, preps: &[Prep], u: usize, v: usize, base: f64) -> f64 {
        let n = FALLBACK_SAMPLES;
        let mut acc = 0.0;
        for j in 0..n {
            for i in 0..n {
                let x = u as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                let y = v as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                let ray = self.intrinsics.unproject_cv(&Vector2::new(x, y));
                let mut best: Option<(f64, f64)> = None;
                for p in preps {
                    let hit = p.hit(&ray);
                    if hit.depth.is_finite()
                        && p.in_region(hit.s, hit.t)
                        && best.is_none_or(|(d, _)| hit.depth < d)
                    {
                        best = Some((hit.depth, p.colour_at(hit.s, hit.t)));
                    }
                }
                acc += best.map_or(base, |(_, c)| c);
            }
        }
        acc / (n * n) as f64
    }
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

/// Where a pixel-corner ray meets a marker plane, in cell units: `s` from the
/// black square's left edge rightwards, `t` from its top edge downwards.
/// `depth` is the camera z of the hit, `INFINITY` when the ray misses.
#[derive(Debug, Clone, Copy)]
struct Hit {
    s: f64,
    t: f64,
    depth: f64,
}

const MISS: Hit = Hit {
    s: f64::NAN,
    t: f64::NAN,
    depth: f64::INFINITY,
};

/// Per-marker data for one render: its pixel box and the plane hits of the box's pixel corners.
struct Prep<'a> {
    pattern: &'a MarkerPattern,
    cells: f64,
    /// Quiet zone, cells.
    q: f64,
    /// Quiet zone plus surround, cells: the region's half-width beyond the grid.
    outer: f64,
    surround_level: f64,
    size: f64,
    marker_from_camera_r: Matrix3<f64>,
    camera_in_marker: Vector3<f64>,
    u0: usize,
    u1: usize,
    v0: usize,
    v1: usize,
    stride: usize,
    corners: Vec<Hit>,
    /// Pixels that may hold a corner of the marker's outer (quiet-zone) square.
    vertex_pixels: Vec<(usize, usize)>,
    /// Marker or cells too small for the one-cell shortcut (a thin cell could
    /// cross a pixel between its corners): every pixel in the box gets its coverage.
    tiny: bool,
}

impl<'a> Prep<'a> {
    fn new(
        scene: &Scene,
        index: usize,
        m: &'a SceneMarker,
        mut rays: Option<&mut RayGrid>,
    ) -> Option<Prep<'a>> {
        let valid = m.pattern.validate().is_ok()
            && m.size_m.is_finite()
            && m.size_m > 0.0
            && m.quiet_zone_cells.is_finite()
            && m.quiet_zone_cells >= 0.0
            && m.surround_cells.is_finite()
            && m.surround_cells >= 0.0
            && m.surround_level.is_finite()
            && m.world_from_marker.is_finite();
        if !valid {
            return None;
        }
        let cam = &scene.intrinsics;
        let camera_from_marker = scene.camera_from_marker(index);
        let marker_from_camera = camera_from_marker.inverse();
        let camera_in_marker = marker_from_camera.translation;
        // The face is seen from the marker's −Z side only (like a Unity Quad).
        if camera_in_marker.z.is_nan() || camera_in_marker.z >= 0.0 {
            return None;
        }
        let cells = m.pattern.cells as f64;
        let q = m.quiet_zone_cells;
        let outer_cells = q + m.surround_cells;
        let half = m.size_m / 2.0 * (1.0 + 2.0 * outer_cells / cells);
        let to_cam = |x: f64, y: f64| camera_from_marker.transform_point(&Vector3::new(x, y, 0.0));
        let outer = [(-half, half), (half, half), (half, -half), (-half, -half)];
        let depths: Vec<f64> = outer.iter().map(|&(x, y)| to_cam(x, y).z).collect();
        if depths.iter().all(|&z| z <= 0.0) {
            return None;
        }
        let (w, h) = (cam.width as f64, cam.height as f64);
        // Largest normalised radius inside the image: beyond it the distortion
        // polynomial may fold back, so projected bounds are not trusted.
        let r_max = [
            (0.0, 0.0),
            (w - 1.0, 0.0),
            (0.0, h - 1.0),
            (w - 1.0, h - 1.0),
        ]
        .iter()
        .map(|&(x, y)| {
            let r = cam.unproject_cv(&Vector2::new(x, y));
            (r.x * r.x + r.y * r.y).sqrt()
        })
        .fold(0.0, f64::max);
        let mut full = depths.iter().any(|&z| z <= 1e-9);
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        if !full {
            const STEPS: usize = 64;
            'edges: for e in 0..4 {
                let (a, b) = (outer[e], outer[(e + 1) % 4]);
                for k in 0..STEPS {
                    let f = k as f64 / STEPS as f64;
                    let p = to_cam(a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
                    let pc = unity_to_cv_vector(&p);
                    let r = (pc.x * pc.x + pc.y * pc.y).sqrt() / pc.z;
                    match cam.project_cv(&pc) {
                        Some(px) if r <= 1.5 * r_max + 1e-9 => {
                            xmin = xmin.min(px.x);
                            xmax = xmax.max(px.x);
                            ymin = ymin.min(px.y);
                            ymax = ymax.max(px.y);
                        }
                        _ => {
                            full = true;
                            break 'edges;
                        }
                    }
                }
            }
        }
        let (u0, u1, v0, v1) = if full {
            (0.0, w - 1.0, 0.0, h - 1.0)
        } else {
            // Curved (distorted) edges bulge between samples by far less than the margin.
            (
                (xmin - 2.0).floor().max(0.0),
                (xmax + 2.0).ceil().min(w - 1.0),
                (ymin - 2.0).floor().max(0.0),
                (ymax + 2.0).ceil().min(h - 1.0),
            )
        };
        if u0 > u1 || v0 > v1 {
            return None;
        }
        let tiny = !full
            && ((xmax - xmin) < 4.0 || (ymax - ymin) < 4.0 || {
                let c = scene.marker_corners_px_of(&camera_from_marker, m);
                c.is_none_or(|c| {
                    (0..4)
                        .map(|i| (c[(i + 1) % 4] - c[i]).norm())
                        .fold(f64::MAX, f64::min)
                        < 2.0 * cells
                })
            });
        let (u0, u1, v0, v1) = (u0 as usize, u1 as usize, v0 as usize, v1 as usize);
        let mut prep = Prep {
            pattern: &m.pattern,
            cells,
            q,
            outer: outer_cells,
            surround_level: m.surround_level,
            size: m.size_m,
            marker_from_camera_r: marker_from_camera.rotation_matrix(),
            camera_in_marker,
            u0,
            u1,
            v0,
            v1,
            stride: u1 - u0 + 2,
            corners: Vec::new(),
            vertex_pixels: Vec::new(),
            tiny,
        };
        let mut corners = Vec::with_capacity(prep.stride * (v1 - v0 + 2));
        for cv in v0..=v1 + 1 {
            for cu in u0..=u1 + 1 {
                let ray = match rays.as_deref_mut() {
                    Some(grid) => grid.ray(cam, cu, cv),
                    None => cam.unproject_cv(&Vector2::new(cu as f64 - 0.5, cv as f64 - 0.5)),
                };
                corners.push(prep.hit(&ray));
            }
        }
        prep.corners = corners;
        for &(x, y) in &outer {
            if let Some(px) = cam.project_unity(&to_cam(x, y)) {
                let (cu, cv) = (px.x.round(), px.y.round());
                for dv in -1..=1 {
                    for du in -1..=1 {
                        let (pu, pv) = (cu + du as f64, cv + dv as f64);
                        if pu >= u0 as f64 && pu <= u1 as f64 && pv >= v0 as f64 && pv <= v1 as f64
                        {
                            prep.vertex_pixels.push((pu as usize, pv as usize));
                        }
                    }
                }
            }
        }
        Some(prep)
    }

    /// Plane hit of an undistorted OpenCV ray (x, y, 1).
    #[inline]
    fn hit(&self, ray_cv: &Vector3<f64>) -> Hit {
        let d = self.marker_from_camera_r * cv_to_unity_vector(ray_cv);
        let o = &self.camera_in_marker;
        if d.z.is_nan() || d.z <= 0.0 {
            return MISS;
        }
        let lambda = -o.z / d.z;
        if !(lambda > 0.0 && lambda.is_finite()) {
            return MISS;
        }
        let (x, y) = (o.x + lambda * d.x, o.y + lambda * d.y);
        Hit {
            s: (x / self.size + 0.5) * self.cells,
            t: (0.5 - y / self.size) * self.cells,
            depth: lambda * ray_cv.z,
        }
    }

    #[inline]
    fn in_region(&self, s: f64, t: f64) -> bool {
        let (lo, hi) = (-self.outer, self.cells + self.outer);
        s >= lo && s <= hi && t >= lo && t <= hi
    }

    #[inline]
    fn in_quiet_square(&self, s: f64, t: f64) -> bool {
        let (lo, hi) = (-self.q, self.cells + self.q);
        s >= lo && s <= hi && t >= lo && t <= hi
    }

    #[inline]
    fn colour_at(&self, s: f64, t: f64) -> f64 {
        if !self.in_quiet_square(s, t) {
            return self.surround_level;
        }
        let (i, j) = (s.floor(), t.floor());
        if i >= 0.0 && j >= 0.0 && i < self.cells && j < self.cells {
            if self.pattern.is_white(i as usize, j as usize) {
                WHITE
            } else {
                BLACK
            }
        } else {
            WHITE
        }
    }

    #[inline]
    fn corner_hits(&self, u: usize, v: usize) -> [Hit; 4] {
        let i = (v - self.v0) * self.stride + (u - self.u0);
        [
            self.corners[i],
            self.corners[i + 1],
            self.corners[i + 1 + self.stride],
            self.corners[i + self.stride],
        ]
    }

    fn contains(&self, u: usize, v: usize) -> bool {
        u >= self.u0 && u <= self.u1 && v >= self.v0 && v <= self.v1
    }

    /// Whether any part of the marker region may fall in pixel (u, v).
    fn touches(&self, u: usize, v: usize) -> bool {
        if !self.contains(u, v) {
            return false;
        }
        self.tiny
            || self
                .corner_hits(u, v)
                .iter()
                .any(|c| c.depth.is_finite() && self.in_region(c.s, c.t))
            || self.vertex_pixels.contains(&(u, v))
    }

    /// The convex piece of the region a hit lies in: a cell (quiet-zone cells
    /// included), or `None` outside the region.
    fn key(&self, c: &Hit) -> Option<(i64, i64)> {
        if !(c.depth.is_finite() && self.in_region(c.s, c.t)) {
            return None;
        }
        if self.in_quiet_square(c.s, c.t) {
            return Some((c.s.floor() as i64, c.t.floor() as i64));
        }
        // The surround: one of eight rectangles around the quiet square
        // (each convex, so a pixel with all corners in one lies inside it).
        let band = |x: f64| {
            if x < -self.q {
                -1
            } else if x > self.cells + self.q {
                1
            } else {
                0
            }
        };
        Some((i64::MIN / 2 + band(c.s), i64::MIN / 2 + band(c.t)))
    }

    /// The reflectance when the whole pixel lies in one cell.
    fn uniform(&self, u: usize, v: usize) -> Option<f64> {
        if self.tiny {
            return None;
        }
        let c = self.corner_hits(u, v);
        let k = self.key(&c[0])?;
        c[1..]
            .iter()
            .all(|h| self.key(h) == Some(k))
            .then(|| self.colour_at(c[0].s, c[0].t))
    }

    /// Exact (region, quiet square, black) area fractions of pixel (u, v);
    /// `None` when the footprint is degenerate (horizon, edge-on plane).
    fn coverage(&self, u: usize, v: usize, scratch: &mut Scratch) -> Option<(f64, f64, f64)> {
        let c = self.corner_hits(u, v);
        if c.iter().any(|h| !h.depth.is_finite()) {
            return None;
        }
        let quad: [P2; 4] = [
            (c[0].s, c[0].t),
            (c[1].s, c[1].t),
            (c[2].s, c[2].t),
            (c[3].s, c[3].t),
        ];
        if !is_convex_quad(&quad) {
            return None;
        }
        let to_pixel = square_to_quad(&quad)?.try_inverse()?;
        let area_in = |x0: f64, x1: f64, y0: f64, y1: f64, s: &mut Scratch| {
            clip_rect(&quad, &mut s.a, &mut s.b, x0, x1, y0, y1);
            for p in s.a.iter_mut() {
                *p = apply_h(&to_pixel, *p);
            }
            area(&s.a)
        };
        let (lo, hi) = (-self.outer, self.cells + self.outer);
        let region = area_in(lo, hi, lo, hi, scratch).min(1.0);
        let quiet = if self.outer > self.q {
            let (lo, hi) = (-self.q, self.cells + self.q);
            area_in(lo, hi, lo, hi, scratch).min(region)
        } else {
            region
        };
        if !(region.is_finite() && quiet.is_finite()) {
            return None;
        }
        let smin = quad
            .iter()
            .map(|p| p.0)
            .fold(f64::MAX, f64::min)
            .floor()
            .max(0.0);
        let smax = quad
            .iter()
            .map(|p| p.0)
            .fold(f64::MIN, f64::max)
            .floor()
            .min(self.cells - 1.0);
        let tmin = quad
            .iter()
            .map(|p| p.1)
            .fold(f64::MAX, f64::min)
            .floor()
            .max(0.0);
        let tmax = quad
            .iter()
            .map(|p| p.1)
            .fold(f64::MIN, f64::max)
            .floor()
            .min(self.cells - 1.0);
        let mut black = 0.0;
        if smin <= smax && tmin <= tmax {
            for j in tmin as usize..=tmax as usize {
                // Runs of black cells in a row are clipped as one rectangle.
                let mut i = smin as usize;
                while i <= smax as usize {
                    if self.pattern.is_white(i, j) {
                        i += 1;
                        continue;
                    }
                    let start = i;
                    while i <= smax as usize && !self.pattern.is_white(i, j) {
                        i += 1;
                    }
                    black += area_in(start as f64, i as f64, j as f64, j as f64 + 1.0, scratch);
                }
            }
        }
        if !black.is_finite() {
            return None;
        }
        Some((region, quiet, black.min(quiet)))
    }
}

/// With several markers touching a pixel: the colour when one marker is
/// nearest at all four corners and the pixel lies in one of its cells
/// (inverse depth is affine over the pixel, so it stays nearest inside).
fn front_uniform(preps: &[Prep], touched: &[usize], u: usize, v: usize) -> Option<f64> {
    let mut front: Option<usize> = None;
    for corner in 0..4 {
        let mut best: Option<(usize, f64)> = None;
        for &k in touched {
            let h = preps[k].corner_hits(u, v)[corner];
            if h.depth.is_finite()
                && preps[k].in_region(h.s, h.t)
                && best.is_none_or(|(_, d)| h.depth < d)
            {
                best = Some((k, h.depth));
            }
        }
        let (k, _) = best?;
        if front.is_some_and(|f| f != k) {
            return None;
        }
        front = Some(k);
    }
    // Other markers behind must still be fully behind at every corner.
    let f = front?;
    for &k in touched {
        if k == f {
            continue;
        }
        for corner in 0..4 {
            let hf = preps[f].corner_hits(u, v)[corner];
            let hk = preps[k].corner_hits(u, v)[corner];
            if hk.depth.is_finite() && hk.depth <= hf.depth {
                return None;
            }
        }
    }
    preps[f].uniform(u, v)
}

impl Scene {
    fn marker_corners_px_of(
        &self,
        camera_from_marker: &Pose,
        m: &SceneMarker,
    ) -> Option<[Vector2<f64>; 4]> {
        let h = m.size_m / 2.0;
        let mut out = [Vector2::zeros(); 4];
        for (o, (x, y)) in out.iter_mut().zip([(-h, h), (h, h), (h, -h), (-h, -h)]) {
            let p = camera_from_marker.transform_point(&Vector3::new(x, y, 0.0));
            *o = self.intrinsics.project_unity(&p)?;
        }
        Some(out)
    }
}
