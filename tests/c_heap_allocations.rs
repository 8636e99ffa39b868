//! C-level heap allocations per frame (issue 7, benchmark 6): every
//! `malloc`, `calloc`, `realloc`, `posix_memalign`, `aligned_alloc` and
//! `memalign` of the process, OpenCV's C++ allocations included (libstdc++'s
//! `operator new` and OpenCV's `fastMalloc` call them), counted per thread.
//!
//! How: this test binary defines those symbols itself. A function the
//! executable defines interposes the C library's for every shared library
//! (libopencv_*, libstdc++ bind to the executable's `malloc` first), so no
//! `LD_PRELOAD` is needed; the definitions count, then forward to glibc's
//! `__libc_malloc` & co. The hooks never allocate: their counters are
//! const-initialised thread-locals without destructors and plain atomics.
//! Rust's own allocations (the system allocator calls `malloc`) are in the
//! counts too, and also counted apart by a counting global allocator.
//!
//! It reports, after warm-up, on the rendered "distractors" scene (as
//! `benches/detection.rs`) at 640x480 and 1280x720:
//! * per frame on one thread (OpenCV on 1 thread, as in the plugin's worker),
//!   split into `Detector::detect_into` (OpenCV's `detect_markers` and the
//!   `Mat` headers around it, our refinement) and `estimate_pose`, for
//!   tracked frames and whole-frame searches, with the parts measured alone;
//! * per frame on the plugin's detection worker, through the C ABI;
//! * the game's threads: `vrp_feed_frame` + 3 × `vrp_get_transform`
//!   (asserted: 0 C-level allocations); `estimate_pose` (asserted: 0).
//!
//!     cargo test --test c_heap_allocations -- --nocapture
//!
//! `C_ALLOC_FRAMES` (default 45) sets the frames per resolution. Linux/glibc only.

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod counted {
    use std::cell::Cell;
    use std::ffi::{c_int, c_void};
    use std::sync::atomic::{AtomicU64, Ordering};

    extern "C" {
        fn __libc_malloc(size: usize) -> *mut c_void;
        fn __libc_free(p: *mut c_void);
        fn __libc_calloc(n: usize, size: usize) -> *mut c_void;
        fn __libc_realloc(p: *mut c_void, size: usize) -> *mut c_void;
        fn __libc_memalign(align: usize, size: usize) -> *mut c_void;
    }

    /// Allocations, bytes requested, frees.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct Counts {
        pub allocations: u64,
        pub bytes: u64,
        pub frees: u64,
    }

    impl std::ops::Sub for Counts {
        type Output = Counts;
        fn sub(self, o: Counts) -> Counts {
            Counts {
                allocations: self.allocations - o.allocations,
                bytes: self.bytes - o.bytes,
                frees: self.frees - o.frees,
            }
        }
    }

    impl std::ops::AddAssign for Counts {
        fn add_assign(&mut self, o: Counts) {
            self.allocations += o.allocations;
            self.bytes += o.bytes;
            self.frees += o.frees;
        }
    }

    thread_local! {
        // Const-initialised, no destructor: a plain TLS slot, never allocates.
        static THREAD: Cell<Counts> = const {
            Cell::new(Counts { allocations: 0, bytes: 0, frees: 0 })
        };
        static THREAD_RUST: Cell<u64> = const { Cell::new(0) };
    }
    static ALL_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
    static ALL_BYTES: AtomicU64 = AtomicU64::new(0);
    static ALL_FREES: AtomicU64 = AtomicU64::new(0);
    static ALL_RUST: AtomicU64 = AtomicU64::new(0);

    fn note_allocation(size: usize) {
        ALL_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        ALL_BYTES.fetch_add(size as u64, Ordering::Relaxed);
        let _ = THREAD.try_with(|c| {
            let mut v = c.get();
            v.allocations += 1;
            v.bytes += size as u64;
            c.set(v);
        });
    }

    fn note_free() {
        ALL_FREES.fetch_add(1, Ordering::Relaxed);
        let _ = THREAD.try_with(|c| {
            let mut v = c.get();
            v.frees += 1;
            c.set(v);
        });
    }

    /// This thread's C-level counts so far.
    pub fn this_thread() -> Counts {
        THREAD.with(|c| c.get())
    }

    /// All threads' C-level counts so far.
    pub fn all_threads() -> Counts {
        Counts {
            allocations: ALL_ALLOCATIONS.load(Ordering::Relaxed),
            bytes: ALL_BYTES.load(Ordering::Relaxed),
            frees: ALL_FREES.load(Ordering::Relaxed),
        }
    }

    /// Rust-heap allocations so far: this thread's, all threads'.
    pub fn rust() -> (u64, u64) {
        (
            THREAD_RUST.with(|c| c.get()),
            ALL_RUST.load(Ordering::Relaxed),
        )
    }

    pub fn note_rust(_size: usize) {
        ALL_RUST.fetch_add(1, Ordering::Relaxed);
        let _ = THREAD_RUST.try_with(|c| c.set(c.get() + 1));
    }

    /// # Safety
    /// The C `malloc` contract.
    #[no_mangle]
    pub unsafe extern "C" fn malloc(size: usize) -> *mut c_void {
        note_allocation(size);
        unsafe { __libc_malloc(size) }
    }

    /// # Safety
    /// The C `free` contract.
    #[no_mangle]
    pub unsafe extern "C" fn free(p: *mut c_void) {
        if !p.is_null() {
            note_free();
        }
        unsafe { __libc_free(p) }
    }

    /// # Safety
    /// The C `calloc` contract.
    #[no_mangle]
    pub unsafe extern "C" fn calloc(n: usize, size: usize) -> *mut c_void {
        note_allocation(n.saturating_mul(size));
        unsafe { __libc_calloc(n, size) }
    }

    /// # Safety
    /// The C `realloc` contract. Counted as an allocation (and a free of the
    /// old block when there was one).
    #[no_mangle]
    pub unsafe extern "C" fn realloc(p: *mut c_void, size: usize) -> *mut c_void {
        note_allocation(size);
        if !p.is_null() {
            note_free();
        }
        unsafe { __libc_realloc(p, size) }
    }

    /// # Safety
    /// The C `memalign` contract.
    #[no_mangle]
    pub unsafe extern "C" fn memalign(align: usize, size: usize) -> *mut c_void {
        note_allocation(size);
        unsafe { __libc_memalign(align, size) }
    }

    /// # Safety
    /// The C11 `aligned_alloc` contract.
    #[no_mangle]
    pub unsafe extern "C" fn aligned_alloc(align: usize, size: usize) -> *mut c_void {
        note_allocation(size);
        unsafe { __libc_memalign(align, size) }
    }

    /// # Safety
    /// The POSIX `posix_memalign` contract.
    #[no_mangle]
    pub unsafe extern "C" fn posix_memalign(
        out: *mut *mut c_void,
        align: usize,
        size: usize,
    ) -> c_int {
        const EINVAL: c_int = 22;
        const ENOMEM: c_int = 12;
        if !align.is_power_of_two() || align % std::mem::size_of::<*mut c_void>() != 0 {
            return EINVAL;
        }
        note_allocation(size);
        let p = unsafe { __libc_memalign(align, size) };
        if p.is_null() {
            return ENOMEM;
        }
        unsafe { *out = p };
        0
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[path = "../benches/common/mod.rs"]
mod common;

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[global_allocator]
static GLOBAL: common::CountingAllocator = common::CountingAllocator {
    on_alloc: counted::note_rust,
};

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn main() {
    println!(
        "c_heap_allocations: needs Linux with glibc (malloc interposed via __libc_malloc); skipped"
    );
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn main() {
    run::main();
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod run {
    use super::common;
    use super::counted::{all_threads, rust, this_thread, Counts};
    use opencv::core::{Mat, Point2f, Rect, Vector};
    use opencv::objdetect::{self, ArucoDetector};
    use opencv::prelude::*;
    use vrparity::camera::GrayImage;
    use vrparity::ffi::*;
    use vrparity::synth::session::{Scenario, SimSession};
    use vrparity::vision::{estimate_pose, FrameProcessor, MarkerDetection};

    /// Counts of `f` on this thread.
    fn counted<T>(f: impl FnOnce() -> T) -> (T, Counts) {
        let before = this_thread();
        let out = f();
        (out, this_thread() - before)
    }

    #[derive(Default, Clone, Copy)]
    struct Tally {
        frames: u64,
        detect: Counts,
        poses: Counts,
        pose_calls: u64,
    }

    impl Tally {
        fn row(&self, label: &str) -> String {
            let n = self.frames.max(1) as f64;
            let calls = self.pose_calls.max(1) as f64;
            format!(
                "| {label} | {} | {:.1} ({:.1} KiB) | {:.1} ({:.2} KiB); {:.1} per call | {:.1} ({:.1} KiB) |",
                self.frames,
                self.detect.allocations as f64 / n,
                self.detect.bytes as f64 / 1024.0 / n,
                self.poses.allocations as f64 / n,
                self.poses.bytes as f64 / 1024.0 / n,
                self.poses.allocations as f64 / calls,
                (self.detect.allocations + self.poses.allocations) as f64 / n,
                (self.detect.bytes + self.poses.bytes) as f64 / 1024.0 / n,
            )
        }
    }

    fn frames_per_size() -> usize {
        std::env::var("C_ALLOC_FRAMES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(45)
    }

    fn render(width: u32, height: u32, frames: usize) -> (SimSession, Vec<GrayImage>) {
        let mut sim =
            SimSession::new(Scenario::Distractors, width, height, 7).expect("simulated session");
        let images = (0..frames)
            .map(|i| {
                let mut image = GrayImage::new(width, height);
                sim.render_frame(i, &mut image);
                image
            })
            .collect();
        (sim, images)
    }

    /// What the worker does per frame (`FrameProcessor::process_into`: the
    /// detector, then a pose for the table and head markers), on this
    /// thread, split; a warm-up pass first, then a counted pass over the
    /// same frames. Returns the table rows and the parts measured alone.
    fn one_thread(
        width: u32,
        height: u32,
        sim: &SimSession,
        images: &[GrayImage],
    ) -> (Vec<String>, String) {
        let table = sim.rig.config.table_marker;
        let head = sim.rig.config.head_marker;
        let intrinsics = sim.scene.intrinsics;
        let mut processor = FrameProcessor::new(
            vrparity::vision::Dictionary::AprilTag36h11,
            intrinsics,
            table,
            head,
        )
        .expect("frame processor");
        let mut detections: Vec<MarkerDetection> = Vec::with_capacity(64);
        let mut tracked = Tally::default();
        let mut full = Tally::default();
        let mut seen = [0u64; 2];
        for pass in 0..2 {
            processor.reset();
            for image in images {
                let before = processor.detector_mut().search_counts();
                let (r, detect) =
                    counted(|| processor.detector_mut().detect_into(image, &mut detections));
                r.expect("detect_into");
                let after = processor.detector_mut().search_counts();
                let mut poses = Counts::default();
                let mut calls = 0;
                for d in &detections {
                    let size = if d.id == table.id {
                        table.size_m
                    } else if d.id == head.id {
                        head.size_m
                    } else {
                        continue;
                    };
                    let (pose, c) = counted(|| estimate_pose(&d.corners_px, size, &intrinsics));
                    poses += c;
                    calls += 1;
                    if pass == 1 && pose.is_ok() {
                        seen[usize::from(d.id == head.id)] += 1;
                    }
                }
                if pass == 1 {
                    let t = if after.tracked_frames > before.tracked_frames {
                        &mut tracked
                    } else {
                        &mut full
                    };
                    t.frames += 1;
                    t.detect += detect;
                    t.poses += poses;
                    t.pose_calls += calls;
                }
            }
        }
        // Our own pose code is on the stack (geometry::ippe_square + LM).
        for (label, t) in [("tracked", &tracked), ("whole-frame", &full)] {
            assert_eq!(
                t.poses.allocations, 0,
                "{width}x{height} {label}: estimate_pose made {} C-level heap allocations in {} calls",
                t.poses.allocations, t.pose_calls
            );
        }
        assert!(
            seen[0] > 0 && seen[1] > 0,
            "{width}x{height}: the table or head marker was never posed ({seen:?})"
        );
        let rows = vec![
            tracked.row(&format!("{width}x{height} tracked")),
            full.row(&format!("{width}x{height} whole-frame search")),
        ];

        // The parts alone, on the last frame.
        let image = images.last().expect("frames");
        let (_, header) = counted(|| {
            let m = Mat::new_rows_cols_with_data::<u8>(height as i32, width as i32, &image.pixels)
                .expect("Mat over the frame");
            drop(m);
        });
        let mat = Mat::new_rows_cols_with_data::<u8>(height as i32, width as i32, &image.pixels)
            .expect("Mat over the frame");
        let (_, roi) = counted(|| {
            let r = Mat::roi(&mat, Rect::new(10, 10, 100, 100)).expect("roi");
            drop(r);
        });
        let dictionary = objdetect::get_predefined_dictionary(
            objdetect::PredefinedDictionaryType::DICT_APRILTAG_36h11,
        )
        .expect("dictionary");
        let mut corners: Vector<Vector<Point2f>> = Vector::new();
        let mut ids: Vector<i32> = Vector::new();
        let mut rejected: Vector<Vector<Point2f>> = Vector::new();
        let params = processor.detector_mut().opencv_parameters_mut().clone();
        let refine = objdetect::RefineParameters::new_def().expect("refine parameters");
        let detector = ArucoDetector::new(&dictionary, &params, refine).expect("detector");
        let mut detect_markers = Counts::default();
        for k in 0..2 {
            let (r, c) =
                counted(|| detector.detect_markers(&mat, &mut corners, &mut ids, &mut rejected));
            r.expect("detect_markers");
            if k == 1 {
                detect_markers = c;
            }
        }
        let parts = format!(
            "{width}x{height} parts: Mat::new_rows_cols_with_data + drop {} allocations ({} B); \
             Mat::roi + drop {} ({} B); ArucoDetector::detectMarkers alone on the whole frame \
             (the processor's parameters, warm) {} allocations ({:.1} KiB), {} frees; \
             {} markers, {} rejected",
            header.allocations,
            header.bytes,
            roi.allocations,
            roi.bytes,
            detect_markers.allocations,
            detect_markers.bytes as f64 / 1024.0,
            detect_markers.frees,
            ids.len(),
            rejected.len(),
        );
        (rows, parts)
    }

    /// The plugin's detection worker over the same frames, through the C ABI
    /// (GRAY8 top-down, not calibrating): C-level allocations per frame on
    /// the threads other than this one, after a warm-up pass.
    fn worker(width: u32, height: u32, sim: &SimSession, images: &[GrayImage]) {
        let ctx = common::configured_context(sim, None);
        let mut ts = 0i64;
        let feed = |image: &GrayImage, ts: &mut i64| {
            *ts += 33_333;
            let s = unsafe {
                vrp_feed_frame(
                    ctx,
                    image.pixels.as_ptr(),
                    width,
                    height,
                    width as i32,
                    VRP_PIXEL_FORMAT_GRAY8,
                    *ts,
                )
            };
            assert_eq!(s, VrpStatus::Ok);
            assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
        };
        for image in images {
            feed(image, &mut ts);
        }
        // A jump back in time: the worker forgets its tracks, as the
        // one-thread pass did (FrameProcessor::reset).
        ts = -1_000_000;
        let (all0, me0, rust0) = (all_threads(), this_thread(), rust());
        for image in images {
            feed(image, &mut ts);
        }
        let others = (all_threads() - all0) - (this_thread() - me0);
        let rust_others = (rust().1 - rust0.1) - (rust().0 - rust0.0);
        let n = images.len() as f64;
        println!(
            "{width}x{height} detection worker (vrp_feed_frame GRAY8, not calibrating): \
             {:.1} C-level allocations per frame ({:.1} KiB), {:.1} frees per frame; \
             of which Rust-heap {:.1}",
            others.allocations as f64 / n,
            others.bytes as f64 / 1024.0 / n,
            others.frees as f64 / n,
            rust_others as f64 / n,
        );
        unsafe { vrp_context_destroy(ctx) };
    }

    /// The game's threads: `vrp_feed_frame` (each format, 1280x720
    /// bottom-up) + 3 × `vrp_get_transform` on a calibrated context.
    fn game_threads() {
        let rig = common::calibrated_context();
        let ctx = rig.ctx;
        let mut ts = rig.next_timestamp_us;
        let mut pose = common::identity_pose();
        let mut generation = 0u64;
        for (name, format) in [
            ("RGBA32", VRP_PIXEL_FORMAT_RGBA32),
            ("BGRA32", VRP_PIXEL_FORMAT_BGRA32),
            ("GRAY8", VRP_PIXEL_FORMAT_GRAY8),
        ] {
            let frame = common::encode_bottom_up(&rig.grey, format);
            for _ in 0..3 {
                ts += 33_333;
                assert_eq!(
                    common::feed_bottom_up(ctx, &frame, format, ts),
                    VrpStatus::Ok
                );
                assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
            }
            let frames = 20;
            let mut caller = Counts::default();
            let (all0, me0) = (all_threads(), this_thread());
            for _ in 0..frames {
                ts += 33_333;
                let (fed, c) = counted(|| {
                    let fed = common::feed_bottom_up(ctx, &frame, format, ts);
                    for _ in 0..3 {
                        let s = unsafe { vrp_get_transform(ctx, &mut pose, &mut generation) };
                        assert_eq!(s, VrpStatus::Ok);
                    }
                    fed
                });
                assert_eq!(fed, VrpStatus::Ok);
                caller += c;
                assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
            }
            let others = (all_threads() - all0) - (this_thread() - me0);
            println!(
                "{name} 1280x720 Still: game's thread {} C-level allocations and {} frees in \
                 {frames} × (vrp_feed_frame + 3 vrp_get_transform); detection worker {:.1} per frame \
                 ({:.1} KiB)",
                caller.allocations,
                caller.frees,
                others.allocations as f64 / frames as f64,
                others.bytes as f64 / 1024.0 / frames as f64,
            );
            assert_eq!(
                caller.allocations, 0,
                "{name}: vrp_feed_frame/vrp_get_transform made C-level heap allocations after warm-up"
            );
        }
    }

    pub fn main() {
        // The hooks must see OpenCV's allocations, or every figure below is 0
        // for the wrong reason.
        let (_, c) =
            counted(|| Mat::new_rows_cols_with_default(8, 8, opencv::core::CV_8U, 0.into()));
        assert!(
            c.allocations > 0,
            "the malloc interposer did not see OpenCV allocate a Mat: symbols not interposed"
        );
        // As the plugin's worker: OpenCV's loops on the calling thread.
        vrparity::vision::set_opencv_threads(1).expect("cv::setNumThreads");
        let frames = frames_per_size();
        println!("C-level heap allocations per frame after warm-up, one thread, distractors scene, {frames} frames:");
        println!("| frames | n | Detector::detect_into (KiB) | estimate_pose × 2 markers (KiB) | total (KiB) |");
        println!("|---|---|---|---|---|");
        let mut sessions = Vec::new();
        let mut parts = Vec::new();
        for (w, h) in [(640, 480), (1280, 720)] {
            let (sim, images) = render(w, h, frames);
            let (rows, p) = one_thread(w, h, &sim, &images);
            for r in rows {
                println!("{r}");
            }
            parts.push(p);
            sessions.push((w, h, sim, images));
        }
        for p in parts {
            println!("{p}");
        }
        for (w, h, sim, images) in &sessions {
            worker(*w, *h, sim, images);
        }
        game_threads();
    }
}
