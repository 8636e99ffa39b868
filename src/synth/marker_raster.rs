//! Printed markers rasterised exactly.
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

use super::raster::{apply_h, area, clip_rect, is_convex_quad, square_to_quad, Scratch, P2};
use super::render::{Scene, SceneMarker, BLACK, WHITE};
use super::view::View;
use crate::geometry::{cv_to_unity_vector, unity_to_cv_vector, CameraIntrinsics, Pose};
use crate::vision::MarkerPattern;
use nalgebra::{Matrix3, Vector2, Vector3};

/// A marker's pixel box (inclusive) in the camera it was drawn with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct PixelBox {
    pub u0: usize,
    pub u1: usize,
    pub v0: usize,
    pub v1: usize,
}

thread_local! {
    /// Undistorted rays of pixel corners for the last distorted cameras
    /// (the frame's and its finer copy), filled lazily.
    static RAYS: std::cell::RefCell<Vec<RayGrid>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Largest corner grid cached (1080p needs 2.1 M corners, 33 MB; 720p at
/// twice the resolution 3.7 M).
const MAX_CACHED_CORNERS: usize = 4_200_000;

/// Grids kept per thread: a frame draws with its camera and a finer one.
const CACHED_GRIDS: usize = 2;

/// Cache of `unproject_cv` at pixel corners (u − ½, v − ½): undistortion is
/// iterative and dominates the cost of large markers seen through a lens.
struct RayGrid {
    camera: CameraIntrinsics,
    stride: usize,
    /// Normalised (x, y) of each corner; NaN until computed.
    rays: Vec<(f64, f64)>,
}

impl RayGrid {
    /// The cache for `cam`, new (replacing the least recently used) when not
    /// kept; `None` when the camera has no distortion (unprojection is then
    /// trivial) or is too large to cache.
    fn for_camera<'g>(
        slots: &'g mut Vec<RayGrid>,
        cam: &CameraIntrinsics,
    ) -> Option<&'g mut RayGrid> {
        let stride = cam.width as usize + 1;
        let n = stride.checked_mul(cam.height as usize + 1)?;
        if !cam.has_distortion() || n > MAX_CACHED_CORNERS {
            return None;
        }
        // Most recently used last.
        match slots.iter().position(|g| g.camera == *cam) {
            Some(i) => {
                let g = slots.remove(i);
                slots.push(g);
            }
            None => {
                if slots.len() >= CACHED_GRIDS {
                    slots.remove(0);
                }
                slots.push(RayGrid {
                    camera: *cam,
                    stride,
                    rays: vec![(f64::NAN, f64::NAN); n],
                });
            }
        }
        slots.last_mut()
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

/// Draws the scene's markers over `buf`, the `view`'s part of `cam`'s pixel
/// grid (`cam` is the scene's camera or a finer copy of it, see
/// [`super::view`]). Returns each drawn marker's pixel box in `cam`.
pub(super) fn draw_markers(
    scene: &Scene,
    cam: &CameraIntrinsics,
    view: &View,
    buf: &mut [f32],
    scratch: &mut Scratch,
) -> Vec<PixelBox> {
    let w = view.width;
    let preps: Vec<Prep> = RAYS.with(|cell| {
        let mut rays = cell.borrow_mut();
        let mut grid = RayGrid::for_camera(&mut rays, cam);
        scene
            .markers
            .iter()
            .enumerate()
            .filter_map(|(i, m)| Prep::new(scene, cam, view, i, m, grid.as_deref_mut()))
            .collect()
    });
    let boxes = preps
        .iter()
        .map(|p| PixelBox {
            u0: p.u0,
            u1: p.u1,
            v0: p.v0,
            v1: p.v1,
        })
        .collect();
    if preps.is_empty() {
        return boxes;
    }
    let mut done = vec![false; if preps.len() > 1 { buf.len() } else { 0 }];
    let mut touched: Vec<usize> = Vec::with_capacity(preps.len());
    for (pi, p) in preps.iter().enumerate() {
        for v in p.v0..=p.v1 {
            for u in p.u0..=p.u1 {
                let idx = (v - view.y0) * w + (u - view.x0);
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
                                None => supersample(cam, &preps, u, v, base),
                            },
                        }
                    }
                    _ => match front_uniform(&preps, &touched, u, v) {
                        Some(r) => r,
                        None => supersample(cam, &preps, u, v, base),
                    },
                };
                buf[idx] = value as f32;
            }
        }
    }
    boxes
}

/// Mean of FALLBACK_SAMPLES² exact ray casts over the pixel; background
/// samples take the pixel's background value.
fn supersample(cam: &CameraIntrinsics, preps: &[Prep], u: usize, v: usize, base: f64) -> f64 {
    let n = FALLBACK_SAMPLES;
    let mut acc = 0.0;
    for j in 0..n {
        for i in 0..n {
            let x = u as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
            let y = v as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
            let ray = cam.unproject_cv(&Vector2::new(x, y));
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
        cam: &CameraIntrinsics,
        view: &View,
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
        // Only the view's pixels are drawn.
        let (u0, u1, v0, v1) = (
            u0.max(view.x0 as f64),
            u1.min((view.x0 + view.width) as f64 - 1.0),
            v0.max(view.y0 as f64),
            v1.min((view.y0 + view.height) as f64 - 1.0),
        );
        if u0 > u1 || v0 > v1 {
            return None;
        }
        let tiny = !full
            && ((xmax - xmin) < 4.0 || (ymax - ymin) < 4.0 || {
                let c = corners_px(cam, &camera_from_marker, m);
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

/// The analytic pixel positions of a marker's outer corners in `cam`, OpenCV
/// order; `None` when one is behind the camera.
pub(super) fn corners_px(
    cam: &CameraIntrinsics,
    camera_from_marker: &Pose,
    m: &SceneMarker,
) -> Option<[Vector2<f64>; 4]> {
    let h = m.size_m / 2.0;
    let mut out = [Vector2::zeros(); 4];
    for (o, (x, y)) in out.iter_mut().zip([(-h, h), (h, h), (h, -h), (-h, -h)]) {
        let p = camera_from_marker.transform_point(&Vector3::new(x, y, 0.0));
        *o = cam.project_unity(&p)?;
    }
    Some(out)
}
