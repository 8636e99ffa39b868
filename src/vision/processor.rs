//! One camera frame → the two marker poses a calibration sample needs.
//! The same code runs in the plugin's detection worker and in `replay`.

use super::{
    estimate_pose, CornerRefinement, Detector, Dictionary, MarkerDetection, MarkerPose,
    SmallMarkerPass, VisionError,
};
use crate::calibration::head_offset::HeadMarkerView;
use crate::calibration::{MarkerSpec, ObservedPose, Rejection};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use opencv::prelude::*;

/// A decoded marker and, for the table and head markers (whose sizes are known), its pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenMarker {
    pub detection: MarkerDetection,
    pub pose: Option<MarkerPose>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameObservation {
    pub markers: Vec<SeenMarker>,
    pub table: Option<MarkerPose>,
    pub head: Option<MarkerPose>,
    pub table_id: i32,
    pub head_id: i32,
}

/// The shortest side of a detected quad, in pixels.
pub fn shortest_side_px(d: &MarkerDetection) -> f64 {
    (0..4)
        .map(|k| (d.corners_px[(k + 1) % 4] - d.corners_px[k]).norm())
        .fold(f64::INFINITY, f64::min)
}

impl FrameObservation {
    /// `(camera_from_table_marker, camera_from_head_marker)` with their alternative
    /// planar solutions, when the frame is usable. Every pose is passed on with
    /// both solutions: the calibration resolves them against the other samples.
    pub fn sample_poses(&self) -> Result<(ObservedPose, ObservedPose), Rejection> {
        let count = |id: i32| self.markers.iter().filter(|m| m.detection.id == id).count();
        let unrefined = |id: i32| {
            self.markers
                .iter()
                .any(|m| m.detection.id == id && !m.detection.edge_refined && m.pose.is_none())
        };
        let table = self.table.ok_or(if unrefined(self.table_id) {
            Rejection::MarkerNotRefined
        } else {
            Rejection::TableMarkerNotSeen
        })?;
        let head = self.head.ok_or(if unrefined(self.head_id) {
            Rejection::MarkerNotRefined
        } else {
            Rejection::HeadMarkerNotSeen
        })?;
        if self
            .markers
            .iter()
            .any(|m| count(m.detection.id) > 1 && m.pose.is_some())
        {
            return Err(Rejection::DuplicateId);
        }
        Ok((
            self.observed(&table, self.table_id),
            self.observed(&head, self.head_id),
        ))
    }

    /// The table and head marker poses as the drift watch takes them: each
    /// when seen (and its id not duplicated), independently of the other.
    pub fn watch_poses(&self) -> (Option<ObservedPose>, Option<ObservedPose>) {
        let unique = |id: i32| {
            self.markers
                .iter()
                .filter(|m| m.detection.id == id && m.pose.is_some())
                .count()
                <= 1
        };
        // Both planar solutions whenever there are two: the watch picks the
        // one nearer its baseline, so a flip the ambiguity test missed is no outlier.
        let get = |p: &Option<MarkerPose>, id: i32| {
            p.as_ref().filter(|_| unique(id)).map(|p| ObservedPose {
                alternative: p.alternative_camera_from_marker,
                alternative_noise: p.alternative_noise,
                ..self.observed(p, id)
            })
        };
        (
            get(&self.table, self.table_id),
            get(&self.head, self.head_id),
        )
    }

    fn observed(&self, p: &MarkerPose, id: i32) -> ObservedPose {
        let width = |id: i32| {
            self.markers
                .iter()
                .find(|m| m.detection.id == id)
                .map_or(0.0, |m| shortest_side_px(&m.detection))
        };
        // Always both planar solutions: which one is right is decided against
        // the other samples (the VR head's rotation, the tripod's stillness),
        // not by the corners alone, which cannot tell a small marker's two
        // tilts apart (issue 13).
        ObservedPose {
            best: p.camera_from_marker,
            alternative: p.alternative_camera_from_marker,
            reprojection_error_px: p.reprojection_error_px,
            alternative_reprojection_error_px: p.alternative_reprojection_error_px,
            width_px: width(id),
            ambiguous: p.ambiguous,
            noise: p.noise,
            alternative_noise: p.alternative_noise,
        }
    }
}

impl FrameObservation {
    /// The head marker's corners and planar poses for the head-offset
    /// procedure, when the frame has a head-marker pose (one marker of that
    /// id: with two, which one is the headset's is unknown).
    pub fn head_marker_view(&self, timestamp_us: i64) -> Option<HeadMarkerView> {
        let pose = self.head?;
        let mut seen = self
            .markers
            .iter()
            .filter(|m| m.detection.id == self.head_id);
        let marker = seen.next()?;
        if seen.next().is_some() {
            return None;
        }
        Some(HeadMarkerView {
            timestamp_us,
            corners_px: marker.detection.corners_px,
            camera_from_head_marker: pose.camera_from_marker,
            alternative: pose.alternative_camera_from_marker,
        })
    }
}

/// Detector + camera model + the two markers of interest.
///
/// Tracks the markers from frame to frame ([`Detector::set_tracking`], on by
/// default): the result of a frame depends on the frames before it only in
/// what is searched, and identically for the plugin's worker and `replay`
/// given the same frame sequence. Only the table and head markers get our
/// corner refinement (and a pose); other markers keep OpenCV's corners.
pub struct FrameProcessor {
    // Boxed: the detector's buffers make it large, and processors are moved around.
    detector: Box<Detector>,
    intrinsics: CameraIntrinsics,
    table: MarkerSpec,
    head: MarkerSpec,
    detections: Vec<MarkerDetection>,
    last_timestamp_us: Option<i64>,
}

/// Frames at least this wide are searched with one adaptive-threshold window
/// (see [`FrameProcessor::new`]).
const WIDE_FRAME_PX: u32 = 1000;

/// A gap between frames longer than this (or time going backwards) is a
/// discontinuity: the tracked markers are forgotten ([`FrameProcessor::begin_frame`]).
pub const TRACKING_MAX_GAP_US: i64 = 500_000;

impl FrameProcessor {
    pub fn new(
        dictionary: Dictionary,
        intrinsics: CameraIntrinsics,
        table: MarkerSpec,
        head: MarkerSpec,
    ) -> Result<Self, VisionError> {
        intrinsics.validate().map_err(VisionError::InvalidInput)?;
        dictionary.check_id(table.id)?;
        dictionary.check_id(head.id)?;
        let mut detector = Detector::new(dictionary)?;
        detector.set_intrinsics(Some(intrinsics));
        detector.set_tracking(true);
        detector.set_expected_ids(&[table.id, head.id]);
        detector.set_refine_only_expected(true);
        detector.set_small_marker_pass(SmallMarkerPass::WhenExpectedMissing);
        // Fewer adaptive-threshold windows than OpenCV's three (3, 13, 23 px),
        // measured on the rendered lab (docs/performance.md): at 1280x720 and
        // above one 13 px window finds the same markers, about 4x faster;
        // below, the 8 cm head marker has ~2.5 px cells and needs a small
        // window: 5 and 15 px find it as often as the default, 1.4x faster.
        // These are the whole-frame searches' windows.
        let (min, max) = if intrinsics.width >= WIDE_FRAME_PX {
            (13, 13)
        } else {
            (5, 15)
        };
        // Tracked regions search with the whole frame's windows, so that a
        // tracked frame reports exactly what a whole-frame search does. (With
        // OpenCV 4.6, windows fitted to each marker's cells helped below
        // 1000 px; with 5.1 they moved the small head marker's refined
        // corners by up to 0.37 px and decoded it less often: off.)
        detector.set_region_windows_from_cells(false);
        let params = detector.opencv_parameters_mut();
        params.set_adaptive_thresh_win_size_min(min);
        params.set_adaptive_thresh_win_size_max(max);
        params.set_adaptive_thresh_win_size_step(10);
        Ok(FrameProcessor {
            detector: Box::new(detector),
            intrinsics,
            table,
            head,
            detections: Vec::new(),
            last_timestamp_us: None,
        })
    }

    /// Forgets the tracked markers (see [`Detector::reset`]).
    pub fn reset(&mut self) {
        self.detector.reset();
        self.last_timestamp_us = None;
    }

    /// Tells the processor the timestamp of the frame about to be processed:
    /// after a gap of more than [`TRACKING_MAX_GAP_US`] or a step back in time
    /// (a source reopened, a new recording) it forgets the tracked markers.
    /// The plugin's worker and `replay` both call it, so their tracking
    /// evolves identically.
    pub fn begin_frame(&mut self, timestamp_us: i64) {
        if let Some(last) = self.last_timestamp_us {
            if timestamp_us < last || timestamp_us.saturating_sub(last) > TRACKING_MAX_GAP_US {
                self.detector.reset();
            }
        }
        self.last_timestamp_us = Some(timestamp_us);
    }

    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    pub fn detector_mut(&mut self) -> &mut Detector {
        &mut self.detector
    }

    pub fn process(&mut self, image: &GrayImage) -> Result<FrameObservation, VisionError> {
        let mut out = FrameObservation::default();
        self.process_into(image, &mut out)?;
        Ok(out)
    }

    /// [`Self::process`] into a caller-owned observation (its marker list is
    /// reused): no Rust heap allocation once the buffers have grown.
    pub fn process_into(
        &mut self,
        image: &GrayImage,
        out: &mut FrameObservation,
    ) -> Result<(), VisionError> {
        out.markers.clear();
        out.table = None;
        out.head = None;
        out.table_id = self.table.id;
        out.head_id = self.head.id;
        if image.width != self.intrinsics.width || image.height != self.intrinsics.height {
            return Err(VisionError::InvalidInput(format!(
                "frame is {}x{} but the camera is configured as {}x{}",
                image.width, image.height, self.intrinsics.width, self.intrinsics.height
            )));
        }
        self.detector.detect_into(image, &mut self.detections)?;
        // The same for every detection of the frame.
        let cells = self.detector.dictionary().cells() as f64;
        let edge_refinement = self.detector.refinement() == CornerRefinement::Edge;
        for &detection in &self.detections {
            let size = if detection.id == self.table.id {
                Some(self.table.size_m)
            } else if detection.id == self.head.id {
                Some(self.head.size_m)
            } else {
                None
            };
            // A pose that cannot be solved (degenerate corners) is simply not
            // a pose; nor is one on corners our refinement could not place
            // (about a pixel off: centimetres at the table's distance).
            let precise = detection.edge_refined || !edge_refinement;
            let pose = size
                .filter(|_| precise)
                .and_then(|s| estimate_pose(&detection.corners_px, s, &self.intrinsics).ok())
                .map(|p| {
                    let cell_px = shortest_side_px(&detection) / cells;
                    p.with_repeated_error(
                        cell_px,
                        detection.edge_sharpness,
                        detection.model_refined,
                    )
                });
            if detection.id == self.table.id && out.table.is_none() {
                out.table = pose;
            } else if detection.id == self.head.id && out.head.is_none() {
                out.head = pose;
            }
            out.markers.push(SeenMarker { detection, pose });
        }
        Ok(())
    }
}
