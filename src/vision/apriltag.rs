//! AprilTag 3's detector as the fallback search for AprilTag dictionaries.
//!
//! OpenCV's candidates come from contours of a thresholded image; a tag whose
//! one-cell black border blurs into its surround (small or defocused tags,
//! 2–3 px per cell) leaves no closed contour and is never proposed. AprilTag 3
//! finds quads from the gradient between connected black and white regions
//! instead and proposes such tags (measured on the recall set: docs/accuracy.md).
//! Its detections are only candidates here: their corners go through the same
//! edge refinement and checks as OpenCV's (`vision::refine`).
//!
//! The library is compiled into the crate from source by build.rs (pinned
//! upstream tarball: scripts/fetch-apriltag.sh). Only its public API is used.

use std::os::raw::{c_int, c_void};

use nalgebra::Vector2;

use super::Dictionary;
use crate::camera::GrayImage;

/// The C declarations of apriltag.h and common/{image_types,zarray}.h (3.3.0).
mod ffi {
    use std::os::raw::{c_int, c_void};

    /// The leading fields of `apriltag_detector_t`; only ever used behind the
    /// library's own pointer, never by value.
    #[repr(C)]
    pub struct DetectorPrefix {
        pub nthreads: c_int,
        pub quad_decimate: f32,
        pub quad_sigma: f32,
        pub refine_edges: bool,
        pub decode_sharpening: f64,
    }

    /// `image_u8_t`.
    #[repr(C)]
    pub struct ImageU8 {
        pub width: i32,
        pub height: i32,
        pub stride: i32,
        pub buf: *mut u8,
    }

    /// `zarray_t`.
    #[repr(C)]
    pub struct ZArray {
        pub el_sz: usize,
        pub size: c_int,
        pub alloc: c_int,
        pub data: *mut u8,
    }

    /// `apriltag_detection_t`.
    #[repr(C)]
    pub struct Detection {
        pub family: *mut c_void,
        pub id: c_int,
        pub hamming: c_int,
        pub decision_margin: f32,
        pub h: *mut c_void,
        pub c: [f64; 2],
        pub p: [[f64; 2]; 4],
    }

    extern "C" {
        pub fn apriltag_detector_create() -> *mut DetectorPrefix;
        pub fn apriltag_detector_destroy(td: *mut DetectorPrefix);
        pub fn apriltag_detector_add_family_bits(
            td: *mut DetectorPrefix,
            family: *mut c_void,
            bits_corrected: c_int,
        );
        pub fn apriltag_detector_detect(td: *mut DetectorPrefix, im: *mut ImageU8) -> *mut ZArray;
        pub fn apriltag_detections_destroy(detections: *mut ZArray);
        pub fn tag16h5_create() -> *mut c_void;
        pub fn tag16h5_destroy(family: *mut c_void);
        pub fn tag25h9_create() -> *mut c_void;
        pub fn tag25h9_destroy(family: *mut c_void);
        pub fn tag36h10_create() -> *mut c_void;
        pub fn tag36h10_destroy(family: *mut c_void);
        pub fn tag36h11_create() -> *mut c_void;
        pub fn tag36h11_destroy(family: *mut c_void);
    }
}

/// Bit errors AprilTag corrects; the same as our own decoder allows
/// (`vision::decode`), and upstream's recommended value.
const BITS_CORRECTED: c_int = 2;

/// A region of the frame to search, in pixels (`x`, `y` top-left, inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

/// One AprilTag 3 detector for one tag family: single-threaded (the
/// context's worker is the thread), full resolution, edge refinement on.
pub struct AprilTagSearch {
    td: *mut ffi::DetectorPrefix,
    family: *mut c_void,
    destroy_family: unsafe extern "C" fn(*mut c_void),
}

// SAFETY: the detector and family are owned exclusively by this value and the
// library keeps no thread-local state; `&mut self` serialises every call.
unsafe impl Send for AprilTagSearch {}

impl AprilTagSearch {
    /// The search for `dictionary`, or `None` when AprilTag 3 has no such
    /// family (the ArUco dictionaries) or the library could not allocate.
    pub fn new(dictionary: Dictionary) -> Option<Self> {
        type Create = unsafe extern "C" fn() -> *mut c_void;
        type Destroy = unsafe extern "C" fn(*mut c_void);
        let (create, destroy): (Create, Destroy) = match dictionary {
            Dictionary::AprilTag16h5 => (ffi::tag16h5_create, ffi::tag16h5_destroy),
            Dictionary::AprilTag25h9 => (ffi::tag25h9_create, ffi::tag25h9_destroy),
            Dictionary::AprilTag36h10 => (ffi::tag36h10_create, ffi::tag36h10_destroy),
            Dictionary::AprilTag36h11 => (ffi::tag36h11_create, ffi::tag36h11_destroy),
            _ => return None,
        };
        // SAFETY: plain constructor calls; every pointer is checked, and owned
        // by the returned value (or destroyed here on failure).
        unsafe {
            let family = create();
            if family.is_null() {
                return None;
            }
            let td = ffi::apriltag_detector_create();
            if td.is_null() {
                destroy(family);
                return None;
            }
            (*td).nthreads = 1;
            (*td).quad_decimate = 1.0;
            (*td).quad_sigma = 0.0;
            (*td).refine_edges = true;
            ffi::apriltag_detector_add_family_bits(td, family, BITS_CORRECTED);
            Some(AprilTagSearch {
                td,
                family,
                destroy_family: destroy,
            })
        }
    }

    /// The tags found in `region` of `image` (the whole image if `None`):
    /// `(id, corners)` with corners in OpenCV's order (top-left, top-right,
    /// bottom-right, bottom-left of the printed tag) and pixel convention
    /// (centre of the top-left pixel at (0, 0)), in frame coordinates.
    pub fn detect(
        &mut self,
        image: &GrayImage,
        region: Option<Region>,
        out: &mut Vec<(i32, [Vector2<f64>; 4])>,
    ) {
        out.clear();
        let full = Region {
            x: 0,
            y: 0,
            width: image.width,
            height: image.height,
        };
        let r = region.unwrap_or(full);
        // A region outside the image, or one the library's i32 sizes cannot
        // describe, has nothing to find.
        let inside = r.x.checked_add(r.width).is_some_and(|e| e <= image.width)
            && r.y.checked_add(r.height).is_some_and(|e| e <= image.height);
        let fits = i32::try_from(image.width).is_ok() && i32::try_from(r.height).is_ok();
        let expected_len = image.width as usize * image.height as usize;
        if !inside || !fits || r.width < 8 || r.height < 8 || image.pixels.len() < expected_len {
            return;
        }
        let offset = r.y as usize * image.width as usize + r.x as usize;
        let mut view = ffi::ImageU8 {
            width: r.width as i32,
            height: r.height as i32,
            stride: image.width as i32,
            // The library only reads the image it is given when decimation and
            // blur are off (both set in `new`), so the const pixels are safe
            // to lend as `*mut`.
            buf: image.pixels[offset..].as_ptr() as *mut u8,
        };
        // SAFETY: `view` describes `r` inside `image.pixels` (checked above)
        // with the image's stride; the returned array is read while alive and
        // destroyed once.
        unsafe {
            let z = ffi::apriltag_detector_detect(self.td, &mut view);
            if z.is_null() {
                return;
            }
            let za = &*z;
            for i in 0..za.size.max(0) as usize {
                let det = *(za.data.add(i * za.el_sz) as *const *const ffi::Detection);
                if det.is_null() {
                    continue;
                }
                let det = &*det;
                out.push((det.id, to_opencv_corners(&det.p, r.x, r.y)));
            }
            ffi::apriltag_detections_destroy(z);
        }
    }
}

impl Drop for AprilTagSearch {
    fn drop(&mut self) {
        // SAFETY: both pointers were created by the library and are destroyed once.
        unsafe {
            ffi::apriltag_detector_destroy(self.td);
            (self.destroy_family)(self.family);
        }
    }
}

/// AprilTag lists the printed tag's corners top-right, top-left, bottom-left,
/// bottom-right (counter-clockwise in the image); OpenCV top-left first,
/// clockwise (checked against rendered truth in the tests below). AprilTag
/// puts the centre of the top-left pixel at (0.5, 0.5), OpenCV at (0, 0).
fn to_opencv_corners(p: &[[f64; 2]; 4], x0: u32, y0: u32) -> [Vector2<f64>; 4] {
    std::array::from_fn(|k| {
        let q = p[(5 - k) % 4];
        Vector2::new(q[0] - 0.5 + f64::from(x0), q[1] - 0.5 + f64::from(y0))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::recall::{recall_view, score, RecallCondition, RecallOutcome};

    #[test]
    fn finds_the_recall_tags_with_opencvs_corner_order_and_convention() {
        let mut search = AprilTagSearch::new(Dictionary::AprilTag36h11).unwrap();
        let mut found = Vec::new();
        let mut worst = 0.0f64;
        for seed in 0..4 {
            let view = recall_view(RecallCondition::Standard, 1280, 720, seed).unwrap();
            search.detect(&view.image, None, &mut found);
            for truth in &view.markers {
                match score(&found, truth) {
                    RecallOutcome::Found(e) => worst = worst.max(e),
                    other => panic!("seed {seed}, id {}: {other:?}", truth.0),
                }
            }
        }
        // AprilTag's own corners (before our refinement): within half a pixel
        // only if the order and the pixel convention are mapped right.
        assert!(worst < 0.5, "worst corner error {worst} px");
    }

    #[test]
    fn a_region_finds_the_tag_inside_it_in_frame_coordinates() {
        let view = recall_view(RecallCondition::Standard, 1280, 720, 1).unwrap();
        let (id, corners) = view.markers[0];
        let lo = corners
            .iter()
            .fold(Vector2::repeat(f64::MAX), |a, c| a.inf(c));
        let hi = corners
            .iter()
            .fold(Vector2::repeat(f64::MIN), |a, c| a.sup(c));
        let margin = 0.5 * (hi - lo).max();
        let x0 = (lo.x - margin).max(0.0) as u32;
        let y0 = (lo.y - margin).max(0.0) as u32;
        let region = Region {
            x: x0,
            y: y0,
            width: ((hi.x + margin).min(1279.0) as u32) - x0,
            height: ((hi.y + margin).min(719.0) as u32) - y0,
        };
        let mut search = AprilTagSearch::new(Dictionary::AprilTag36h11).unwrap();
        let mut found = Vec::new();
        search.detect(&view.image, Some(region), &mut found);
        assert!(matches!(score(&found, &(id, corners)), RecallOutcome::Found(e) if e < 0.5));
        // A region reaching outside the image finds nothing (and reads nothing).
        let outside = Region {
            x: 1200,
            y: 0,
            width: 100,
            height: 100,
        };
        search.detect(&view.image, Some(outside), &mut found);
        assert!(found.is_empty());
    }

    #[test]
    fn aruco_dictionaries_have_no_apriltag_search() {
        assert!(AprilTagSearch::new(Dictionary::Aruco4x4_50).is_none());
        assert!(AprilTagSearch::new(Dictionary::AprilTag16h5).is_some());
    }
}
