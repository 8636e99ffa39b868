//! The plugin's own camera through the ABI: `vrp_open_source`,
//! `vrp_close_source`, `vrp_source_status`. The source runs on a capture
//! thread owned by the context (`crate::camera::CaptureThread`); its frames
//! take the same path as `vrp_feed_frame`'s: grey conversion into a pooled
//! buffer, the recorder, the bounded queue, the detection worker.

use super::context::{Shared, VrpContext};
use super::status::{FfiError, VrpStatus};
use super::worker::{CameraSetup, QueuedFrame};
use crate::camera::{
    open_source, CaptureThread, SinkControl, SourceError, SourceSpec, SourceState,
};
use crate::vision::Dictionary;
use std::ffi::{c_char, CStr};
use std::sync::Arc;

/// `VrpSourceStatus::state`: no source is open.
pub const VRP_SOURCE_STATE_NONE: u32 = 0;
/// Delivering frames.
pub const VRP_SOURCE_STATE_STREAMING: u32 = 1;
/// The camera went away (unplugged); trying to open it again every 0.5 s.
pub const VRP_SOURCE_STATE_RECONNECTING: u32 = 2;
/// A file source ended normally.
pub const VRP_SOURCE_STATE_ENDED: u32 = 3;
/// Closed by `vrp_close_source` (never seen: closing forgets the source).
pub const VRP_SOURCE_STATE_STOPPED: u32 = 4;
/// The source failed and stopped (message in `VrpSourceStatus::message`).
pub const VRP_SOURCE_STATE_FAILED: u32 = 5;

/// The state of the context's own camera, from `vrp_source_status`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct VrpSourceStatus {
    /// `VRP_SOURCE_STATE_*`.
    pub state: u32,
    /// Frames the source delivered (each then goes the way of `vrp_feed_frame`).
    pub frames: u64,
    /// Times the camera went away.
    pub disconnects: u64,
    /// Frames dropped before the queue: no camera intrinsics known, or a size
    /// other than the camera's (the reason: `vrp_source_message`).
    pub frames_rejected: u64,
}

/// Frames of the source dropped before the queue, and why the last one was.
#[derive(Debug, Default)]
pub(crate) struct SourceRejections {
    count: u64,
    last: Option<String>,
}

fn source_error(e: SourceError) -> FfiError {
    let status = match &e {
        SourceError::Spec(_) => VrpStatus::InvalidArgument,
        SourceError::NotCompiled(_) => VrpStatus::NotSupported,
        SourceError::Open(_) | SourceError::Disconnected(_) | SourceError::Stream(_) => {
            VrpStatus::IoError
        }
    };
    FfiError::new(status, e.to_string())
}

/// The capture thread's sink: the source's frames into the frame queue.
fn feed(shared: &Shared, cached: &mut Option<Arc<CameraSetup>>, frame: &crate::camera::Frame<'_>) {
    let reject = |message: String| {
        let mut r = shared
            .source_rejections
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        r.count += 1;
        r.last = Some(message);
    };
    let context_camera = shared
        .camera
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    let camera = match (frame.intrinsics, context_camera) {
        // The source knows its intrinsics (RealSense, an intrinsics file): they
        // win, with the dictionary of the camera set by vrp_set_camera, if any.
        (Some(intrinsics), current) => {
            let dictionary = current.as_ref().map_or(Dictionary::default(), |c| c.dictionary);
            match current {
                Some(c) if c.intrinsics == intrinsics => c,
                _ => {
                    let setup = match cached {
                        Some(c) if c.intrinsics == intrinsics && c.dictionary == dictionary => {
                            c.clone()
                        }
                        _ => Arc::new(CameraSetup {
                            dictionary,
                            intrinsics,
                        }),
                    };
                    *cached = Some(setup.clone());
                    // As vrp_set_camera: refused while a recording froze another camera.
                    if let Err(e) = super::recorder::set_camera_shared(shared, setup.clone()) {
                        return reject(e.message);
                    }
                    setup
                }
            }
        }
        (None, Some(c)) => c,
        (None, None) => {
            return reject(
                "the source does not know its intrinsics: call vrp_set_camera or open it with ?intrinsics=<file>"
                    .into(),
            )
        }
    };
    let (cw, ch) = (camera.intrinsics.width, camera.intrinsics.height);
    if (frame.layout.width, frame.layout.height) != (cw, ch) {
        return reject(format!(
            "the source delivers {}x{} frames but the camera is {cw}x{ch}",
            frame.layout.width, frame.layout.height
        ));
    }
    let mut image = shared.frames.take_buffer();
    if let Err(m) = frame.to_gray(&mut image) {
        shared.frames.give_back(image);
        return reject(m);
    }
    shared.recorder.offer_frame(frame.timestamp_us, &image);
    shared.frames.push(QueuedFrame {
        image,
        timestamp_us: frame.timestamp_us,
        camera,
    });
}

/// Opens the context's own camera from a source string and starts reading it
/// on a capture thread the context owns: `realsense`, `realsense:<serial>`,
/// `recording:<path>`, `uvc:<index>`, `video:<path>`, with options
/// `?mode=1280x720@30&intrinsics=<file>&pace=realtime|max&clock=file|live`
/// (docs/cameras.md). Frames then go exactly as through `vrp_feed_frame`
/// (results: `vrp_get_detections`, `vrp_get_transform`; counters:
/// `vrp_frame_stats`), stamped on the `vrp_clock_us` clock (file sources: the
/// file's timeline unless `clock=live`). A source that reports its
/// intrinsics (RealSense, `intrinsics=`) sets the context's camera, keeping
/// the dictionary of `vrp_set_camera` (default APRILTAG_36h11); otherwise
/// `vrp_set_camera` must give them. An open source is closed first.
///
/// Errors: NULL_POINTER; INVALID_ARGUMENT for a malformed string (the message
/// says what is wrong); NOT_SUPPORTED when this build lacks the source's
/// feature ("RealSense support is not compiled in"); IO_ERROR when the camera
/// or file cannot be opened. Failures later (unplugging, the end of a file)
/// are reported by `vrp_source_status`; the calibration and its last result
/// are never touched by them.
///
/// # Safety
/// `ctx` must be NULL or a live context; `source` NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn vrp_open_source(ctx: *mut VrpContext, source: *const c_char) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_open_source", |c| {
        if source.is_null() {
            return Err(FfiError::new(VrpStatus::NullPointer, "source is NULL"));
        }
        // SAFETY: the caller guarantees a NUL-terminated string.
        let text = unsafe { CStr::from_ptr(source) }
            .to_str()
            .map_err(|_| FfiError::new(VrpStatus::InvalidArgument, "source is not valid UTF-8"))?;
        let spec = SourceSpec::parse(text).map_err(source_error)?;
        close(c);
        let opened = open_source(&spec).map_err(source_error)?;
        super::frames::ensure_worker(c)?;
        *c.shared
            .source_rejections
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = SourceRejections::default();
        let shared = c.shared.clone();
        let mut cached = None;
        let capture = CaptureThread::start(opened, move |frame, accel| {
            // The readings first: the frame's sample may complete a calibration
            // that checks the level with them.
            if !accel.is_empty() {
                // A non-finite batch is refused whole by the session; the
                // frame still goes on, and there is no caller to tell.
                let _ = super::api::feed_accel_core(&shared, accel);
            }
            feed(&shared, &mut cached, frame);
            SinkControl::Continue
        })
        .map_err(source_error)?;
        *c.source.lock().unwrap_or_else(|p| p.into_inner()) = Some(capture);
        Ok(())
    })
}

fn close(c: &VrpContext) {
    let capture = c.source.lock().unwrap_or_else(|p| p.into_inner()).take();
    if let Some(capture) = capture {
        capture.stop();
    }
}

/// Stops and forgets the context's own camera (joining its capture thread);
/// frames already queued are still processed. OK when none is open.
/// `vrp_context_destroy` closes it too.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_close_source(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_close_source", |c| {
        close(c);
        Ok(())
    })
}

/// The state of the context's own camera into `*out`: streaming,
/// reconnecting after an unplug, ended, failed, or none open. The message
/// that goes with it: `vrp_source_message`.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpSourceStatus`.
#[no_mangle]
pub unsafe extern "C" fn vrp_source_status(
    ctx: *mut VrpContext,
    out: *mut VrpSourceStatus,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_source_status", out, |c| {
        let rejected = c
            .shared
            .source_rejections
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .count;
        let mut status = VrpSourceStatus {
            state: VRP_SOURCE_STATE_NONE,
            frames: 0,
            disconnects: 0,
            frames_rejected: rejected,
        };
        if let Some(capture) = c.source.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            let s = capture.status();
            status.state = match s.state {
                SourceState::Streaming => VRP_SOURCE_STATE_STREAMING,
                SourceState::Reconnecting => VRP_SOURCE_STATE_RECONNECTING,
                SourceState::Ended => VRP_SOURCE_STATE_ENDED,
                SourceState::Stopped => VRP_SOURCE_STATE_STOPPED,
                SourceState::Failed => VRP_SOURCE_STATE_FAILED,
            };
            status.frames = s.frames;
            status.disconnects = s.disconnects;
        }
        Ok(status)
    })
}

/// The message of the context's own camera — the last event or error worth
/// telling (unplugged, reconnected, failed, why frames were rejected) — into
/// `buf` (`len` bytes, NUL-terminated UTF-8; empty if none), as
/// `vrp_last_error` copies: truncated on a character boundary with
/// BUFFER_TOO_SMALL if it does not fit; `*out_needed` (if not NULL) receives
/// the size needed, NUL included.
///
/// # Safety
/// `ctx` must be NULL or a live context; `buf` NULL (with `len` 0) or
/// writable for `len` bytes; `out_needed` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn vrp_source_message(
    ctx: *mut VrpContext,
    buf: *mut c_char,
    len: usize,
    out_needed: *mut usize,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_source_message", |c| {
        let capture_message = c
            .source
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .and_then(|capture| capture.status().message);
        let message = capture_message
            .or_else(|| {
                c.shared
                    .source_rejections
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .last
                    .clone()
            })
            .unwrap_or_default();
        // SAFETY: forwarded from the caller's guarantees.
        match unsafe { super::api::copy_message(&message, buf, len, out_needed) } {
            VrpStatus::Ok => Ok(()),
            status => Err(FfiError::new(
                status,
                format!("the source message needs {} bytes", message.len() + 1),
            )),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::{vrp_context_create, vrp_context_destroy, vrp_last_error};

    fn create() -> *mut VrpContext {
        let mut ctx = std::ptr::null_mut();
        assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
        ctx
    }

    fn last_error(ctx: *mut VrpContext) -> String {
        let mut buf = [0 as c_char; 512];
        unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), std::ptr::null_mut()) };
        unsafe { CStr::from_ptr(buf.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    }

    fn status(ctx: *mut VrpContext) -> VrpSourceStatus {
        let mut s = std::mem::MaybeUninit::<VrpSourceStatus>::uninit();
        assert_eq!(
            unsafe { vrp_source_status(ctx, s.as_mut_ptr()) },
            VrpStatus::Ok
        );
        unsafe { s.assume_init() }
    }

    #[test]
    fn bad_strings_missing_features_and_no_source_are_reported() {
        let ctx = create();
        assert_eq!(status(ctx).state, VRP_SOURCE_STATE_NONE);
        assert_eq!(unsafe { vrp_close_source(ctx) }, VrpStatus::Ok);
        assert_eq!(
            unsafe { vrp_open_source(ctx, std::ptr::null()) },
            VrpStatus::NullPointer
        );
        assert_eq!(
            unsafe { vrp_open_source(ctx, c"webcam:0".as_ptr()) },
            VrpStatus::InvalidArgument
        );
        assert!(
            last_error(ctx).contains("unknown source kind"),
            "{}",
            last_error(ctx)
        );
        #[cfg(not(feature = "realsense"))]
        {
            assert_eq!(
                unsafe { vrp_open_source(ctx, c"realsense".as_ptr()) },
                VrpStatus::NotSupported
            );
            assert!(last_error(ctx).contains("RealSense support is not compiled in"));
        }
        #[cfg(feature = "uvc")]
        {
            assert_eq!(
                unsafe { vrp_open_source(ctx, c"video:/nonexistent/a.avi".as_ptr()) },
                VrpStatus::IoError
            );
            assert!(last_error(ctx).contains("/nonexistent/a.avi"));
        }
        assert_eq!(status(ctx).state, VRP_SOURCE_STATE_NONE);
        unsafe { vrp_context_destroy(ctx) };
    }
}
