//! The optics' blur applied before the pixels' area integration, near markers.
//!
//! A camera blurs the light (its optics) and then integrates it over each
//! pixel's area: the pixel's response is the blur convolved with the pixel's
//! box, a smooth function. The renderer first integrates exactly (area
//! coverage) and then blurs the pixels: that response is the box convolved
//! with a *sampled* Gaussian, a staircase, and the difference depends on where
//! an edge falls within its pixel. An edge along the pixel rows or columns
//! keeps one sub-pixel phase along its whole length, so the difference does
//! not average out: measured on a 15 cm marker at 2 m, 1280×720, blur σ
//! 0.8 px, square to the pixel grid, the model fit's corners repeated a
//! 0.006 px error (`examples/template_accuracy.rs`), 0.001 px with the blur
//! applied on a grid 4× finer before integration (the renderer's former
//! order made most of what the error model's priors had been fitted to:
//! `calibration::uncertainty`).
//!
//! So around each marker the frame is drawn again on a grid `k` times finer
//! (a [`View`] of the finer camera), blurred there with σ·k and averaged over
//! k × k blocks: the response is then the box convolved with a Gaussian
//! sampled every 1/k px; at the factor [`supersample_factor`] picks, the
//! repeated corner error above is down to the frames' noise floor. The rest
//! of the frame (clutter away from the markers) keeps the cheaper order.

use super::marker_raster::PixelBox;
use super::raster::{gaussian_blur, Scratch, P2};
use super::render::Scene;
use crate::geometry::CameraIntrinsics;

/// The part of a pixel grid a buffer holds: buffer pixel (i, j) is pixel
/// (x0 + i, y0 + j) of a grid `scale` times finer than the scene's camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct View {
    pub scale: usize,
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
}

impl View {
    /// The whole of the camera's own grid.
    pub fn full(width: usize, height: usize) -> View {
        View {
            scale: 1,
            x0: 0,
            y0: 0,
            width,
            height,
        }
    }

    /// A point in the camera's pixel coordinates, in the buffer's (OpenCV
    /// convention on both grids: pixel n covers [n − ½, n + ½]).
    pub fn buffer_from_camera(&self, p: P2) -> P2 {
        let k = self.scale as f64;
        (
            k * (p.0 + 0.5) - 0.5 - self.x0 as f64,
            k * (p.1 + 0.5) - 0.5 - self.y0 as f64,
        )
    }

    /// The centre of buffer pixel (i, j) in the camera's pixel coordinates.
    pub fn camera_from_buffer(&self, i: usize, j: usize) -> P2 {
        let k = self.scale as f64;
        (
            ((self.x0 + i) as f64 + 0.5) / k - 0.5,
            ((self.y0 + j) as f64 + 0.5) / k - 0.5,
        )
    }

    /// A length in the camera's pixels, in the buffer's.
    pub fn scale_length(&self, l: f64) -> f64 {
        l * self.scale as f64
    }
}

/// The camera `k` times finer: same field of view, k × k pixels for each.
pub(super) fn finer_camera(cam: &CameraIntrinsics, k: usize) -> CameraIntrinsics {
    let kf = k as f64;
    CameraIntrinsics {
        width: cam.width * k as u32,
        height: cam.height * k as u32,
        fx: cam.fx * kf,
        fy: cam.fy * kf,
        cx: (cam.cx + 0.5) * kf - 0.5,
        cy: (cam.cy + 0.5) * kf - 0.5,
        distortion: cam.distortion,
    }
}

/// Samples per σ of the blur on the finer grid. The worst pixel of an edge
/// along the grid against the camera's smooth response (tests/
/// synth_renderer.rs), % of the contrast, at σ 0.5 / 0.8 / 1.3 px: 8.9 / 2.8 /
/// 1.2 without a finer grid, 0.37 / 0.26 / 0.28 at this density (σ 0.8 px:
/// 3× finer). The corner error a view repeats (the model fit, 15 cm marker
/// square to the grid at 2 m, 720p, σ 0.8 px, `examples/template_accuracy.rs`):
/// 0.0057 px without, 0.0012 at 1.6 samples per σ, 0.0009 at 2.4 (the frames'
/// noise floor).
const SAMPLES_PER_SIGMA: f64 = 2.4;

/// Largest factor: 16 fine pixels a pixel.
const MAX_FACTOR: usize = 4;

/// How much finer the grid near markers is drawn for blur `sigma_px`: 1 (no
/// finer grid) without blur or where the pixel grid already samples the blur
/// finely enough.
pub(super) fn supersample_factor(sigma_px: f64) -> usize {
    if !(sigma_px > 1e-3) {
        return 1;
    }
    ((SAMPLES_PER_SIGMA / sigma_px).ceil() as usize).clamp(1, MAX_FACTOR)
}

/// Windows (pixel boxes of the camera's grid) to draw finer: each marker's box
/// grown by `2·reach` (`reach` for the pixels the marker's blur touches, and
/// again for the blur those pixels see), clipped to the image, overlapping
/// ones merged.
fn windows(boxes: &[PixelBox], reach: usize, width: usize, height: usize) -> Vec<PixelBox> {
    let grow = 2 * reach;
    let mut out: Vec<PixelBox> = boxes
        .iter()
        .map(|b| PixelBox {
            u0: b.u0.saturating_sub(grow),
            u1: (b.u1 + grow).min(width - 1),
            v0: b.v0.saturating_sub(grow),
            v1: (b.v1 + grow).min(height - 1),
        })
        .collect();
    // Merge until no two overlap (a handful of markers: quadratic is fine).
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for i in 0..out.len() {
            for j in i + 1..out.len() {
                let (a, b) = (out[i], out[j]);
                if a.u0 <= b.u1 && b.u0 <= a.u1 && a.v0 <= b.v1 && b.v0 <= a.v1 {
                    out[i] = PixelBox {
                        u0: a.u0.min(b.u0),
                        u1: a.u1.max(b.u1),
                        v0: a.v0.min(b.v0),
                        v1: a.v1.max(b.v1),
                    };
                    out.swap_remove(j);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    out
}

impl Scene {
    /// Replaces the pixels around each marker (`boxes`, in the scene's
    /// camera) of the blurred frame `buf` with the same scene blurred before
    /// integration (module docs). `buf` holds the whole frame.
    pub(super) fn blur_before_integration(
        &self,
        buf: &mut [f32],
        boxes: &[PixelBox],
        scratch: &mut Scratch,
    ) {
        let sigma = self.blur_sigma_px;
        let k = supersample_factor(sigma);
        if k == 1 || boxes.is_empty() {
            return;
        }
        let (w, h) = (
            self.intrinsics.width as usize,
            self.intrinsics.height as usize,
        );
        // The blur kernel's radius (gaussian_blur: ⌈4σ⌉), plus a pixel.
        let reach = (4.0 * sigma).ceil() as usize + 1;
        let fine_cam = finer_camera(&self.intrinsics, k);
        let (mut fine, mut tmp) = (Vec::new(), Vec::new());
        for win in windows(boxes, reach, w, h) {
            let (ww, wh) = (win.u1 - win.u0 + 1, win.v1 - win.v0 + 1);
            let view = View {
                scale: k,
                x0: win.u0 * k,
                y0: win.v0 * k,
                width: ww * k,
                height: wh * k,
            };
            fine.clear();
            fine.resize(view.width * view.height, 0.0);
            self.paint(&mut fine, &view, &fine_cam, scratch);
            gaussian_blur(
                &mut fine,
                &mut tmp,
                view.width,
                view.height,
                sigma * k as f64,
            );
            // The window's outer `reach` saw its blur cut off, except along
            // the image's own border (where both orders replicate the edge).
            let lo = |a: usize| if a == 0 { 0 } else { reach };
            let (i0, j0) = (lo(win.u0), lo(win.v0));
            let i1 = if win.u1 == w - 1 { ww } else { ww - reach };
            let j1 = if win.v1 == h - 1 { wh } else { wh - reach };
            let norm = 1.0 / (k * k) as f64;
            for j in j0..j1.max(j0) {
                for i in i0..i1.max(i0) {
                    let mut acc = 0.0f64;
                    for sj in 0..k {
                        let row = (j * k + sj) * view.width + i * k;
                        acc += fine[row..row + k].iter().map(|&v| v as f64).sum::<f64>();
                    }
                    buf[(win.v0 + j) * w + win.u0 + i] = (acc * norm) as f32;
                }
            }
        }
    }
}

/// What a camera records across a straight edge along the pixel columns: the
/// dark fraction of the pixel centred at `pixel_x` (px) for a dark half-plane
/// right of `edge_x`, blurred by a Gaussian of `sigma_px` and then integrated
/// over the pixel's box — σ·[Ψ((x + ½ − e)/σ) − Ψ((x − ½ − e)/σ)] with
/// Ψ(u) = u·Φ(u) + φ(u), the integral of Φ. The reference the renderer's
/// order (blur, then integration) is checked against, on the model fit's Φ.
/// `sigma_px` must be positive (σ → 0 is the plain box: NaN at 0).
pub fn edge_pixel_dark_fraction(pixel_x: f64, edge_x: f64, sigma_px: f64) -> f64 {
    let psi = |u: f64| {
        let (cdf, pdf) = crate::vision::phi_cdf_pdf_direct(u);
        u * cdf + pdf
    };
    sigma_px * (psi((pixel_x + 0.5 - edge_x) / sigma_px) - psi((pixel_x - 0.5 - edge_x) / sigma_px))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_map_points_and_pixel_centres_both_ways() {
        let v = View {
            scale: 3,
            x0: 30,
            y0: 6,
            width: 12,
            height: 9,
        };
        // Camera pixel 10's left edge (9.5) is fine pixel 30's left edge (29.5).
        assert_eq!(v.buffer_from_camera((9.5, 1.5)), (-0.5, -0.5));
        // Fine pixel 31 (the middle one of camera pixel 10) is centred on 10.
        let (x, y) = v.camera_from_buffer(1, 1);
        assert!((x - 10.0).abs() < 1e-12 && (y - 2.0).abs() < 1e-12);
        let (bx, by) = v.buffer_from_camera((x, y));
        assert!((bx - 1.0).abs() < 1e-12 && (by - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_finer_camera_projects_a_point_k_times_further_from_the_pixel_grid_origin() {
        let cam = CameraIntrinsics::d435i_like(640, 480);
        let fine = finer_camera(&cam, 2);
        let p = nalgebra::Vector3::new(0.1, -0.05, 1.0);
        let (a, b) = (cam.project_cv(&p).unwrap(), fine.project_cv(&p).unwrap());
        // The same point: fine = 2·(coarse + ½) − ½.
        assert!((b.x - (2.0 * (a.x + 0.5) - 0.5)).abs() < 1e-9);
        assert!((b.y - (2.0 * (a.y + 0.5) - 0.5)).abs() < 1e-9);
    }

    #[test]
    fn the_factor_samples_the_blur_at_least_every_sigma_over_2_4() {
        assert_eq!(supersample_factor(0.0), 1);
        assert_eq!(supersample_factor(f64::NAN), 1);
        assert_eq!(supersample_factor(0.8), 3);
        assert_eq!(supersample_factor(0.5), 4);
        assert_eq!(supersample_factor(1.3), 2);
        assert_eq!(supersample_factor(2.4), 1);
        assert_eq!(supersample_factor(0.05), MAX_FACTOR);
    }

    #[test]
    fn overlapping_windows_merge_and_apart_ones_do_not() {
        let b = |u0, u1, v0, v1| PixelBox { u0, u1, v0, v1 };
        let w = windows(&[b(10, 20, 10, 20), b(25, 40, 12, 18)], 2, 100, 100);
        assert_eq!(w, vec![b(6, 44, 6, 24)]);
        let w = windows(&[b(10, 20, 10, 20), b(60, 70, 60, 70)], 2, 100, 80);
        assert_eq!(w, vec![b(6, 24, 6, 24), b(56, 74, 56, 74)]);
        // Clipped to the image.
        let w = windows(&[b(0, 5, 95, 99)], 3, 100, 100);
        assert_eq!(w, vec![b(0, 11, 89, 99)]);
    }
}
