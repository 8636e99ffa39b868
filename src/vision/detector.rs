//! Marker detection: OpenCV ArUco finds and decodes the markers (our decoder
//! reads the squares it leaves undecoded, AprilTag 3's quads stand in where it
//! proposes none: [`super::apriltag`]), then the chosen corner refinement
//! places the corners.
//!
//! This file holds the detector and its main path (OpenCV's search, the
//! candidates, our refinement, the repeats); `types` what a detection is,
//! `tracking` the regions searched around the last frame's markers, and
//! `fallbacks` the passes after OpenCV's search (small-marker pass, our
//! decoder on undecoded squares, AprilTag 3 in lost regions).

use super::apriltag::AprilTagSearch;
use super::decode::{decode_quad, CodeBook};
use super::refine::{check_image, refine_corners_edge_with, RefineScratch};
use super::template::{refine_corners_template, TemplateScratch, WarmStart, TEMPLATE_MAX_CELL_PX};
use super::{marker_pattern, MarkerPattern};
use super::{Dictionary, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::Vector2;
use opencv::core::{Mat, Point2f, Rect, Vector};
use opencv::objdetect::{self, ArucoDetector, DetectorParameters};
use opencv::prelude::*;

mod fallbacks;
mod tracking;
mod types;

pub use tracking::REGION_WINDOW_PER_CELL;
use tracking::{centre, longest_side, region_window_px, Track, MISSED_FRAMES_KEPT};
pub use types::{CornerRefinement, MarkerDetection};

/// See [`Detector::with_refinement`]: keeps the black square and the quiet
/// zone's outside as separate candidates.
pub const MIN_MARKER_DISTANCE_RATE: f64 = 0.025;

/// How often a tracking detector searches the whole frame: at most
/// `DEFAULT_FULL_SEARCH_INTERVAL - 1` tracked frames between two full searches
/// (half a second at 30 fps). See [`Detector::set_tracking`].
pub const DEFAULT_FULL_SEARCH_INTERVAL: u32 = 15;

/// A marker's model fit starts from its last frame's when no corner of its
/// seed (the edge refinement's) moved further than this, px (a still
/// marker's seeds move by a few hundredths)…
const WARM_START_MAX_MOVE_PX: f64 = 0.1;
/// …and its cells are at least this large, px. Where the fit ends depends a
/// little on where it starts (it stops when its steps stop paying: its
/// Jacobian leaves out how the blur's extent changes with the mapping): warm
/// and cold fits of the 15 cm table marker at 1280×720 (8.4 px cells) end
/// within 0.0013 px of each other, of the 8 cm head marker (3.8 px) up to
/// 0.014 px apart, which warm starts would carry from frame to frame.
const WARM_START_MIN_CELL_PX: f64 = 6.0;
/// Markers whose last fit is kept for that.
const WARM_FITS: usize = 8;

/// A marker's last model fit (see [`WARM_START_MAX_MOVE_PX`]).
#[derive(Debug, Clone, Copy)]
struct WarmFit {
    id: i32,
    /// The seed it was fitted from.
    seed_px: [Vector2<f64>; 4],
    start: WarmStart,
}

/// A reusable detector: owns the OpenCV dictionary, parameters and output
/// buffers, so detecting a frame allocates little (nothing on the Rust heap
/// with [`Self::detect_into`] once the buffers have grown).
///
/// With tracking on ([`Self::set_tracking`]) it keeps the last frame's markers
/// and searches only regions of interest around them (see there).
pub struct Detector {
    dictionary: Dictionary,
    refinement: CornerRefinement,
    intrinsics: Option<CameraIntrinsics>,
    cv_detector: ArucoDetector,
    /// The parameters of the next OpenCV search; handed to `cv_detector`
    /// before each one (a plain struct copy), since region searches change them.
    cv_params: DetectorParameters,
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    rejected: Vector<Vector<Point2f>>,
    tracking: bool,
    /// Ids that must be tracked for a frame to be searched by regions only.
    expected_ids: Vec<i32>,
    /// Only markers with an expected id get the corner refinement.
    refine_only_expected: bool,
    full_search_interval: u32,
    /// Tracked frames since the last full search.
    tracked_since_full_search: u32,
    /// The markers of the last frame, and recently missed ones (only kept while tracking).
    tracks: Vec<Track>,
    next_tracks: Vec<Track>,
    /// Regions of interest, each with the smallest cell (px) of the markers in it.
    rois: Vec<(Rect, f64)>,
    /// OpenCV's unrefined quads of this frame, full-image coordinates.
    candidates: Vec<(i32, [Vector2<f64>; 4])>,
    scratch: RefineScratch,
    /// The model fit's buffers and the patterns it fits, by id (filled on
    /// first sight of an id).
    template_scratch: TemplateScratch,
    /// The last model fit of each marker, for the next frame's (a bounded
    /// list: [`WARM_FITS`]).
    warm_fits: Vec<WarmFit>,
    model_warm_start: bool,
    patterns: Vec<Option<MarkerPattern>>,
    model_refinement: bool,
    dilation_correction: bool,
    /// Our decoder for the squares OpenCV did not decode.
    codebook: CodeBook,
    small_marker_pass: SmallMarkerPass,
    frames_since_small_pass: u32,
    /// The frame upscaled for the small-marker pass (kept: no allocation per pass).
    upscaled: Mat,
    counts: SearchCounts,
    /// See [`Detector::set_region_windows_from_cells`].
    region_windows_from_cells: bool,
    /// AprilTag 3's search (AprilTag dictionaries only), see [`Detector::set_apriltag_search`].
    apriltag: Option<AprilTagSearch>,
    apriltag_on: bool,
    /// Its detections of the last search (kept: no allocation per search).
    apriltag_found: Vec<(i32, [Vector2<f64>; 4])>,
    /// See [`Detector::set_upscaled_search`].
    upscaled_on: bool,
}

/// How the frames a detector saw were searched (for benches and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SearchCounts {
    /// Frames searched whole: first frame, periodic, or a tracked marker lost.
    pub full_searches: u64,
    /// Of those, the ones forced by a tracked marker not found in its region.
    pub lost_track_searches: u64,
    /// Frames where only the regions around the last markers were searched.
    pub tracked_frames: u64,
    /// Markers OpenCV left undecoded that our decoder read (`vision::decode`).
    pub decoded_by_us: u64,
    /// Markers whose edge refinement failed at first and succeeded from the
    /// quad re-seated on the black square (OpenCV had the quiet zone's outside).
    pub reseated: u64,
    /// Markers whose sides could not be measured: returned with
    /// `edge_refined = false` (see [`MarkerDetection::edge_refined`]).
    pub not_refined: u64,
    /// Small markers whose corners the model fit placed
    /// ([`MarkerDetection::model_refined`]).
    pub model_refined: u64,
    /// Small markers the model fit was tried on and did not settle: they keep
    /// the edge refinement's corners.
    pub model_failed: u64,
    /// Of the model fits, those started from the marker's last frame's fit.
    pub model_warm_started: u64,
    /// Whole-frame searches followed by the small-marker pass ([`SmallMarkerPass`]).
    pub small_marker_passes: u64,
    /// Searches by AprilTag 3 (whole frames in the small-marker pass, and
    /// regions of tracked markers OpenCV missed, in tracked frames and after
    /// full searches): attempts, so a frame that fell back to a full search
    /// may count a region twice.
    pub apriltag_searches: u64,
    /// Quads only AprilTag 3 proposed (OpenCV and our decoder missed them),
    /// per search: counted again when a later search of the frame finds them.
    pub found_by_apriltag: u64,
}

/// When a whole-frame search is followed by a second one of the frame
/// upscaled 2×, which finds markers of 15–30 px and blurred cells that the
/// first misses (about 4× the cost of a search of the frame). Never on
/// frames above 1920×1200 pixels (`SMALL_MARKER_PASS_MAX_PIXELS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SmallMarkerPass {
    #[default]
    Off,
    /// After every whole-frame search (photos, `vrparity detect`).
    Always,
    /// After a whole-frame search that missed an expected id
    /// ([`Detector::set_expected_ids`]), at most once every full-search
    /// interval ([`Detector::set_full_search_interval`], counted in frames):
    /// a marker that is simply not in view costs one such pass every half
    /// second.
    WhenExpectedMissing,
}

/// The largest frame the small-marker pass runs on, pixels (1920×1200):
/// upscaled 2× it is 37 MB; beyond, tags are rarely 15–30 px anyway.
pub const SMALL_MARKER_PASS_MAX_PIXELS: u64 = 1920 * 1200;

/// The smallest marker perimeter the small-marker pass looks for, frame px
/// (a 10 px square; tags below 15 px are out of reach anyway).
pub const SMALL_MARKER_MIN_PERIMETER_PX: f64 = 40.0;

// Compile-time check: a detector may move to a worker thread.
const _: fn() = || {
    fn is_send<T: Send>() {}
    is_send::<Detector>();
};

impl Detector {
    /// A detector for `dictionary` with our edge refinement.
    pub fn new(dictionary: Dictionary) -> Result<Self, VisionError> {
        Self::with_refinement(dictionary, CornerRefinement::default())
    }

    pub fn with_refinement(
        dictionary: Dictionary,
        refinement: CornerRefinement,
    ) -> Result<Self, VisionError> {
        let cv_dictionary = dictionary.opencv()?;
        let mut cv_params = DetectorParameters::default()
            .map_err(|e| VisionError::opencv("DetectorParameters()", e))?;
        // OpenCV groups candidates whose corners are within this rate of the
        // perimeter and keeps one per group. The outside of a standard 1-cell
        // quiet zone is about 0.044 perimeters from the black square: with
        // OpenCV's default (0.125) the two are grouped and, where something
        // darker touches the quiet zone, the black square is lost (measured
        // on the recall set). Below 0.044 both are candidates.
        cv_params.set_min_marker_distance_rate(MIN_MARKER_DISTANCE_RATE);
        let refine_params = objdetect::RefineParameters::new_def()
            .map_err(|e| VisionError::opencv("RefineParameters()", e))?;
        let cv_detector = ArucoDetector::new(&cv_dictionary, &cv_params, refine_params)
            .map_err(|e| VisionError::opencv("ArucoDetector()", e))?;
        let mut detector = Detector {
            dictionary,
            refinement,
            intrinsics: None,
            cv_detector,
            cv_params,
            corners: Vector::new(),
            ids: Vector::new(),
            rejected: Vector::new(),
            tracking: false,
            expected_ids: Vec::new(),
            refine_only_expected: false,
            full_search_interval: DEFAULT_FULL_SEARCH_INTERVAL,
            tracked_since_full_search: 0,
            tracks: Vec::new(),
            next_tracks: Vec::new(),
            rois: Vec::new(),
            candidates: Vec::new(),
            scratch: RefineScratch::default(),
            template_scratch: TemplateScratch::for_cells(dictionary.cells()),
            warm_fits: Vec::with_capacity(WARM_FITS),
            model_warm_start: true,
            patterns: Vec::new(),
            model_refinement: true,
            dilation_correction: true,
            codebook: CodeBook::new(dictionary)?,
            small_marker_pass: SmallMarkerPass::Off,
            frames_since_small_pass: u32::MAX,
            upscaled: Mat::default(),
            counts: SearchCounts::default(),
            region_windows_from_cells: false,
            apriltag: AprilTagSearch::new(dictionary),
            apriltag_on: true,
            apriltag_found: Vec::new(),
            upscaled_on: true,
        };
        detector.set_refinement(refinement);
        Ok(detector)
    }

    pub fn dictionary(&self) -> Dictionary {
        self.dictionary
    }

    pub fn refinement(&self) -> CornerRefinement {
        self.refinement
    }

    /// Whether markers with cells of at most 10 px, after the edge refinement,
    /// get their corners from the model fit of their whole pattern
    /// (`vision::template`; on by default with [`CornerRefinement::Edge`]):
    /// their repeated corner error falls from 0.02–0.2 px to about 0.01 px,
    /// for about 1.5 ms per marker at 640×480 (docs/vision-accuracy.md).
    pub fn set_model_refinement(&mut self, on: bool) {
        self.model_refinement = on;
    }

    pub fn model_refinement(&self) -> bool {
        self.model_refinement
    }

    /// Whether a marker's model fit starts from its last frame's fit when
    /// its seed has not moved (on by default: the same corners in fewer
    /// iterations; off for comparisons).
    pub fn set_model_warm_start(&mut self, on: bool) {
        self.model_warm_start = on;
        self.warm_fits.clear();
    }

    /// Whether the edge refinement corrects the outer edges for the growth
    /// of white into black that the camera's non-linear response (gamma),
    /// JPEG or ink spread gives every edge, measured on the border's inner
    /// edges (`vision::refine::dilation`; on by default). Off, the corners
    /// of a gamma-encoded image lie about 0.3 px inside the black square.
    pub fn set_dilation_correction(&mut self, on: bool) {
        self.dilation_correction = on;
    }

    pub fn dilation_correction(&self) -> bool {
        self.dilation_correction
    }

    pub fn set_refinement(&mut self, refinement: CornerRefinement) {
        self.refinement = refinement;
        self.cv_params
            .set_corner_refinement_method(refinement.opencv_method());
    }

    /// The camera model; with distortion, the edge refinement fits the sides
    /// in undistorted coordinates (they are straight only there).
    pub fn set_intrinsics(&mut self, intrinsics: Option<CameraIntrinsics>) {
        self.intrinsics = intrinsics;
    }

    /// OpenCV's detector parameters, for tuning (thresholds, minimum size, …).
    /// The corner refinement method is managed by [`Self::set_refinement`].
    pub fn opencv_parameters_mut(&mut self) -> &mut DetectorParameters {
        &mut self.cv_params
    }

    /// Tracking: keep this frame's markers and, on the next frames, search only
    /// regions of interest around them (each grown by about one marker side
    /// for motion and OpenCV's threshold windows), mapping the corners back to
    /// the full image; the corner refinement always runs on the full image.
    /// The whole frame is searched again on the first frame, when a marker
    /// found in the last frame is not found in its region (same frame), and
    /// every [`Self::set_full_search_interval`] frames, so markers entering
    /// the view (or a second marker with a tracked id) are found within that
    /// many frames. A marker that the full search did not find either
    /// (occluded, or too small for OpenCV to decode every frame) is still
    /// looked for in its region, by OpenCV and AprilTag 3, for a few frames
    /// without more full searches; so is a tracked marker a periodic full
    /// search misses.
    /// Off by default: every frame is searched whole.
    ///
    /// A marker found in a region gets the same corners as in a full search
    /// when its neighbourhood lies inside the region (OpenCV's unrefined
    /// corners are integer contour points), so tracking changes what is
    /// found, not where.
    pub fn set_tracking(&mut self, on: bool) {
        self.tracking = on;
        self.reset();
    }

    pub fn tracking(&self) -> bool {
        self.tracking
    }

    /// While tracking, a frame is searched whole unless every one of `ids`
    /// was found in the previous frame: a marker the caller needs (the
    /// calibration's table and head markers) is then looked for in every
    /// frame, as without tracking, and only other markers wait for the
    /// periodic full search.
    pub fn set_expected_ids(&mut self, ids: &[i32]) {
        self.expected_ids.clear();
        self.expected_ids.extend_from_slice(ids);
    }

    /// With `on`, only markers with an expected id ([`Self::set_expected_ids`])
    /// get the corner refinement; the others keep OpenCV's unrefined corners
    /// (good to about a pixel: enough to draw them and to count ids, and
    /// the refinement is most of the cost of a tracked frame).
    pub fn set_refine_only_expected(&mut self, on: bool) {
        self.refine_only_expected = on;
    }

    /// While tracking, search each region with one adaptive-threshold window
    /// fitted to the markers tracked in it ([`REGION_WINDOW_PER_CELL`] times
    /// the smallest of their cells, a cell being the longest side over the
    /// cells per side; odd, 3 to 23 px) instead of the configured range:
    /// one thresholding pass instead of several, at the scale that decodes
    /// that marker best (on the rendered lab at 640x480 the 8 cm head marker
    /// decodes in more frames than with OpenCV's range; docs/performance.md).
    /// OpenCV's unrefined corners of a region then may differ from a
    /// whole-frame search's by a fraction of a pixel; after the edge
    /// refinement they agree to about 0.01 px (0.0125 px at worst on the
    /// rendered lab at 640x480, 0.0033 px at 1280x720). Off by default (a tracked frame
    /// then reports exactly what a whole-frame search reports).
    pub fn set_region_windows_from_cells(&mut self, on: bool) {
        self.region_windows_from_cells = on;
    }

    /// Whether the small-marker pass ([`Self::set_small_marker_pass`]) and a
    /// tracked marker lost in its region also ask AprilTag 3
    /// ([`super::AprilTagSearch`]; on by default, AprilTag dictionaries
    /// only). Its quads are candidates like OpenCV's: refined and checked
    /// the same way.
    pub fn set_apriltag_search(&mut self, on: bool) {
        self.apriltag_on = on;
    }

    /// Whether the small-marker pass searches the frame upscaled 2× with
    /// OpenCV (on by default).
    pub fn set_upscaled_search(&mut self, on: bool) {
        self.upscaled_on = on;
    }

    pub fn set_small_marker_pass(&mut self, pass: SmallMarkerPass) {
        self.small_marker_pass = pass;
    }

    /// Full search at least every `frames` frames while tracking (1 = always).
    pub fn set_full_search_interval(&mut self, frames: u32) {
        self.full_search_interval = frames.max(1);
    }

    /// Forgets the tracked markers: the next frame is searched whole. Call on
    /// discontinuities (camera reconfigured, source reopened, a jump in time).
    pub fn reset(&mut self) {
        self.tracks.clear();
        self.warm_fits.clear();
        self.tracked_since_full_search = 0;
        self.frames_since_small_pass = u32::MAX;
    }

    /// How the frames so far were searched.
    pub fn search_counts(&self) -> SearchCounts {
        self.counts
    }

    /// Finds and decodes the markers of the dictionary in `image`.
    ///
    /// With [`CornerRefinement::Edge`], a marker whose sides cannot be measured
    /// (mostly occluded, cut by the image border) is left out rather than
    /// returned with biased corners. Markers come sorted by id, then position.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<MarkerDetection>, VisionError> {
        let mut out = Vec::new();
        self.detect_into(image, &mut out)?;
        Ok(out)
    }

    /// [`Self::detect`] into a caller-owned vector (cleared first): no Rust
    /// heap allocation once the buffers have grown.
    pub fn detect_into(
        &mut self,
        image: &GrayImage,
        out: &mut Vec<MarkerDetection>,
    ) -> Result<(), VisionError> {
        out.clear();
        check_image(image)?;
        let (w, h) = (image.width, image.height);
        if w > i32::MAX as u32 || h > i32::MAX as u32 {
            return Err(VisionError::InvalidInput(format!(
                "image {w}x{h} is too large"
            )));
        }
        // Borrows the pixels: no copy.
        let mat = Mat::new_rows_cols_with_data::<u8>(h as i32, w as i32, &image.pixels)
            .map_err(|e| VisionError::opencv("Mat::new_rows_cols_with_data", e))?;

        let track = self.tracking
            && !self.tracks.is_empty()
            && self.tracked_since_full_search + 1 < self.full_search_interval
            && self
                .expected_ids
                .iter()
                .all(|id| self.tracks.iter().any(|t| t.last.id == *id));
        let mut lost = false;
        // Counted in frames, tracked or not: the small-marker pass runs at
        // most once every full-search interval (half a second).
        self.frames_since_small_pass = self.frames_since_small_pass.saturating_add(1);
        if track {
            self.regions_of_interest(w as i32, h as i32);
            self.candidates.clear();
            // OpenCV's contour size limits are rates of the searched image's
            // longer side: scaled per region, they stay the whole frame's in
            // pixels. Otherwise a region takes every speck of clutter as a
            // candidate to decode (most of a region search's time), and finds
            // squares a full search would not.
            let min_rate = self.cv_params.min_marker_perimeter_rate();
            let max_rate = self.cv_params.max_marker_perimeter_rate();
            let win_min = self.cv_params.adaptive_thresh_win_size_min();
            let win_max = self.cv_params.adaptive_thresh_win_size_max();
            let frame_side = f64::from(w.max(h));
            let mut searched = Ok(());
            for i in 0..self.rois.len() {
                let (r, cell_px) = self.rois[i];
                if self.region_windows_from_cells {
                    let win = region_window_px(cell_px);
                    self.cv_params.set_adaptive_thresh_win_size_min(win);
                    self.cv_params.set_adaptive_thresh_win_size_max(win);
                }
                let scale = frame_side / f64::from(r.width.max(r.height));
                self.cv_params
                    .set_min_marker_perimeter_rate(min_rate * scale);
                self.cv_params
                    .set_max_marker_perimeter_rate(max_rate * scale);
                // A view into the borrowed frame: no copy either.
                searched = Mat::roi(&mat, r)
                    .map_err(|e| VisionError::opencv("Mat::roi", e))
                    .and_then(|roi| self.run_opencv(&roi));
                if searched.is_err() {
                    break;
                }
                self.collect_candidates(r.x, r.y, 1.0);
                self.note_undecoded_squares(r.x, r.y);
                self.decode_rejected(image, r.x, r.y, 1.0);
            }
            self.cv_params.set_min_marker_perimeter_rate(min_rate);
            self.cv_params.set_max_marker_perimeter_rate(max_rate);
            self.cv_params.set_adaptive_thresh_win_size_min(win_min);
            self.cv_params.set_adaptive_thresh_win_size_max(win_max);
            searched?;
            self.refine_candidates(image, out, 0);
            self.search_lost_regions_with_apriltag(image, out);
            // An expected marker found last frame and missing from its region
            // now may have moved further than the margin: search the whole
            // frame. One already missed (also by a full search) does not
            // trigger it again, nor does any other marker (it waits for the
            // periodic search).
            // Nor does one whose square is still in place, undecoded: it has
            // not moved, and a full search would not decode it either.
            lost = self.tracks.iter().any(|t| {
                t.missed == 0
                    && !t.square_seen
                    && self.expected_ids.contains(&t.last.id)
                    && !out.iter().any(|d| t.matches(d))
            });
        }
        if track && !lost {
            self.tracked_since_full_search += 1;
            self.counts.tracked_frames += 1;
        } else {
            out.clear();
            self.run_opencv(&mat)?;
            self.candidates.clear();
            self.collect_candidates(0, 0, 1.0);
            self.decode_rejected(image, 0, 0, 1.0);
            self.refine_candidates(image, out, 0);
            // Judged on the refined markers: a candidate whose sides could
            // not be measured (often the quiet zone's outside, or a blurred
            // square) is as good as missing.
            let missing = |d: &Self, out: &[MarkerDetection]| {
                d.expected_ids.is_empty()
                    || d.expected_ids.iter().any(|id| {
                        !out.iter().any(|m| {
                            m.id == *id
                                && (m.edge_refined || d.refinement != CornerRefinement::Edge)
                        })
                    })
            };
            let run_small = match self.small_marker_pass {
                SmallMarkerPass::Off => false,
                SmallMarkerPass::Always => true,
                SmallMarkerPass::WhenExpectedMissing => {
                    !self.expected_ids.is_empty()
                        && missing(self, out)
                        && self.frames_since_small_pass >= self.full_search_interval
                }
            };
            // Only on camera-sized frames: upscaled, a huge frame would need
            // gigabytes (a 16384² frame: 1 GiB for the copy alone), and
            // AprilTag 3 seconds.
            let pixels = u64::from(image.width) * u64::from(image.height);
            let small_ran = run_small && pixels <= SMALL_MARKER_PASS_MAX_PIXELS;
            if small_ran {
                let start = self.candidates.len();
                if self.upscaled_on {
                    self.run_small_marker_pass(&mat, image)?;
                }
                self.frames_since_small_pass = 0;
                self.counts.small_marker_passes += 1;
                self.refine_candidates(image, out, start);
                let start = self.candidates.len();
                self.run_apriltag(image, None, out);
                self.refine_candidates(image, out, start);
            }
            // A periodic full search looks for new markers; one tracked until
            // now that OpenCV misses in the whole frame (a blurred head
            // marker it decodes only in the upscaled pass) is searched in its
            // region as a tracked frame would, not dropped for this frame.
            // (After a lost region search this repeats that frame's AprilTag
            // searches of the regions: the full search dropped their finds.)
            if self.tracking && !self.tracks.is_empty() && !small_ran {
                self.regions_of_interest(w as i32, h as i32);
                self.search_lost_regions_with_apriltag(image, out);
            }
            self.tracked_since_full_search = 0;
            self.counts.full_searches += 1;
            self.counts.lost_track_searches += u64::from(lost);
        }
        remove_repeats(out);
        // A fixed order whatever the search found first: a tracked frame and
        // a full search of the same image give the same list.
        out.sort_unstable_by(|a, b| {
            a.id.cmp(&b.id)
                .then(a.corners_px[0].y.total_cmp(&b.corners_px[0].y))
                .then(a.corners_px[0].x.total_cmp(&b.corners_px[0].x))
        });
        self.next_tracks.clear();
        if self.tracking {
            self.next_tracks.extend(out.iter().map(|&last| Track {
                last,
                missed: 0,
                square_seen: false,
            }));
            for t in &self.tracks {
                if t.missed + 1 < MISSED_FRAMES_KEPT && !out.iter().any(|d| t.matches(d)) {
                    self.next_tracks.push(Track {
                        last: t.last,
                        missed: t.missed + 1,
                        square_seen: false,
                    });
                }
            }
        }
        std::mem::swap(&mut self.tracks, &mut self.next_tracks);
        Ok(())
    }

    fn run_opencv(&mut self, image: &impl opencv::core::ToInputArray) -> Result<(), VisionError> {
        self.cv_detector
            .set_detector_parameters(&self.cv_params)
            .map_err(|e| VisionError::opencv("ArucoDetector::setDetectorParameters", e))?;
        self.cv_detector
            .detect_markers(image, &mut self.corners, &mut self.ids, &mut self.rejected)
            .map_err(|e| VisionError::opencv("ArucoDetector::detectMarkers", e))
    }

    /// OpenCV's last output on an image `scale` times the frame's size (1 or
    /// 2), shifted by the region's origin, into `candidates` (unless already
    /// there: the small-marker pass finds the large ones again).
    fn collect_candidates(&mut self, x0: i32, y0: i32, scale: f64) {
        for (id, quad) in self.ids.iter().zip(self.corners.iter()) {
            if quad.len() != 4 {
                continue;
            }
            let mut corners_px = [Vector2::zeros(); 4];
            for (c, p) in corners_px.iter_mut().zip(quad.iter()) {
                *c = to_frame(&p, x0, y0, scale);
            }
            if scale != 1.0 && is_known(&self.candidates, &corners_px) {
                continue;
            }
            self.candidates.push((id, corners_px));
        }
    }

    /// Refines the candidates from index `from` on into `out`.
    fn refine_candidates(
        &mut self,
        image: &GrayImage,
        out: &mut Vec<MarkerDetection>,
        from: usize,
    ) {
        for i in from.min(self.candidates.len())..self.candidates.len() {
            let (id, mut corners_px) = self.candidates[i];
            let refine = !self.refine_only_expected || self.expected_ids.contains(&id);
            let mut edge_refined = false;
            let mut model_refined = false;
            let mut edge_sharpness = f64::NAN;
            if self.refinement == CornerRefinement::Edge && refine {
                let cells = self.dictionary.cells();
                let intrinsics = self.intrinsics.as_ref();
                let pattern = if self.dilation_correction {
                    pattern_of(&mut self.patterns, self.dictionary, id)
                } else {
                    None
                };
                match refine_corners_edge_with(
                    &mut self.scratch,
                    image,
                    &corners_px,
                    cells,
                    pattern,
                    intrinsics,
                ) {
                    Ok(refined) => {
                        corners_px = refined.corners_px;
                        edge_sharpness = refined.sharpness;
                        edge_refined = true;
                    }
                    Err(_) => {
                        // OpenCV may have returned the quiet zone's outside:
                        // re-seat the quad on the black square and try again.
                        let reseated = decode_quad(&self.codebook, image, &corners_px)
                            .filter(|(did, _)| *did == id)
                            .and_then(|(_, seat)| {
                                refine_corners_edge_with(
                                    &mut self.scratch,
                                    image,
                                    &seat,
                                    cells,
                                    pattern,
                                    intrinsics,
                                )
                                .ok()
                            });
                        match reseated {
                            Some(refined) => {
                                corners_px = refined.corners_px;
                                edge_sharpness = refined.sharpness;
                                edge_refined = true;
                                self.counts.reseated += 1;
                            }
                            None => self.counts.not_refined += 1,
                        }
                    }
                }
                if edge_refined && self.model_refinement {
                    if let Some(fitted) = self.model_fit(image, id, &corners_px) {
                        corners_px = fitted;
                        model_refined = true;
                    }
                }
            }
            out.push(MarkerDetection {
                id,
                corners_px,
                edge_refined,
                edge_sharpness,
                model_refined,
            });
        }
    }

    /// The model fit of a small marker seeded with its edge-refined corners;
    /// `None` (counted) when it does not settle; `None` (not counted) when
    /// the marker's cells are large enough for the edge refinement alone or
    /// its id is not one of the expected ones ([`Self::set_expected_ids`]).
    fn model_fit(
        &mut self,
        image: &GrayImage,
        id: i32,
        corners_px: &[Vector2<f64>; 4],
    ) -> Option<[Vector2<f64>; 4]> {
        let cells = self.dictionary.cells() as f64;
        let side = (0..4)
            .map(|k| (corners_px[(k + 1) % 4] - corners_px[k]).norm())
            .fold(f64::INFINITY, f64::min);
        if !(side / cells <= TEMPLATE_MAX_CELL_PX) || id < 0 {
            return None;
        }
        // Markers nobody poses (other ids in view) are not worth its time.
        if !self.expected_ids.is_empty() && !self.expected_ids.contains(&id) {
            return None;
        }
        let pattern = pattern_of(&mut self.patterns, self.dictionary, id)?;
        // A marker whose seed has not moved since the last frame starts from
        // that frame's fit (a static table marker: most frames).
        let slot = self
            .warm_fits
            .iter()
            .position(|w| w.id == id)
            .filter(|_| self.model_warm_start);
        let warm = slot
            .map(|k| &self.warm_fits[k])
            .filter(|_| side / cells >= WARM_START_MIN_CELL_PX)
            .filter(|w| {
                (0..4).all(|k| (w.seed_px[k] - corners_px[k]).norm() <= WARM_START_MAX_MOVE_PX)
            })
            .map(|w| w.start);
        match refine_corners_template(
            &mut self.template_scratch,
            image,
            corners_px,
            pattern,
            self.intrinsics.as_ref(),
            warm.as_ref(),
        ) {
            Ok(fit) => {
                self.counts.model_refined += 1;
                self.counts.model_warm_started += u64::from(fit.warm_started);
                let entry = WarmFit {
                    id,
                    seed_px: *corners_px,
                    start: fit.warm,
                };
                match slot {
                    Some(k) => self.warm_fits[k] = entry,
                    // Bounded (no allocation on the worker): the expected
                    // markers, or the first few of the others.
                    None if self.model_warm_start
                        && self.warm_fits.len() < self.warm_fits.capacity() =>
                    {
                        self.warm_fits.push(entry)
                    }
                    None => {}
                }
                Some(fit.corners_px)
            }
            Err(_) => {
                self.counts.model_failed += 1;
                None
            }
        }
    }
}

/// Marker `id`'s printed pattern, made once per id and kept in `patterns`
/// (indexed by id); `None` for an id the dictionary does not have.
fn pattern_of(
    patterns: &mut Vec<Option<MarkerPattern>>,
    dictionary: Dictionary,
    id: i32,
) -> Option<&MarkerPattern> {
    let slot = usize::try_from(id).ok()?;
    if patterns.len() <= slot {
        patterns.resize(slot + 1, None);
    }
    if patterns[slot].is_none() {
        patterns[slot] = marker_pattern(dictionary, id).ok();
    }
    patterns[slot].as_ref()
}

/// A point of OpenCV's output on an image `scale` times the frame's size
/// (upscaled by `cv::resize`, which maps pixel centres: x' + ½ = s (x + ½)),
/// plus the searched region's origin, in frame pixels.
fn to_frame(p: &Point2f, x0: i32, y0: i32, scale: f64) -> Vector2<f64> {
    Vector2::new(
        (p.x as f64 + 0.5) / scale - 0.5 + x0 as f64,
        (p.y as f64 + 0.5) / scale - 0.5 + y0 as f64,
    )
}

/// Whether a candidate lies within half a side of `quad`'s centre.
fn is_known(candidates: &[(i32, [Vector2<f64>; 4])], quad: &[Vector2<f64>; 4]) -> bool {
    let c = quad.iter().sum::<Vector2<f64>>() / 4.0;
    candidates.iter().any(|(_, k)| {
        let kc = k.iter().sum::<Vector2<f64>>() / 4.0;
        (kc - c).norm() < 0.5 * (k[1] - k[0]).norm()
    })
}

/// Drops a detection of the same id at (nearly) the same place as an earlier
/// one; two printed markers with one id are never that close.
/// Of several detections of one marker (same id, same place), keeps the
/// first whose corners were placed by the edge refinement, else the first.
fn remove_repeats(out: &mut Vec<MarkerDetection>) {
    let mut i = 0;
    while i < out.len() {
        let d = out[i];
        let near = 0.5 * longest_side(&d);
        let earlier = out[..i]
            .iter()
            .position(|e| e.id == d.id && (centre(e) - centre(&d)).norm() < near);
        match earlier {
            Some(j) => {
                if d.edge_refined && !out[j].edge_refined {
                    out[j] = d;
                }
                out.remove(i);
            }
            None => i += 1,
        }
    }
}
