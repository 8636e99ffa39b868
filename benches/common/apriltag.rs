//! The AprilTag 3 C library (libapriltag-dev) for the benchmarks that compare
//! against it (benches/accuracy.rs, benches/detection.rs): declared here, not
//! in the crate, because it is reference code for the benchmarks only.
#![allow(dead_code)] // each bench uses a different part

use nalgebra::Vector2;
use vrparity::camera::GrayImage;

/// The library's C declarations (apriltag.h and its common/ headers).
mod ffi {
    use std::os::raw::{c_int, c_uint, c_void};

    /// The leading fields of `apriltag_detector_t` (apriltag.h); only ever
    /// used behind the library's own pointer, never by value.
    #[repr(C)]
    pub struct DetectorPrefix {
        pub nthreads: c_int,
        pub quad_decimate: f32,
        pub quad_sigma: f32,
        pub refine_edges: bool,
    }

    /// `image_u8_t` (common/image_types.h).
    #[repr(C)]
    pub struct ImageU8 {
        pub width: i32,
        pub height: i32,
        pub stride: i32,
        pub buf: *mut u8,
    }

    /// `zarray_t` (common/zarray.h).
    #[repr(C)]
    pub struct ZArray {
        pub el_sz: usize,
        pub size: c_int,
        pub alloc: c_int,
        pub data: *mut u8,
    }

    /// `apriltag_detection_t` (apriltag.h).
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

    #[link(name = "apriltag")]
    extern "C" {
        pub fn apriltag_detector_create() -> *mut DetectorPrefix;
        pub fn apriltag_detector_destroy(td: *mut DetectorPrefix);
        pub fn apriltag_detector_add_family_bits(
            td: *mut DetectorPrefix,
            fam: *mut c_void,
            bits_corrected: c_int,
        );
        pub fn apriltag_detector_detect(td: *mut DetectorPrefix, im: *mut ImageU8) -> *mut ZArray;
        pub fn apriltag_detections_destroy(detections: *mut ZArray);
        pub fn tag36h11_create() -> *mut c_void;
        pub fn tag36h11_destroy(tf: *mut c_void);
    }

    // The image helpers live in the same package's utility library.
    #[link(name = "apriltag-utils")]
    extern "C" {
        pub fn image_u8_create(width: c_uint, height: c_uint) -> *mut ImageU8;
        pub fn image_u8_destroy(im: *mut ImageU8);
    }
}

/// An AprilTag 3 detector for tag36h11: one thread, refine_edges on.
pub struct AprilTag3 {
    td: *mut ffi::DetectorPrefix,
    family: *mut std::os::raw::c_void,
    image: *mut ffi::ImageU8,
    image_size: (u32, u32),
}

impl AprilTag3 {
    pub fn new(quad_decimate: f32) -> Self {
        // SAFETY: plain constructor calls; the pointers are checked and owned by `self`.
        unsafe {
            let td = ffi::apriltag_detector_create();
            let family = ffi::tag36h11_create();
            assert!(
                !td.is_null() && !family.is_null(),
                "AprilTag 3 detector/family creation failed"
            );
            (*td).nthreads = 1;
            (*td).quad_decimate = quad_decimate;
            (*td).refine_edges = true;
            ffi::apriltag_detector_add_family_bits(td, family, 2);
            AprilTag3 {
                td,
                family,
                image: std::ptr::null_mut(),
                image_size: (0, 0),
            }
        }
    }

    /// `(id, corners)` in AprilTag's own order and pixel convention (centre of
    /// the top-left pixel at (0.5, 0.5)).
    pub fn detect_raw(&mut self, image: &GrayImage) -> Vec<(i32, [[f64; 2]; 4])> {
        let (w, h) = (image.width, image.height);
        // SAFETY: the image buffer is (re)allocated by the library with its own
        // stride; rows are copied within bounds; detections are read while the
        // zarray is alive and destroyed afterwards.
        unsafe {
            if self.image.is_null() || self.image_size != (w, h) {
                if !self.image.is_null() {
                    ffi::image_u8_destroy(self.image);
                }
                self.image = ffi::image_u8_create(w, h);
                assert!(!self.image.is_null(), "image_u8_create failed");
                self.image_size = (w, h);
            }
            let im = &mut *self.image;
            let stride = im.stride as usize;
            for y in 0..h as usize {
                let src = &image.pixels[y * w as usize..(y + 1) * w as usize];
                std::ptr::copy_nonoverlapping(src.as_ptr(), im.buf.add(y * stride), w as usize);
            }
            let z = ffi::apriltag_detector_detect(self.td, self.image);
            let mut out = Vec::new();
            if z.is_null() {
                return out;
            }
            let za = &*z;
            for i in 0..za.size.max(0) as usize {
                let det = *(za.data.add(i * za.el_sz) as *const *const ffi::Detection) as *const _;
                let det: &ffi::Detection = &*det;
                out.push((det.id, det.p));
            }
            ffi::apriltag_detections_destroy(z);
            out
        }
    }
}

impl Drop for AprilTag3 {
    fn drop(&mut self) {
        // SAFETY: each pointer was created by the library and is destroyed once.
        unsafe {
            if !self.image.is_null() {
                ffi::image_u8_destroy(self.image);
            }
            ffi::apriltag_detector_destroy(self.td);
            ffi::tag36h11_destroy(self.family);
        }
    }
}

pub type Corners = [Vector2<f64>; 4];

/// How AprilTag's corner list maps to OpenCV's (TL, TR, BR, BL as printed):
/// `opencv[k] = apriltag[(reversed ? shift − k : shift + k) mod 4]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerMap {
    pub shift: usize,
    pub reversed: bool,
}

impl CornerMap {
    pub fn index(self, k: usize) -> usize {
        if self.reversed {
            (self.shift + 4 - k) % 4
        } else {
            (self.shift + k) % 4
        }
    }

    pub fn apply(self, p: &[[f64; 2]; 4]) -> Corners {
        // AprilTag's pixel centres are at (0.5, 0.5), OpenCV's at (0, 0).
        std::array::from_fn(|k| {
            let q = p[self.index(k)];
            Vector2::new(q[0] - 0.5, q[1] - 0.5)
        })
    }

    /// The mapping that best matches the analytic corners.
    pub fn fit(p: &[[f64; 2]; 4], truth: &Corners) -> (CornerMap, f64) {
        let mut best = (
            CornerMap {
                shift: 0,
                reversed: false,
            },
            f64::INFINITY,
        );
        for reversed in [false, true] {
            for shift in 0..4 {
                let m = CornerMap { shift, reversed };
                let c = m.apply(p);
                let err = (0..4).map(|k| (c[k] - truth[k]).norm()).fold(0.0, f64::max);
                if err < best.1 {
                    best = (m, err);
                }
            }
        }
        best
    }
}
