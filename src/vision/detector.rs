//! Marker detection: OpenCV ArUco finds and decodes the markers (our decoder
//! reads the squares it leaves undecoded, AprilTag 3's quads stand in where it
//! proposes none: [`super::apriltag`]), then the chosen corner refinement
//! places the corners.

use super::apriltag::{AprilTagSearch, Region};
use super::decode::{decode_quad, CodeBook};
use super::refine::{check_image, refine_corners_edge_with, RefineScratch};
use super::{Dictionary, VisionError};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use nalgebra::Vector2;
use opencv::core::{Mat, Point2f, Rect, Vector};
use opencv::objdetect::{self, ArucoDetector, CornerRefineMethod, DetectorParameters};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// How the corners of a detected marker are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CornerRefinement {
    /// Ours: lines fitted to sub-pixel edge points of the outer black square,
    /// intersected (no measurable bias, see [`super::refine_corners_edge`]).
    #[default]
    Edge,
    /// OpenCV `CORNER_REFINE_NONE` (for comparison).
    OpenCvNone,
    /// OpenCV `CORNER_REFINE_SUBPIX` (for comparison).
    OpenCvSubpix,
    /// OpenCV `CORNER_REFINE_CONTOUR` (for comparison).
    OpenCvContour,
    /// OpenCV `CORNER_REFINE_APRILTAG` (for comparison).
    OpenCvAprilTag,
}

impl CornerRefinement {
    pub const ALL: [CornerRefinement; 5] = [
        CornerRefinement::Edge,
        CornerRefinement::OpenCvNone,
        CornerRefinement::OpenCvSubpix,
        CornerRefinement::OpenCvContour,
        CornerRefinement::OpenCvAprilTag,
    ];

    pub fn name(self) -> &'static str {
        match self {
            CornerRefinement::Edge => "edge",
            CornerRefinement::OpenCvNone => "opencv-none",
            CornerRefinement::OpenCvSubpix => "opencv-subpix",
            CornerRefinement::OpenCvContour => "opencv-contour",
            CornerRefinement::OpenCvAprilTag => "opencv-apriltag",
        }
    }

    fn opencv_method(self) -> i32 {
        (match self {
            // Ours starts from OpenCV's unrefined corners.
            CornerRefinement::Edge | CornerRefinement::OpenCvNone => {
                CornerRefineMethod::CORNER_REFINE_NONE
            }
            CornerRefinement::OpenCvSubpix => CornerRefineMethod::CORNER_REFINE_SUBPIX,
            CornerRefinement::OpenCvContour => CornerRefineMethod::CORNER_REFINE_CONTOUR,
            CornerRefinement::OpenCvAprilTag => CornerRefineMethod::CORNER_REFINE_APRILTAG,
        }) as i32
    }
}

impl std::str::FromStr for CornerRefinement {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        CornerRefinement::ALL
            .iter()
            .copied()
            .find(|r| r.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| {
                let valid: Vec<&str> = CornerRefinement::ALL.iter().map(|r| r.name()).collect();
                format!(
                    "unknown corner refinement \"{s}\"; valid: {}",
                    valid.join(", ")
                )
            })
    }
}

/// One decoded marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDetection {
    pub id: i32,
    /// The outer black square's corners in OpenCV order — top-left, top-right,
    /// bottom-right, bottom-left *as printed* — and OpenCV pixel convention
    /// (pixel (0, 0) is the centre of the top-left pixel).
    pub corners_px: [Vector2<f64>; 4],
    /// Whether the corners are our edge refinement's. `false` with
    /// [`CornerRefinement::Edge`] means its sides could not be measured
    /// (a side partly hidden or cut by the image border): the corners are
    /// the decoder's, about a pixel off, and no pose should rest on them.
    pub edge_refined: bool,
    /// How sharp the refined edges are (see `refine::Refined::sharpness`);
    /// NaN when the corners are not the edge refinement's.
    pub edge_sharpness: f64,
}

/// A marker followed from frame to frame.
#[derive(Debug, Clone, Copy)]
struct Track {
    /// Where it was last found.
    last: MarkerDetection,
    /// Frames since then in which neither its region nor a full search found it.
    missed: u32,
    /// This frame's region search found an undecoded square where the marker
    /// was (same place, same size): it has not moved away, its code just
    /// did not decode (a small marker at the limit of OpenCV's decoder).
    square_seen: bool,
}

/// How many frames a tracked marker that neither its region nor a full
/// search found (occluded, or at the edge of what OpenCV decodes) is still
/// looked for in its region before it is forgotten.
const MISSED_FRAMES_KEPT: u32 = 15;

/// See [`Detector::with_refinement`]: keeps the black square and the quiet
/// zone's outside as separate candidates.
pub const MIN_MARKER_DISTANCE_RATE: f64 = 0.025;

/// How often a tracking detector searches the whole frame: at most
/// `DEFAULT_FULL_SEARCH_INTERVAL - 1` tracked frames between two full searches
/// (half a second at 30 fps). See [`Detector::set_tracking`].
pub const DEFAULT_FULL_SEARCH_INTERVAL: u32 = 15;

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
    /// Markers OpenCV left undecoded that our decoder read ([`super::decode`]).
    pub decoded_by_us: u64,
    /// Markers whose edge refinement failed at first and succeeded from the
    /// quad re-seated on the black square (OpenCV had the quiet zone's outside).
    pub reseated: u64,
    /// Markers whose sides could not be measured: returned with
    /// `edge_refined = false` (see [`MarkerDetection::edge_refined`]).
    pub not_refined: u64,
    /// Whole-frame searches followed by the small-marker pass ([`SmallMarkerPass`]).
    pub small_marker_passes: u64,
    /// Searches by AprilTag 3 (whole frames in the small-marker pass, and
    /// regions of tracked markers OpenCV lost).
    pub apriltag_searches: u64,
    /// Markers only AprilTag 3 proposed (OpenCV and our decoder missed them).
    pub found_by_apriltag: u64,
}

/// When a whole-frame search is followed by a second one of the frame
/// upscaled 2×, which finds markers of 15–30 px and blurred cells that the
/// first misses (about 4× the cost of a search of the frame). Never on
/// frames above [`SMALL_MARKER_PASS_MAX_PIXELS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SmallMarkerPass {
    #[default]
    Off,
    /// After every whole-frame search (photos, `vrparity detect`).
    Always,
    /// After a whole-frame search that missed an expected id
    /// ([`Detector::set_expected_ids`]), at most once every full-search
    /// interval ([`Detector::set_full_search_interval`]): a marker that is
    /// simply not in view costs one such pass every half second.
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
    /// looked for in its region for a few frames without more full searches.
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

    /// Whether whole-frame searches are followed by the small-marker pass.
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
            self.frames_since_small_pass = self.frames_since_small_pass.saturating_add(1);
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
            if run_small && pixels <= SMALL_MARKER_PASS_MAX_PIXELS {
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

    /// A second search of the frame upscaled 2× (bilinear), for markers
    /// too small or too blurred for OpenCV's contours at the frame's own
    /// size (its contour and polygon limits are in whole pixels): 15–30 px
    /// tags, 2–4 px cells. Smallest perimeter [`SMALL_MARKER_MIN_PERIMETER_PX`].
    fn run_small_marker_pass(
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
    fn note_undecoded_squares(&mut self, x0: i32, y0: i32) {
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
    fn decode_rejected(&mut self, image: &GrayImage, x0: i32, y0: i32, scale: f64) {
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
    fn run_apriltag(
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
    /// (which costs a whole-frame search): a blurred or small marker OpenCV
    /// proposes only now and then stays tracked.
    fn search_lost_regions_with_apriltag(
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
                t.missed == 0
                    && self.expected_ids.contains(&t.last.id)
                    && !out.iter().any(|d| t.matches(d) && placed(d))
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

    /// Refines the candidates from index `from` on into `out`.
    fn refine_candidates(
        &mut self,
        image: &GrayImage,
        out: &mut Vec<MarkerDetection>,
        from: usize,
    ) {
        for &(id, mut corners_px) in &self.candidates[from.min(self.candidates.len())..] {
            let refine = !self.refine_only_expected || self.expected_ids.contains(&id);
            let mut edge_refined = false;
            let mut edge_sharpness = f64::NAN;
            if self.refinement == CornerRefinement::Edge && refine {
                let cells = self.dictionary.cells();
                let intrinsics = self.intrinsics.as_ref();
                match refine_corners_edge_with(
                    &mut self.scratch,
                    image,
                    &corners_px,
                    cells,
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
            }
            out.push(MarkerDetection {
                id,
                corners_px,
                edge_refined,
                edge_sharpness,
            });
        }
    }

    /// One rectangle per tracked marker, grown for motion, clipped to the
    /// image, overlapping ones merged (so no marker is found twice).
    fn regions_of_interest(&mut self, w: i32, h: i32) {
        self.rois.clear();
        for t in &self.tracks {
            let t = &t.last;
            let m = roi_margin(t);
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for c in &t.corners_px {
                x0 = x0.min(c.x - m);
                y0 = y0.min(c.y - m);
                x1 = x1.max(c.x + m);
                y1 = y1.max(c.y + m);
            }
            let x0 = (x0.floor().max(0.0) as i32).min(w - 1);
            let y0 = (y0.floor().max(0.0) as i32).min(h - 1);
            let x1 = (x1.ceil().min(w as f64) as i32).max(x0 + 1);
            let y1 = (y1.ceil().min(h as f64) as i32).max(y0 + 1);
            let cell_px = longest_side(t) / self.dictionary.cells() as f64;
            self.rois
                .push((Rect::new(x0, y0, x1 - x0, y1 - y0), cell_px));
        }
        // Merge until no two overlap (a handful of rectangles).
        let mut merged = true;
        while merged {
            merged = false;
            'outer: for i in 0..self.rois.len() {
                for j in i + 1..self.rois.len() {
                    let ((a, ca), (b, cb)) = (self.rois[i], self.rois[j]);
                    if a.x < b.x + b.width
                        && b.x < a.x + a.width
                        && a.y < b.y + b.height
                        && b.y < a.y + a.height
                    {
                        let x0 = a.x.min(b.x);
                        let y0 = a.y.min(b.y);
                        let x1 = (a.x + a.width).max(b.x + b.width);
                        let y1 = (a.y + a.height).max(b.y + b.height);
                        self.rois[i] = (Rect::new(x0, y0, x1 - x0, y1 - y0), ca.min(cb));
                        self.rois.swap_remove(j);
                        merged = true;
                        break 'outer;
                    }
                }
            }
        }
    }
}

impl Track {
    /// `d` is this marker: same id, centre within the reach of its region.
    fn matches(&self, d: &MarkerDetection) -> bool {
        let reach = roi_margin(&self.last) + 0.5 * longest_side(&self.last);
        d.id == self.last.id && (centre(d) - centre(&self.last)).norm() <= reach
    }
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

fn centre(d: &MarkerDetection) -> Vector2<f64> {
    d.corners_px.iter().sum::<Vector2<f64>>() / 4.0
}

fn longest_side(d: &MarkerDetection) -> f64 {
    (0..4)
        .map(|k| (d.corners_px[(k + 1) % 4] - d.corners_px[k]).norm())
        .fold(0.0, f64::max)
}

/// How far a tracked marker's region reaches beyond its corners, px: half a
/// side for motion and the white quiet zone (the 30 px head marker at
/// 1280x720 moves ~12 px between frames at 1 m/s), plus half of OpenCV's
/// largest threshold window (23 px) and its border distance, so that the
/// marker's surroundings threshold as in the whole image. Larger motion is a
/// lost track: a full search of that frame.
fn roi_margin(t: &MarkerDetection) -> f64 {
    0.5 * longest_side(t) + 20.0
}

/// Threshold window per marker cell for [`Detector::set_region_windows_from_cells`]:
/// about three cells puts black and white cells in every window (measured
/// on the rendered lab: 2 and 4 decode the small head marker less often).
pub const REGION_WINDOW_PER_CELL: f64 = 3.0;

/// The odd adaptive-threshold window for markers whose smallest cell is
/// `cell_px`, within OpenCV's usual 3 to 23 px.
fn region_window_px(cell_px: f64) -> i32 {
    let win = (REGION_WINDOW_PER_CELL * cell_px).round();
    if !(win >= 3.0) {
        return 3;
    }
    (win.min(23.0) as i32 | 1).min(23)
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

#[cfg(test)]
mod tests {
    use super::region_window_px;

    #[test]
    fn region_windows_are_odd_three_cells_within_opencvs_range() {
        // 8 cm head marker at 640x480 (~1.9 px cells), table marker (~4.5 px).
        assert_eq!(region_window_px(1.9), 7);
        assert_eq!(region_window_px(4.5), 15);
        for cell in [
            0.0,
            0.4,
            1.0,
            2.2,
            3.0,
            6.0,
            7.6,
            50.0,
            f64::INFINITY,
            f64::NAN,
        ] {
            let w = region_window_px(cell);
            assert!(
                w % 2 == 1 && (3..=23).contains(&w),
                "cell {cell} px: window {w}"
            );
        }
        assert_eq!(region_window_px(f64::NAN), 3);
        assert_eq!(region_window_px(100.0), 23);
    }
}
