//! The exported frame functions: camera setup, `vrp_feed_frame`, and what the
//! detection worker (src/ffi/worker.rs) reports back.

use super::api::{check_out, read_in};
use super::context::VrpContext;
use super::status::{FfiError, VrpStatus};
use super::types::{
    pixel_format_from_raw, VrpCameraConfig, VrpDetection, VrpFrameStats, VrpPixelFormat,
    VrpRecordStats,
};
use super::worker::{self, CameraSetup, QueuedFrame};
use crate::calibration::CalibrationConfig;
use crate::camera::FrameLayout;
use crate::vision::Dictionary;
use std::sync::Arc;
use std::time::Duration;

fn check_marker_ids(dictionary: Dictionary, config: &CalibrationConfig) -> Result<(), FfiError> {
    for (what, id) in [
        ("table_marker_id", config.table_marker.id),
        ("head_marker_id", config.head_marker.id),
    ] {
        dictionary.check_id(id).map_err(|e| {
            FfiError::new(
                VrpStatus::InvalidConfig,
                format!("{what} {id} does not fit the camera's dictionary {dictionary}: {e}"),
            )
        })?;
    }
    Ok(())
}

/// For `vrp_set_config`: once a camera is set, the markers must be in its dictionary.
pub(crate) fn check_markers_in_camera_dictionary(
    c: &VrpContext,
    config: &CalibrationConfig,
) -> Result<(), FfiError> {
    let camera = c
        .shared
        .camera
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    match camera {
        Some(camera) => check_marker_ids(camera.dictionary, config),
        None => Ok(()),
    }
}

/// Starts the detection worker if it is not running (first frame, or it died).
pub(crate) fn ensure_worker(c: &VrpContext) -> Result<(), FfiError> {
    let mut slot = c.worker.lock().unwrap_or_else(|p| p.into_inner());
    if slot.as_ref().is_some_and(|h| !h.is_finished()) {
        return Ok(());
    }
    if let Some(old) = slot.take() {
        // It already finished: joining does not wait.
        let _ = old.join();
    }
    let shared = c.shared.clone();
    let handle = std::thread::Builder::new()
        .name("vrparity-detect".into())
        .spawn(move || worker::run(shared))
        .map_err(|e| {
            FfiError::new(
                VrpStatus::Internal,
                format!("cannot start the detection worker thread: {e}"),
            )
        })?;
    *slot = Some(handle);
    Ok(())
}

/// Sets the camera whose frames `vrp_feed_frame` will receive: its size,
/// OpenCV intrinsics and distortion, and the marker dictionary. Checked:
/// INVALID_ARGUMENT names the bad field (`camera.fx`, `camera.dictionary`,
/// ...; NOT_FINITE for NaN/Inf), INVALID_CONFIG if the configuration's marker
/// ids are not in the dictionary. Frames already queued are still processed
/// with the camera they were fed with; later frames must have the new size.
/// The camera may be changed at any time, but changing it while a calibration
/// is collecting mixes observations of two cameras. While recording
/// (`vrp_record_start`) a different camera is refused with BUSY.
///
/// # Safety
/// `ctx` must be NULL or a live context; `camera` NULL or a readable `VrpCameraConfig`.
#[no_mangle]
pub unsafe extern "C" fn vrp_set_camera(
    ctx: *mut VrpContext,
    camera: *const VrpCameraConfig,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_set_camera", |c| {
        let (dictionary, intrinsics) = unsafe { read_in(camera, "camera") }?.to_core()?;
        check_marker_ids(dictionary, c.session().config())?;
        let setup = Arc::new(CameraSetup {
            dictionary,
            intrinsics,
        });
        super::recorder::set_camera(c, setup)
    })
}

/// Hands one camera frame, exposed at `timestamp_us` (`vrp_clock_us` clock),
/// to the detection worker. This call only converts the pixels to grey (BT.601
/// luma, alpha ignored) into a pooled buffer and queues it; it never waits for
/// detection. Detection, marker poses and the calibration feed (as
/// `vrp_feed_observation` would, for frames showing both markers once each)
/// run on the context's worker thread, started by the first frame. At most 2
/// frames wait: when full, the oldest waiting frame is dropped and counted
/// (`vrp_frame_stats`). Results: `vrp_get_detections`, `vrp_get_transform`.
///
/// Memory layout: `pixels` points at the frame's LOWEST address. Each row is
/// `width` pixels of `format` (`VRP_PIXEL_FORMAT_*`); consecutive rows in
/// memory start `|stride_bytes|` apart (at least `width * bytes per pixel`;
/// padding is ignored). `stride_bytes > 0`: the first row in memory is the
/// image's top row (top-down, most camera APIs). `stride_bytes < 0`: the first
/// row in memory is the image's BOTTOM row (bottom-up, as Unity's
/// `Texture2D.GetPixels32`/`GetRawTextureData` give it: pass
/// `-(width * 4)` with `VRP_PIXEL_FORMAT_RGBA32`). Either way the call reads
/// `(height - 1) * |stride_bytes| + width * bytes per pixel` bytes from
/// `pixels`, and `pixels` may be freed or reused as soon as it returns.
///
/// Errors (nothing queued, nothing counted): NULL_POINTER for NULL `pixels`;
/// INVALID_ARGUMENT for an unknown `format`, `width` or `height` 0, a stride
/// smaller than a row, a frame too large to address, or a size other than the
/// camera's; CAMERA_NOT_SET before `vrp_set_camera`. The last error names the
/// argument.
///
/// # Safety
/// `ctx` must be NULL or a live context; `pixels` NULL or readable for the
/// byte count above.
#[no_mangle]
pub unsafe extern "C" fn vrp_feed_frame(
    ctx: *mut VrpContext,
    pixels: *const u8,
    width: u32,
    height: u32,
    stride_bytes: i32,
    format: VrpPixelFormat,
    timestamp_us: i64,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_feed_frame", |c| {
        if pixels.is_null() {
            return Err(FfiError::new(VrpStatus::NullPointer, "pixels is NULL"));
        }
        let layout = FrameLayout {
            width,
            height,
            stride_bytes: stride_bytes.into(),
            format: pixel_format_from_raw(format)?,
        };
        let len = layout
            .byte_len()
            .map_err(|m| FfiError::new(VrpStatus::InvalidArgument, m))?;
        let camera = c
            .shared
            .camera
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
            .ok_or_else(|| {
                FfiError::new(
                    VrpStatus::CameraNotSet,
                    "no camera is set: call vrp_set_camera before feeding frames",
                )
            })?;
        let (cw, ch) = (camera.intrinsics.width, camera.intrinsics.height);
        if (width, height) != (cw, ch) {
            return Err(FfiError::new(
                VrpStatus::InvalidArgument,
                format!(
                    "width x height {width}x{height} does not match the camera's {cw}x{ch} (vrp_set_camera)"
                ),
            ));
        }
        ensure_worker(c)?;
        // SAFETY: the caller guarantees `len` readable bytes (see above); len
        // fits in isize (checked by byte_len).
        let data = unsafe { std::slice::from_raw_parts(pixels, len) };
        let mut image = c.shared.frames.take_buffer();
        if let Err(m) = image.convert_from(&layout, data) {
            c.shared.frames.give_back(image);
            return Err(FfiError::new(VrpStatus::Internal, m));
        }
        c.shared.recorder.offer_frame(timestamp_us, &image);
        c.shared.frames.push(QueuedFrame {
            image,
            timestamp_us,
            camera,
        });
        Ok(())
    })
}

/// Copies the markers detected in the most recently processed frame (all
/// decoded ids, with poses for the table and head markers) into `out`, at most
/// `capacity` of them. `*out_count` receives the number detected; if it
/// exceeds `capacity` the first `capacity` are copied and BUFFER_TOO_SMALL
/// returned. `*out_timestamp_us` (if not NULL) receives the frame's
/// timestamp. `out` may be NULL only when `capacity` is 0. NO_RESULT (with
/// `*out_count` = 0) before the worker processed any frame. A short lock held
/// only by the copy: fine to call every VR frame.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or writable for `capacity`
/// `VrpDetection`s; `out_count` NULL or writable; `out_timestamp_us` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn vrp_get_detections(
    ctx: *mut VrpContext,
    out: *mut VrpDetection,
    capacity: usize,
    out_count: *mut usize,
    out_timestamp_us: *mut i64,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_get_detections", |c| {
        check_out(out_count, "out_count")?;
        if capacity != 0 {
            check_out(out, "out")?;
        }
        if !out_timestamp_us.is_null() {
            check_out(out_timestamp_us, "out_timestamp_us")?;
        }
        let snapshot = c
            .shared
            .detections
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        let Some(timestamp_us) = snapshot.timestamp_us else {
            drop(snapshot);
            unsafe { out_count.write(0) };
            return Err(FfiError::new(
                VrpStatus::NoResult,
                "no frame has been processed yet",
            ));
        };
        let n = snapshot.markers.len();
        let copied = n.min(capacity);
        if copied > 0 {
            // SAFETY: out is writable for capacity >= copied elements (caller contract).
            unsafe { std::ptr::copy_nonoverlapping(snapshot.markers.as_ptr(), out, copied) };
        }
        drop(snapshot);
        unsafe { out_count.write(n) };
        if !out_timestamp_us.is_null() {
            unsafe { out_timestamp_us.write(timestamp_us) };
        }
        if n > capacity {
            return Err(FfiError::new(
                VrpStatus::BufferTooSmall,
                format!("{n} markers detected but capacity is {capacity}"),
            ));
        }
        Ok(())
    })
}

/// The frame pipeline's counters (received, processed, dropped, errors,
/// pending) and the outcome of the last processed frame.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpFrameStats`.
#[no_mangle]
pub unsafe extern "C" fn vrp_frame_stats(
    ctx: *mut VrpContext,
    out: *mut VrpFrameStats,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_frame_stats", out, |c| Ok(c.shared.frames.stats()))
}

/// BLOCKS until every frame fed so far was processed or dropped (nothing
/// queued or in progress), or `timeout_ms` elapsed: then TIMEOUT. Meant for
/// tests, tools and shutdown; never call it on Unity's main thread in a hot
/// path (detection of a frame takes milliseconds). OK at once if no frame is
/// pending. Frames fed by other threads meanwhile extend the wait.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_flush(ctx: *mut VrpContext, timeout_ms: u32) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_flush", |c| {
        if c.shared
            .frames
            .flush(Duration::from_millis(timeout_ms.into()))
        {
            Ok(())
        } else {
            Err(FfiError::new(
                VrpStatus::Timeout,
                format!("frames were still pending after {timeout_ms} ms"),
            ))
        }
    })
}

/// Starts recording everything fed to the context into the folder
/// `folder_utf8` (created if missing; it must not already hold a session), in
/// the recorded-session format of DESIGN.md section 7 that `vrparity replay`
/// reads: `session.json` (the camera and the configuration's markers and
/// their poses, as they are now), `frames/NNNNNN.png` (each frame given to
/// `vrp_feed_frame`, as the grey image detection sees, after conversion and
/// row-order correction; also frames the detection queue later dropped),
/// `frames.csv` and `vr_poses.csv` (each VR pose `vrp_feed_vr_pose` accepted).
/// Observations fed directly (`vrp_feed_observation*`) are NOT recorded: a
/// session holds frames, not marker poses.
///
/// A writer thread encodes and writes in the background; the feeding calls
/// only copy the frame into a bounded queue and never wait for the disk. When
/// the queue is full the frame (or pose) is dropped and counted
/// (`vrp_record_stats`). While recording, `vrp_set_camera` with another camera
/// and configuration changes of the markers or their poses are refused (BUSY),
/// so that `session.json` stays true. The CSV files are only written by
/// `vrp_record_stop` (or `vrp_context_destroy`, which finishes a running
/// recording).
///
/// Errors: CAMERA_NOT_SET before `vrp_set_camera`; BUSY if already
/// recording; INVALID_ARGUMENT for a path that is not UTF-8, empty, or a
/// folder holding a session already; IO_ERROR naming the folder if it cannot
/// be created or written.
///
/// # Safety
/// `ctx` must be NULL or a live context; `folder_utf8` NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn vrp_record_start(
    ctx: *mut VrpContext,
    folder_utf8: *const std::ffi::c_char,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_record_start", |c| {
        let folder = unsafe { super::api::read_path(folder_utf8, "folder_utf8") }?;
        super::recorder::start(c, &folder)
    })
}

/// Stops the recording: BLOCKS until the writer has written every queued
/// frame and pose and the CSV files (written atomically), then joins it. OK
/// if no recording runs. IO_ERROR (message naming the file) if anything could
/// not be written; the session folder then holds what was written. The
/// counters stay readable with `vrp_record_stats`.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_record_stop(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_record_stop", |c| super::recorder::stop(c))
}

/// The recording's counters (see `VrpRecordStats`).
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpRecordStats`.
#[no_mangle]
pub unsafe extern "C" fn vrp_record_stats(
    ctx: *mut VrpContext,
    out: *mut VrpRecordStats,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_record_stats", out, |c| {
        Ok(c.shared.recorder.stats())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::api::{vrp_context_create, vrp_context_destroy, vrp_last_error};
    use crate::ffi::types::{VRP_DICTIONARY_APRILTAG_36H11, VRP_PIXEL_FORMAT_GRAY8};
    use std::ptr::null_mut;
    use std::sync::atomic::Ordering;

    const W: u32 = 64;
    const H: u32 = 48;

    fn context() -> *mut VrpContext {
        let mut ctx = null_mut();
        assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
        let camera = VrpCameraConfig {
            width: W,
            height: H,
            fx: 50.0,
            fy: 50.0,
            cx: 31.5,
            cy: 23.5,
            distortion: [0.0; 5],
            dictionary: VRP_DICTIONARY_APRILTAG_36H11,
        };
        assert_eq!(unsafe { vrp_set_camera(ctx, &camera) }, VrpStatus::Ok);
        ctx
    }

    fn feed(ctx: *mut VrpContext, pixels: &[u8], timestamp_us: i64) -> VrpStatus {
        unsafe {
            vrp_feed_frame(
                ctx,
                pixels.as_ptr(),
                W,
                H,
                W as i32,
                VRP_PIXEL_FORMAT_GRAY8,
                timestamp_us,
            )
        }
    }

    fn stats(ctx: *mut VrpContext) -> VrpFrameStats {
        let mut s = std::mem::MaybeUninit::<VrpFrameStats>::uninit();
        assert_eq!(
            unsafe { vrp_frame_stats(ctx, s.as_mut_ptr()) },
            VrpStatus::Ok
        );
        unsafe { s.assume_init() }
    }

    fn message(ctx: *mut VrpContext) -> String {
        let mut buf = [0 as std::ffi::c_char; 256];
        unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), null_mut()) };
        unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_full_queue_drops_the_oldest_frames_and_keeps_the_newest() {
        let ctx = context();
        let c = unsafe { &*ctx };
        let pixels = vec![128u8; (W * H) as usize];
        let gate = c.shared.hooks.gate.lock().unwrap();
        for t in 0..10 {
            assert_eq!(feed(ctx, &pixels, t), VrpStatus::Ok);
        }
        // The worker holds at most one frame (paused at the gate); the queue the newest two.
        let s = stats(ctx);
        assert_eq!(s.frames_received, 10);
        assert!(s.frames_dropped == 7 || s.frames_dropped == 8, "{s:?}");
        assert_eq!(s.frames_processed, 0);
        assert_eq!(s.frames_dropped + s.frames_pending as u64, 10);
        assert_eq!(unsafe { vrp_flush(ctx, 0) }, VrpStatus::Timeout);
        assert!(message(ctx).contains("still pending"));
        drop(gate);
        assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
        let s = stats(ctx);
        assert_eq!(s.frames_processed + s.frames_dropped, 10);
        assert_eq!((s.frames_pending, s.detection_errors), (0, 0));
        let mut n = 1usize;
        let mut ts = -1i64;
        let status = unsafe { vrp_get_detections(ctx, null_mut(), 0, &mut n, &mut ts) };
        assert_eq!((status, n, ts), (VrpStatus::Ok, 0, 9));
        // After warm-up every buffer comes from the pool.
        let pooled = c.shared.frames.take_buffer();
        assert_eq!(pooled.pixels.capacity(), (W * H) as usize);
        unsafe { vrp_context_destroy(ctx) };
    }

    #[test]
    fn a_panic_in_the_worker_is_reported_and_the_worker_goes_on() {
        let ctx = context();
        let c = unsafe { &*ctx };
        let pixels = vec![0u8; (W * H) as usize];
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        c.shared
            .hooks
            .panic_next_frame
            .store(true, Ordering::Relaxed);
        assert_eq!(feed(ctx, &pixels, 1), VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
        std::panic::set_hook(hook);
        let s = stats(ctx);
        assert_eq!((s.frames_processed, s.detection_errors), (1, 1));
        assert_eq!(s.last_worker_status, VrpStatus::Panic);
        assert_eq!(
            message(ctx),
            "detection worker panicked: test-only panic in the detection worker"
        );
        assert_eq!(feed(ctx, &pixels, 2), VrpStatus::Ok);
        assert_eq!(unsafe { vrp_flush(ctx, 60_000) }, VrpStatus::Ok);
        let s = stats(ctx);
        assert_eq!((s.frames_processed, s.detection_errors), (2, 1));
        assert_eq!(s.last_worker_status, VrpStatus::Ok);
        unsafe { vrp_context_destroy(ctx) };
    }

    #[test]
    fn destroy_stops_a_busy_worker() {
        let ctx = context();
        let c = unsafe { &*ctx };
        let pixels = vec![0u8; (W * H) as usize];
        let gate = c.shared.hooks.gate.lock().unwrap();
        for t in 0..3 {
            assert_eq!(feed(ctx, &pixels, t), VrpStatus::Ok);
        }
        let shared = c.shared.clone();
        drop(gate);
        unsafe { vrp_context_destroy(ctx) };
        // The worker was joined: only this test's reference to the state is left.
        assert_eq!(Arc::strong_count(&shared), 1);
    }
}
