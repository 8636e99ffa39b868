//! The passes after OpenCV's search: the small-marker pass (the frame
//! upscaled 2×, AprilTag 3 over it), our decoder on the squares OpenCV left
//! undecoded, and AprilTag 3 in the regions of tracked markers OpenCV lost.

use super::tracking::{centre, longest_side};
use super::{
    is_known, to_frame, CornerRefinement, Detector, MarkerDetection, SMALL_MARKER_MIN_PERIMETER_PX,
    SMALL_MARKER_PASS_MAX_PIXELS,
};
use crate::camera::GrayImage;
use crate::vision::apriltag::Region;
use crate::vision::decode::decode_quad;
use crate::vision::VisionError;
use nalgebra::Vector2;
use opencv::prelude::*;

impl Detector {
    /// A second search of the frame upscaled 2× (bilinear), for markers
    /// too small or too blurred for OpenCV's contours at the frame's own
    /// size (its contour and polygon limits are in whole pixels): 15–30 px
    /// tags, 2–4 px cells. Smallest perimeter [`SMALL_MARKER_MIN_PERIMETER_PX`].
    pub(super) fn run_small_marker_pass(
        &mut self,
        mat: &impl opencv::core::ToInputArray,
        image: &GrayImage,
    ) -> Result<(), VisionError> {
        opencv::imgproc::resize(
            mat,
            &mut self.upscaled,
            opencv::core::Size::new(0, 0),
            2.0,
            2.0,
            opencv::imgproc::INTER_LINEAR,
        )
        .map_err(|e| VisionError::opencv("imgproc::resize", e))?;
        let saved = (
            self.cv_params.min_marker_perimeter_rate(),
            self.cv_params.adaptive_thresh_win_size_min(),
            self.cv_params.adaptive_thresh_win_size_max(),
            self.cv_params.adaptive_thresh_win_size_step(),
        );
        let side = 2.0 * f64::from(image.width.max(image.height));
        self.cv_params
            .set_min_marker_perimeter_rate(2.0 * SMALL_MARKER_MIN_PERIMETER_PX / side);
        // OpenCV's own windows: tuning them (3–33 px, constants 4–7,
        // polygon rates 3–5 %) moved recall by a marker or two in 120, noise.
        self.cv_params.set_adaptive_thresh_win_size_min(3);
        self.cv_params.set_adaptive_thresh_win_size_max(23);
        self.cv_params.set_adaptive_thresh_win_size_step(10);
        let upscaled = std::mem::take(&mut self.upscaled);
        let searched = self.run_opencv(&upscaled);
        self.upscaled = upscaled;
        self.cv_params.set_min_marker_perimeter_rate(saved.0);
        self.cv_params.set_adaptive_thresh_win_size_min(saved.1);
        self.cv_params.set_adaptive_thresh_win_size_max(saved.2);
        self.cv_params.set_adaptive_thresh_win_size_step(saved.3);
        searched?;
        self.collect_candidates(0, 0, 2.0);
        self.decode_rejected(image, 0, 0, 2.0);
        Ok(())
    }

    /// Marks the tracks whose marker is still where it was as an undecoded
    /// square among OpenCV's rejected candidates of a region at `(x0, y0)`:
    /// centre within a quarter side, sides within 25 %.
    pub(super) fn note_undecoded_squares(&mut self, x0: i32, y0: i32) {
        let offset = Vector2::new(x0 as f64, y0 as f64);
        for quad in self.rejected.iter() {
            if quad.len() != 4 {
                continue;
            }
            let mut corners_px = [Vector2::zeros(); 4];
            for (c, p) in corners_px.iter_mut().zip(quad.iter()) {
                *c = Vector2::new(p.x as f64, p.y as f64) + offset;
            }
            let square = MarkerDetection {
                id: -1,
                corners_px,
                edge_refined: false,
                edge_sharpness: f64::NAN,
                model_refined: false,
            };
            let (c, side) = (centre(&square), longest_side(&square));
            // OpenCV's candidate filter may keep the outside of the quiet
            // zone instead of the black square: one cell larger each side.
            let outer = (self.dictionary.cells() + 2) as f64 / self.dictionary.cells() as f64;
            for t in self.tracks.iter_mut().filter(|t| t.missed == 0) {
                let last_side = longest_side(&t.last);
                if (c - centre(&t.last)).norm() <= 0.25 * last_side
                    && ((side - last_side).abs() <= 0.25 * last_side
                        || (side - outer * last_side).abs() <= 0.25 * last_side)
                {
                    t.square_seen = true;
                }
            }
        }
    }

    /// Our decoder on OpenCV's undecoded squares (offset by the region's
    /// origin) that are not already a candidate.
    pub(super) fn decode_rejected(&mut self, image: &GrayImage, x0: i32, y0: i32, scale: f64) {
        for quad in self.rejected.iter() {
            if quad.len() != 4 {
                continue;
            }
            let q: [Vector2<f64>; 4] =
                std::array::from_fn(|k| to_frame(&quad.get(k).unwrap_or_default(), x0, y0, scale));
            if is_known(&self.candidates, &q) {
                continue;
            }
            if let Some((id, corners)) = decode_quad(&self.codebook, image, &q) {
                self.candidates.push((id, corners));
                self.counts.decoded_by_us += 1;
            }
        }
    }

    /// AprilTag 3 on `region` (the whole frame if `None`): its tags that are
    /// not already in `found` with placed corners become candidates (one
    /// OpenCV proposed but whose sides could not be measured gets a second
    /// chance from AprilTag's quad).
    pub(super) fn run_apriltag(
        &mut self,
        image: &GrayImage,
        region: Option<Region>,
        found: &[MarkerDetection],
    ) {
        let Some(search) = self.apriltag.as_mut().filter(|_| self.apriltag_on) else {
            return;
        };
        search.detect(image, region, &mut self.apriltag_found);
        self.counts.apriltag_searches += 1;
        let placed =
            |d: &&MarkerDetection| d.edge_refined || self.refinement != CornerRefinement::Edge;
        for &(id, quad) in &self.apriltag_found {
            let c = quad.iter().sum::<Vector2<f64>>() / 4.0;
            let known = found
                .iter()
                .filter(placed)
                .any(|d| (centre(d) - c).norm() < 0.5 * longest_side(d));
            if !known {
                self.candidates.push((id, quad));
                self.counts.found_by_apriltag += 1;
            }
        }
    }

    /// Each region whose expected, tracked marker OpenCV did not find this
    /// frame is searched by AprilTag 3 before the marker counts as lost
    /// (which costs a whole-frame search), and after a whole-frame search
    /// that missed it: a blurred or small marker OpenCV proposes only now and
    /// then stays tracked. Also a marker missed in the frames before (still
    /// tracked, `MISSED_FRAMES_KEPT`): a hand passing over a blurred head
    /// marker hides it for a frame, and after it only this search or the
    /// small-marker pass, at most every half second, finds it again (issue
    /// 12's occluded hard session on the second renderer: 7 of 20 visible
    /// frames). Not a marker whose id is already placed this frame: after a
    /// jump its old track lingers as missed, and one id is one marker.
    pub(super) fn search_lost_regions_with_apriltag(
        &mut self,
        image: &GrayImage,
        out: &mut Vec<MarkerDetection>,
    ) {
        if self.apriltag.is_none() || !self.apriltag_on {
            return;
        }
        let start = self.candidates.len();
        for i in 0..self.rois.len() {
            let (r, _) = self.rois[i];
            let placed =
                |d: &MarkerDetection| d.edge_refined || self.refinement != CornerRefinement::Edge;
            let lost_here = self.tracks.iter().any(|t| {
                let c = centre(&t.last);
                self.expected_ids.contains(&t.last.id)
                    && !out.iter().any(|d| d.id == t.last.id && placed(d))
                    && c.x >= f64::from(r.x)
                    && c.y >= f64::from(r.y)
                    && c.x < f64::from(r.x + r.width)
                    && c.y < f64::from(r.y + r.height)
            });
            // Bounded like the whole-frame pass: a huge marker's region in a
            // huge frame would hold the worker (and a context's destroy) for seconds.
            let pixels = r.width as u64 * r.height as u64;
            if lost_here && pixels <= SMALL_MARKER_PASS_MAX_PIXELS {
                // Regions are clipped to the image: non-negative.
                let region = Region {
                    x: r.x as u32,
                    y: r.y as u32,
                    width: r.width as u32,
                    height: r.height as u32,
                };
                self.run_apriltag(image, Some(region), out);
            }
        }
        self.refine_candidates(image, out, start);
    }
}
