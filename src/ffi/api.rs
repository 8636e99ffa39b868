//! The exported `extern "C"` functions. Each one: panic boundary, NULL checks,
//! conversion, one call into the core, conversion back.

use super::context::{Published, VrpContext};
use super::status::{FfiError, VrpStatus};
use super::types::{
    VrpAccelSample, VrpConfig, VrpCvPose, VrpPose, VrpResult, VrpSessionSettings, VrpStatusDetails,
    VrpStatusInfo,
};
use super::VRP_ABI_VERSION;
use crate::calibration::{
    CalibrationConfig, CalibrationResult, CalibrationSession, SavedCalibration, SessionState,
};
use crate::geometry::Pose;
use std::ffi::{c_char, CStr};
use std::path::PathBuf;
use std::sync::MutexGuard;

fn null_pointer(name: &str) -> FfiError {
    FfiError::new(
        VrpStatus::NullPointer,
        format!("{name} is NULL or misaligned"),
    )
}

/// Reads a `Copy` input struct. Every field type of the ABI's input structs
/// accepts any bit pattern, so reading never creates an invalid Rust value.
pub(crate) unsafe fn read_in<T: Copy>(p: *const T, name: &str) -> Result<T, FfiError> {
    if p.is_null() || !p.is_aligned() {
        return Err(null_pointer(name));
    }
    Ok(unsafe { p.read() })
}

/// Checks an output pointer before any work is done, so a call either fails
/// without side effects or writes its outputs.
pub(crate) fn check_out<T>(p: *mut T, name: &str) -> Result<(), FfiError> {
    if p.is_null() || !p.is_aligned() {
        return Err(null_pointer(name));
    }
    Ok(())
}

/// Copies `message` NUL-terminated into `buf` (`len` bytes). Truncates on a
/// UTF-8 character boundary and returns BUFFER_TOO_SMALL if it does not fit.
pub(crate) unsafe fn copy_message(
    message: &str,
    buf: *mut c_char,
    len: usize,
    out_needed: *mut usize,
) -> VrpStatus {
    if (buf.is_null() && len != 0) || (!out_needed.is_null() && !out_needed.is_aligned()) {
        return VrpStatus::NullPointer;
    }
    let needed = message.len() + 1;
    if !out_needed.is_null() {
        unsafe { out_needed.write(needed) };
    }
    if len == 0 {
        return if needed > len {
            VrpStatus::BufferTooSmall
        } else {
            VrpStatus::Ok
        };
    }
    let mut n = message.len().min(len - 1);
    while !message.is_char_boundary(n) {
        n -= 1;
    }
    unsafe {
        std::ptr::copy_nonoverlapping(message.as_ptr(), buf.cast::<u8>(), n);
        buf.add(n).write(0);
    }
    if n < message.len() {
        VrpStatus::BufferTooSmall
    } else {
        VrpStatus::Ok
    }
}

/// The ABI version this library implements (`VRP_ABI_VERSION` of the header it
/// was built with). A host should refuse to run on a mismatch.
#[no_mangle]
pub extern "C" fn vrp_abi_version() -> u32 {
    ffi_boundary_no_context!("vrp_abi_version", VRP_ABI_VERSION)
}

/// The library version, e.g. "vrparity 0.1.0": a static NUL-terminated string,
/// never freed by the caller.
#[no_mangle]
pub extern "C" fn vrp_version_string() -> *const c_char {
    const VERSION: &CStr = match CStr::from_bytes_with_nul(
        concat!("vrparity ", env!("CARGO_PKG_VERSION"), "\0").as_bytes(),
    ) {
        Ok(s) => s,
        Err(_) => c"vrparity",
    };
    ffi_boundary_no_context!("vrp_version_string", VERSION.as_ptr())
}

/// The plugin's monotonic clock, microseconds since its first use in this
/// process. One clock for the whole process: stamp VR poses and observations
/// with it so they can be paired.
#[no_mangle]
pub extern "C" fn vrp_clock_us() -> i64 {
    // The clock the plugin's own cameras stamp their frames on, too.
    ffi_boundary_no_context!("vrp_clock_us", crate::camera::clock::now_us())
}

/// The name of a status code, e.g. "VRP_STATUS_NOT_FINITE"; "VRP_STATUS_UNKNOWN"
/// for a value that is not a status. A static string, never NULL.
#[no_mangle]
pub extern "C" fn vrp_status_name(status: u32) -> *const c_char {
    ffi_boundary_no_context!(
        "vrp_status_name",
        VrpStatus::from_raw(status)
            .map_or(c"VRP_STATUS_UNKNOWN", VrpStatus::name)
            .as_ptr()
    )
}

/// Creates a context with the default configuration (see `vrp_config_default`)
/// and stores it in `*out`. Release it with `vrp_context_destroy`.
///
/// # Safety
/// `out` must be NULL or point to writable storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn vrp_context_create(out: *mut *mut VrpContext) -> VrpStatus {
    ffi_boundary_no_context!("vrp_context_create", {
        if out.is_null() || !out.is_aligned() {
            return VrpStatus::NullPointer;
        }
        unsafe { out.write(Box::into_raw(VrpContext::new_boxed())) };
        VrpStatus::Ok
    })
}

/// Destroys a context. NULL is accepted and ignored. Returns within about
/// 50 ms whatever is in flight: a frame still in detection then finishes on
/// the worker thread, which exits right after it (call `vrp_flush` first if
/// the library is to be unloaded at once).
///
/// # Safety
/// `ctx` must be NULL or a context from `vrp_context_create` that was not yet
/// destroyed, and no other call may be using it (or use it afterwards).
#[no_mangle]
pub unsafe extern "C" fn vrp_context_destroy(ctx: *mut VrpContext) {
    // No context pointer for the boundary: the context is going away.
    ffi_boundary_no_context!("vrp_context_destroy", {
        if !ctx.is_null() {
            drop(unsafe { Box::from_raw(ctx) });
        }
    })
}

/// Fills `*out` with the default configuration: table marker id 0 of 0.15 m
/// at the world origin, head marker id 1 of 0.08 m 3 cm above and 7 cm in
/// front of the eyes facing forward, `VRP_METHOD_WORLD_YAW`, 30 samples.
///
/// # Safety
/// `out` must be NULL or point to a writable `VrpConfig`.
#[no_mangle]
pub unsafe extern "C" fn vrp_config_default(out: *mut VrpConfig) -> VrpStatus {
    ffi_boundary_no_context!("vrp_config_default", {
        if check_out(out, "out").is_err() {
            return VrpStatus::NullPointer;
        }
        unsafe { out.write(VrpConfig::from_core(&CalibrationConfig::default())) };
        VrpStatus::Ok
    })
}

/// Copies the context's current configuration into `*out`.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpConfig`.
#[no_mangle]
pub unsafe extern "C" fn vrp_get_config(ctx: *mut VrpContext, out: *mut VrpConfig) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_get_config", out, |c| {
        Ok(VrpConfig::from_core(c.session().config()))
    })
}

/// Replaces the configuration; the session settings (`vrp_set_session_settings`)
/// are kept. Poses are checked (NOT_FINITE, NOT_UNIT_QUATERNION), then the
/// whole configuration (INVALID_CONFIG, e.g. equal marker ids, a non-positive
/// size, a zero sample count or, once `vrp_set_camera` was called, a marker id
/// outside its dictionary; INVALID_ARGUMENT for an unknown method). BUSY while
/// a calibration is collecting, and while recording (`vrp_record_start`) if
/// the markers or their poses change. On any error the old configuration stays.
///
/// # Safety
/// `ctx` must be NULL or a live context; `config` NULL or a readable `VrpConfig`.
#[no_mangle]
pub unsafe extern "C" fn vrp_set_config(
    ctx: *mut VrpContext,
    config: *const VrpConfig,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_set_config", |c| {
        let config = unsafe { read_in(config, "config") }?;
        // Checked first against the defaults for a clear message; the camera's
        // dictionary only concerns the marker ids, which do not depend on the base.
        let checked = config.to_core(&CalibrationConfig::default())?;
        checked.validate()?;
        super::frames::check_markers_in_camera_dictionary(c, &checked)?;
        let mut session = c.session();
        let merged = config.to_core(session.config())?;
        let merged = super::recorder::check_config_change(c, merged)?;
        session.set_config(merged)?;
        Ok(())
    })
}

/// Fills `*out` with the default session settings (the values documented in
/// `VrpSessionSettings`).
///
/// # Safety
/// `out` must be NULL or point to a writable `VrpSessionSettings`.
#[no_mangle]
pub unsafe extern "C" fn vrp_session_settings_default(out: *mut VrpSessionSettings) -> VrpStatus {
    ffi_boundary_no_context!("vrp_session_settings_default", {
        if check_out(out, "out").is_err() {
            return VrpStatus::NullPointer;
        }
        let settings = VrpSessionSettings::from_core(&CalibrationConfig::default());
        unsafe { out.write(settings) };
        VrpStatus::Ok
    })
}

/// Copies the context's current session settings into `*out`.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpSessionSettings`.
#[no_mangle]
pub unsafe extern "C" fn vrp_get_session_settings(
    ctx: *mut VrpContext,
    out: *mut VrpSessionSettings,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_get_session_settings", out, |c| {
        Ok(VrpSessionSettings::from_core(c.session().config()))
    })
}

/// Replaces the session settings (gating, convergence, camera latency); the
/// configuration (`vrp_set_config`) is kept. NOT_FINITE for NaN/Inf,
/// INVALID_ARGUMENT for `reject_ambiguous` other than 0 or 1, INVALID_CONFIG
/// naming the field for a value out of range (a threshold negative or beyond
/// its physical range, docs/reliability.md; `min_samples` 0, `timeout_us` not
/// positive or over a day, `camera_latency_us` outside 0 to 2 s). BUSY while a calibration is collecting. On any error the old settings stay.
///
/// # Safety
/// `ctx` must be NULL or a live context; `settings` NULL or a readable `VrpSessionSettings`.
#[no_mangle]
pub unsafe extern "C" fn vrp_set_session_settings(
    ctx: *mut VrpContext,
    settings: *const VrpSessionSettings,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_set_session_settings", |c| {
        let settings = unsafe { read_in(settings, "settings") }?;
        let mut session = c.session();
        let merged = settings.to_core(session.config())?;
        session.set_config(merged)?;
        Ok(())
    })
}

/// Feeds the VR tracking state at `timestamp_us` (on the `vrp_clock_us` clock):
/// the rig's current pose in the world and the centre eye's pose in the rig
/// (Unity: the XR origin's pose and the main camera's local pose). Call it every
/// VR frame, from any thread, with non-decreasing timestamps (INVALID_ARGUMENT
/// otherwise). Observations are paired with the VR pose interpolated at their
/// own timestamp, so an observation waits for a VR pose at or after it: this
/// call may complete (and publish) a calibration, or report CALIBRATION_FAILED.
///
/// # Safety
/// `ctx` must be NULL or a live context; the poses NULL or readable `VrpPose`s.
#[no_mangle]
pub unsafe extern "C" fn vrp_feed_vr_pose(
    ctx: *mut VrpContext,
    timestamp_us: i64,
    world_from_rig: *const VrpPose,
    rig_from_center_eye: *const VrpPose,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_feed_vr_pose", |c| {
        let world_from_rig = unsafe { read_in(world_from_rig, "world_from_rig") }?;
        let rig_from_center_eye = unsafe { read_in(rig_from_center_eye, "rig_from_center_eye") }?;
        let world_from_rig = world_from_rig.to_core("world_from_rig")?;
        let rig_from_center_eye = rig_from_center_eye.to_core("rig_from_center_eye")?;
        // The head-offset procedure takes the head in the tracking space (the rig
        // may be moved by a calibration meanwhile; the room does not move).
        c.shared
            .head_offset()
            .feed_head_pose(crate::calibration::head_offset::HeadPose {
                timestamp_us,
                rig_from_center_eye,
            })
            .map_err(|e| FfiError::new(VrpStatus::InvalidArgument, e.to_string()))?;
        let mut session = c.session();
        let before = session.state();
        let completed = session.feed_vr_pose(timestamp_us, world_from_rig, rig_from_center_eye)?;
        c.shared.recorder.offer_vr_pose(crate::calibration::VrPose {
            timestamp_us,
            world_from_rig,
            rig_from_center_eye,
        });
        finish_feed(c, &session, before, completed)
    })
}

/// Publishes a calibration completed by a feed call, or reports one that failed
/// during it. Either feed call can complete a calibration: the session holds
/// observations until a VR pose at or after their timestamp arrives.
fn finish_feed(
    c: &VrpContext,
    session: &MutexGuard<'_, CalibrationSession>,
    state_before: SessionState,
    completed: Option<CalibrationResult>,
) -> Result<(), FfiError> {
    super::worker::publish_completed(&c.shared, session, state_before, completed)
}

fn feed_observation_core(
    c: &VrpContext,
    timestamp_us: i64,
    camera_from_table_marker: Pose,
    camera_from_head_marker: Pose,
) -> Result<(), FfiError> {
    let mut session = c.session();
    let before = session.state();
    let completed = session.feed_observation(
        timestamp_us,
        camera_from_table_marker,
        camera_from_head_marker,
    )?;
    finish_feed(c, &session, before, completed)
}

/// Feeds one camera observation of both markers, taken at `timestamp_us`
/// (`vrp_clock_us` clock, the moment of exposure), in Unity convention: the
/// `camera_from_*` poses of the markers' Unity frames (DESIGN.md section 1). Ignored
/// (but counted) unless a calibration is collecting. It becomes a sample once
/// a VR pose at or after its timestamp has been fed (observations outside the
/// fed VR poses' span count as `samples_without_vr_pose`). The call that
/// completes a calibration publishes its result (see `vrp_get_transform`), or
/// returns CALIBRATION_FAILED if it failed (reason: `vrp_calibration_failure`).
///
/// # Safety
/// `ctx` must be NULL or a live context; the poses NULL or readable `VrpPose`s.
#[no_mangle]
pub unsafe extern "C" fn vrp_feed_observation(
    ctx: *mut VrpContext,
    timestamp_us: i64,
    camera_from_table_marker: *const VrpPose,
    camera_from_head_marker: *const VrpPose,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_feed_observation", |c| {
        let table = unsafe { read_in(camera_from_table_marker, "camera_from_table_marker") }?;
        let head = unsafe { read_in(camera_from_head_marker, "camera_from_head_marker") }?;
        let table = table.to_core("camera_from_table_marker")?;
        let head = head.to_core("camera_from_head_marker")?;
        feed_observation_core(c, timestamp_us, table, head)
    })
}

/// `vrp_feed_observation` with the marker poses exactly as OpenCV gives them
/// (`rvec`/`tvec` of `solvePnP` in OpenCV's camera and marker conventions);
/// they are converted to Unity convention here. NOT_FINITE for NaN/Inf.
///
/// # Safety
/// `ctx` must be NULL or a live context; the poses NULL or readable `VrpCvPose`s.
#[no_mangle]
pub unsafe extern "C" fn vrp_feed_observation_opencv(
    ctx: *mut VrpContext,
    timestamp_us: i64,
    camera_from_table_marker: *const VrpCvPose,
    camera_from_head_marker: *const VrpCvPose,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_feed_observation_opencv", |c| {
        let table = unsafe { read_in(camera_from_table_marker, "camera_from_table_marker") }?;
        let head = unsafe { read_in(camera_from_head_marker, "camera_from_head_marker") }?;
        let table = table.to_core("camera_from_table_marker")?;
        let head = head.to_core("camera_from_head_marker")?;
        feed_observation_core(c, timestamp_us, table, head)
    })
}

/// Most readings one `vrp_feed_accel` call takes (a minute at 250 Hz).
pub const VRP_MAX_ACCEL_READINGS: usize = 16384;

/// Feeds `count` accelerometer readings of the camera for the level check
/// (`VrpResult.level_angle_deg`) and, if `VrpSessionSettings.level_with_gravity`
/// is set, for levelling the real branch with gravity. Each is the specific
/// force in m/s² in the colour camera's frame, OpenCV convention (see
/// `VrpAccelSample`), stamped on the clock of the frames and observations.
/// Taken in any state; a calibration uses the readings from the time its
/// samples span (± 0.5 s), so feed them as they arrive, before the frames
/// they go with. The context's own RealSense camera (`vrp_open_source`)
/// feeds its own readings. All or nothing: NOT_FINITE for a NaN/Inf reading
/// (the message names it), INVALID_ARGUMENT for more than
/// `VRP_MAX_ACCEL_READINGS`; `readings` may be NULL only with `count` 0.
///
/// # Safety
/// `ctx` must be NULL or a live context; `readings` NULL (with `count` 0) or
/// readable for `count` `VrpAccelSample`s.
#[no_mangle]
pub unsafe extern "C" fn vrp_feed_accel(
    ctx: *mut VrpContext,
    readings: *const VrpAccelSample,
    count: usize,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_feed_accel", |c| {
        if count == 0 {
            return Ok(());
        }
        if readings.is_null() || !readings.is_aligned() {
            return Err(null_pointer("readings"));
        }
        if count > VRP_MAX_ACCEL_READINGS {
            return Err(FfiError::new(
                VrpStatus::InvalidArgument,
                format!(
                    "count {count} is more than VRP_MAX_ACCEL_READINGS ({VRP_MAX_ACCEL_READINGS})"
                ),
            ));
        }
        // SAFETY: non-NULL and aligned; the caller guarantees `count` readable elements,
        // and every bit pattern is a valid VrpAccelSample.
        let raw = unsafe { std::slice::from_raw_parts(readings, count) };
        let core = raw
            .iter()
            .enumerate()
            .map(|(i, r)| r.to_core(i))
            .collect::<Result<Vec<_>, _>>()?;
        feed_accel_core(&c.shared, &core)
    })
}

/// Readings into the session and, if recording, the recorder (session locked,
/// so they are recorded in the order the session took them).
pub(crate) fn feed_accel_core(
    shared: &super::context::Shared,
    readings: &[crate::calibration::AccelSample],
) -> Result<(), FfiError> {
    let mut session = shared.session();
    session.feed_accel(readings)?;
    shared.recorder.offer_accel(readings);
    Ok(())
}

/// Starts collecting samples for a new calibration (the previous result stays
/// published until the new one converges). BUSY if one is already collecting;
/// INVALID_CONFIG if the configuration is not valid.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_begin(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_calibration_begin", |c| {
        c.session().begin()?;
        Ok(())
    })
}

/// Cancels a collecting calibration; does nothing otherwise. The published
/// transform is kept.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_cancel(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_calibration_cancel", |c| {
        c.session().cancel();
        Ok(())
    })
}

/// The session's state, progress (0 to 1) and sample counts.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpStatusInfo`.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_status(
    ctx: *mut VrpContext,
    out: *mut VrpStatusInfo,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_calibration_status", out, |c| {
        let session = c.session();
        Ok(VrpStatusInfo::from_core(
            &session.status(),
            session.config().sample_count,
        ))
    })
}

/// Rejection counts by reason, the current standard errors and the failure
/// reason of the current (or last) calibration: what `vrp_calibration_status`
/// does not hold.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpStatusDetails`.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_status_details(
    ctx: *mut VrpContext,
    out: *mut VrpStatusDetails,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_calibration_status_details", out, |c| {
        Ok(VrpStatusDetails::from_core(&c.session().status()))
    })
}

/// The last converged (or loaded) calibration: the new `world_from_rig` and its quality
/// figures. NO_RESULT before the first calibration converged.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpResult`.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_result(
    ctx: *mut VrpContext,
    out: *mut VrpResult,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_calibration_result", out, |c| {
        let session = c.session();
        let Some(result) = session.result() else {
            return Err(FfiError::new(
                VrpStatus::NoResult,
                "no calibration has converged yet",
            ));
        };
        let generation = c.shared.published.generation_locked(&session);
        Ok(VrpResult::from_core(result, generation))
    })
}

/// Why the last calibration failed (state `VRP_SESSION_STATE_FAILED`), copied
/// like `vrp_last_error`; an empty string if it did not fail.
///
/// # Safety
/// As `vrp_last_error`.
#[no_mangle]
pub unsafe extern "C" fn vrp_calibration_failure(
    ctx: *mut VrpContext,
    buf: *mut c_char,
    len: usize,
    out_needed: *mut usize,
) -> VrpStatus {
    unsafe {
        super::boundary::catch(ctx, "vrp_calibration_failure", || {
            let Some(c) = ctx.as_ref() else {
                return VrpStatus::NullPointer;
            };
            let failure = c.session().status().failure.unwrap_or_default();
            copy_message(&failure, buf, len, out_needed)
        })
    }
}

/// The last published calibration: `world_from_rig` to apply to the VR rig
/// and its generation (1 for the first calibration, +1 for each later one;
/// apply the pose when the generation changes). NO_RESULT (outputs untouched)
/// before any calibration converged.
///
/// Lock-free and wait-free for the caller: safe to call every VR frame while
/// other threads feed. If it keeps overlapping a publication (the publishing
/// thread was descheduled mid-write) it returns BUSY instead of waiting:
/// keep the previous pose for this frame. Does not set the last error.
///
/// # Safety
/// `ctx` must be NULL or a live context; the outputs NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn vrp_get_transform(
    ctx: *mut VrpContext,
    out_world_from_rig: *mut VrpPose,
    out_generation: *mut u64,
) -> VrpStatus {
    unsafe {
        super::boundary::catch(ctx, "vrp_get_transform", || {
            let Some(c) = ctx.as_ref() else {
                return VrpStatus::NullPointer;
            };
            if check_out(out_world_from_rig, "").is_err() || check_out(out_generation, "").is_err()
            {
                return VrpStatus::NullPointer;
            }
            match c.shared.published.read() {
                Published::Nothing => VrpStatus::NoResult,
                Published::Busy => VrpStatus::Busy,
                Published::Transform { pose, generation } => {
                    out_world_from_rig.write(pose);
                    out_generation.write(generation);
                    VrpStatus::Ok
                }
            }
        })
    }
}

/// A path argument: NUL-terminated UTF-8, not empty.
pub(crate) unsafe fn read_path(p: *const c_char, name: &str) -> Result<PathBuf, FfiError> {
    if p.is_null() {
        return Err(null_pointer(name));
    }
    let text = unsafe { CStr::from_ptr(p) }.to_str().map_err(|_| {
        FfiError::new(
            VrpStatus::InvalidArgument,
            format!("{name} is not valid UTF-8"),
        )
    })?;
    if text.is_empty() {
        return Err(FfiError::new(
            VrpStatus::InvalidArgument,
            format!("{name} is empty"),
        ));
    }
    Ok(PathBuf::from(text))
}

/// Saves the configuration, the session settings and the last converged (or
/// loaded) result with the current time to the file `path_utf8` (versioned
/// JSON; the folder must exist). The file is replaced atomically: it is either
/// the old file or the whole new one, even after a crash. A result need not
/// exist (the file then holds the configuration only). IO_ERROR naming the
/// file if it cannot be written. The camera (`vrp_set_camera`) is not saved.
///
/// # Safety
/// `ctx` must be NULL or a live context; `path_utf8` NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn vrp_save(ctx: *mut VrpContext, path_utf8: *const c_char) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_save", |c| {
        let path = unsafe { read_path(path_utf8, "path_utf8") }?;
        let saved = c.session().to_saved();
        // The file is written without holding the session lock.
        saved
            .save(&path)
            .map_err(|m| FfiError::new(VrpStatus::IoError, m))
    })
}

/// Loads a file written by `vrp_save`, all or nothing: its configuration and
/// settings replace the current ones and its result (if it has one) becomes
/// the calibration result and is published under a new generation, so the
/// next `vrp_get_transform` returns it (state `VRP_SESSION_STATE_CONVERGED`).
/// On any error nothing changes: IO_ERROR if the file cannot be read,
/// BAD_FILE if it is not a valid calibration file (corrupt, truncated, another
/// format or a newer version; the message names the file and what is wrong),
/// INVALID_CONFIG if its marker ids are not in the camera's dictionary, BUSY
/// while a calibration is collecting (or while recording, if it changes the
/// markers or their poses).
///
/// # Safety
/// `ctx` must be NULL or a live context; `path_utf8` NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn vrp_load(ctx: *mut VrpContext, path_utf8: *const c_char) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_load", |c| {
        let path = unsafe { read_path(path_utf8, "path_utf8") }?;
        let shown = path.display();
        let bytes =
            crate::calibration::read_limited(&path, crate::calibration::MAX_CALIBRATION_FILE_BYTES)
                .map_err(|m| FfiError::new(VrpStatus::IoError, m))?;
        let text = String::from_utf8(bytes).map_err(|_| {
            FfiError::new(
                VrpStatus::BadFile,
                format!("{shown}: not a vrparity calibration file (not UTF-8 text)"),
            )
        })?;
        let saved = SavedCalibration::from_json(&text)
            .map_err(|m| FfiError::new(VrpStatus::BadFile, format!("{shown}: {m}")))?;
        super::frames::check_markers_in_camera_dictionary(c, &saved.config)
            .map_err(|e| FfiError::new(e.status, format!("{shown}: {}", e.message)))?;
        let mut session = c.session();
        let saved = SavedCalibration {
            config: super::recorder::check_config_change(c, saved.config)
                .map_err(|e| FfiError::new(e.status, format!("{shown}: {}", e.message)))?,
            ..saved
        };
        session.apply_saved(&saved)?;
        if let Some(result) = &saved.result {
            c.shared
                .published
                .publish(&session, &VrpPose::from_core(&result.world_from_rig));
            super::watch::on_loaded(&c.shared, &session);
        }
        Ok(())
    })
}

/// Copies the message of the most recent failed call on this context (from
/// any thread; not cleared by successful calls; empty if none) into `buf`,
/// NUL-terminated. `*out_needed` (if `out_needed` is not NULL) receives the
/// full size including the NUL. If `len` is too small the message is truncated
/// (still NUL-terminated, on a UTF-8 character boundary) and BUFFER_TOO_SMALL
/// returned. `buf` may be NULL only when `len` is 0, to query the size.
/// Does not itself change the last error.
///
/// # Safety
/// `ctx` must be NULL or a live context; `buf` NULL or writable for `len`
/// bytes; `out_needed` NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn vrp_last_error(
    ctx: *mut VrpContext,
    buf: *mut c_char,
    len: usize,
    out_needed: *mut usize,
) -> VrpStatus {
    unsafe {
        super::boundary::catch(ctx, "vrp_last_error", || {
            let Some(c) = ctx.as_ref() else {
                return VrpStatus::NullPointer;
            };
            copy_message(&c.last_error(), buf, len, out_needed)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::types::{VrpQuat, VrpVec3};
    use std::ptr::{null, null_mut};

    fn message(ctx: *mut VrpContext) -> String {
        let mut buf = [0 as c_char; 512];
        let s = unsafe { vrp_last_error(ctx, buf.as_mut_ptr(), buf.len(), null_mut()) };
        assert_eq!(s, VrpStatus::Ok);
        unsafe { CStr::from_ptr(buf.as_ptr()) }
            .to_str()
            .unwrap()
            .to_owned()
    }

    #[test]
    fn copy_message_truncates_on_a_char_boundary() {
        let mut buf = [1 as c_char; 4];
        let mut needed = 0usize;
        // "aé" is 3 bytes; with 3 bytes of room only "a" fits before the NUL.
        let s = unsafe { copy_message("aéb", buf.as_mut_ptr(), 3, &mut needed) };
        assert_eq!(s, VrpStatus::BufferTooSmall);
        assert_eq!(needed, 5);
        assert_eq!(&buf[..2], &[b'a' as c_char, 0]);
        let s = unsafe { copy_message("aéb", buf.as_mut_ptr(), 4, &mut needed) };
        assert_eq!(s, VrpStatus::BufferTooSmall);
        assert_eq!(
            unsafe { CStr::from_ptr(buf.as_ptr()) }.to_bytes(),
            "aé".as_bytes()
        );
        let s = unsafe { copy_message("", null_mut(), 0, &mut needed) };
        assert_eq!((s, needed), (VrpStatus::BufferTooSmall, 1));
        let s = unsafe { copy_message("x", null_mut(), 4, null_mut()) };
        assert_eq!(s, VrpStatus::NullPointer);
    }

    #[test]
    fn errors_name_the_argument_and_keep_the_old_config() {
        let mut ctx = null_mut();
        assert_eq!(unsafe { vrp_context_create(&mut ctx) }, VrpStatus::Ok);
        let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
        assert_eq!(
            unsafe { vrp_get_config(ctx, config.as_mut_ptr()) },
            VrpStatus::Ok
        );
        let good = unsafe { config.assume_init() };
        let bad = VrpConfig {
            head_marker_id: good.table_marker_id,
            ..good
        };
        assert_eq!(
            unsafe { vrp_set_config(ctx, &bad) },
            VrpStatus::InvalidConfig
        );
        assert!(message(ctx).starts_with("vrp_set_config: "));
        let bad = VrpConfig {
            world_from_table_marker: VrpPose {
                position: VrpVec3::default(),
                rotation: VrpQuat {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 0.5,
                },
            },
            ..good
        };
        assert_eq!(
            unsafe { vrp_set_config(ctx, &bad) },
            VrpStatus::NotUnitQuaternion
        );
        assert!(message(ctx).contains("config.world_from_table_marker.rotation"));
        let mut now = std::mem::MaybeUninit::<VrpConfig>::uninit();
        unsafe { vrp_get_config(ctx, now.as_mut_ptr()) };
        assert_eq!(unsafe { now.assume_init() }, good);
        let s = unsafe { vrp_feed_vr_pose(ctx, 0, null(), null()) };
        assert_eq!(s, VrpStatus::NullPointer);
        assert!(message(ctx).contains("world_from_rig"));
        unsafe { vrp_context_destroy(ctx) };
    }

    #[test]
    fn a_panic_inside_an_exported_function_is_caught_and_the_context_recovers() {
        let mut ctx = null_mut();
        unsafe { vrp_context_create(&mut ctx) };
        let mut config = std::mem::MaybeUninit::<VrpConfig>::uninit();
        unsafe { vrp_get_config(ctx, config.as_mut_ptr()) };
        let config = VrpConfig {
            sample_count: 7,
            ..unsafe { config.assume_init() }
        };
        assert_eq!(unsafe { vrp_set_config(ctx, &config) }, VrpStatus::Ok);
        assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);

        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        crate::ffi::context::test_hooks::PANIC_WHILE_LOCKED.with(|p| p.set(true));
        let s = unsafe { vrp_calibration_cancel(ctx) };
        std::panic::set_hook(hook);
        assert_eq!(s, VrpStatus::Panic);
        assert_eq!(
            message(ctx),
            "vrp_calibration_cancel panicked: test-only panic while the session is locked"
        );

        // The poisoned session was restarted with its configuration kept.
        let mut info = std::mem::MaybeUninit::<VrpStatusInfo>::uninit();
        assert_eq!(
            unsafe { vrp_calibration_status(ctx, info.as_mut_ptr()) },
            VrpStatus::Ok
        );
        let info = unsafe { info.assume_init() };
        assert_eq!(info.state, crate::ffi::VrpSessionState::Idle);
        assert_eq!(info.samples_required, 7);
        assert_eq!(unsafe { vrp_calibration_begin(ctx) }, VrpStatus::Ok);
        unsafe { vrp_context_destroy(ctx) };
    }

    #[test]
    fn transform_is_absent_before_calibration_and_outputs_untouched() {
        let mut ctx = null_mut();
        unsafe { vrp_context_create(&mut ctx) };
        let sentinel = VrpPose {
            position: VrpVec3 {
                x: 9.0,
                y: 9.0,
                z: 9.0,
            },
            rotation: VrpQuat {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        };
        let mut pose = sentinel;
        let mut generation = 77u64;
        let s = unsafe { vrp_get_transform(ctx, &mut pose, &mut generation) };
        assert_eq!(s, VrpStatus::NoResult);
        assert_eq!((pose, generation), (sentinel, 77));
        unsafe { vrp_context_destroy(ctx) };
    }

    #[test]
    fn default_config_is_the_documented_one() {
        let mut c = std::mem::MaybeUninit::<VrpConfig>::uninit();
        assert_eq!(unsafe { vrp_config_default(c.as_mut_ptr()) }, VrpStatus::Ok);
        let c = unsafe { c.assume_init() };
        assert_eq!((c.table_marker_id, c.head_marker_id), (0, 1));
        assert_eq!((c.table_marker_size_m, c.head_marker_size_m), (0.15, 0.08));
        assert_eq!(
            (c.method, c.sample_count),
            (crate::ffi::VRP_METHOD_WORLD_YAW, 30)
        );
        let eye = c.center_eye_from_head_marker;
        assert_eq!((eye.position.y, eye.position.z), (0.03, 0.07));
        assert!((eye.rotation.y.abs() - 1.0).abs() < 1e-6);
        assert_eq!(
            unsafe { vrp_config_default(null_mut()) },
            VrpStatus::NullPointer
        );
    }

    #[test]
    fn version_and_status_names() {
        assert_eq!(vrp_abi_version(), VRP_ABI_VERSION);
        let v = unsafe { CStr::from_ptr(vrp_version_string()) }
            .to_str()
            .unwrap();
        assert_eq!(v, format!("vrparity {}", env!("CARGO_PKG_VERSION")));
        let n = unsafe { CStr::from_ptr(vrp_status_name(VrpStatus::NotFinite as u32)) };
        assert_eq!(n.to_str().unwrap(), "VRP_STATUS_NOT_FINITE");
        let n = unsafe { CStr::from_ptr(vrp_status_name(999)) };
        assert_eq!(n.to_str().unwrap(), "VRP_STATUS_UNKNOWN");
        let a = vrp_clock_us();
        let b = vrp_clock_us();
        assert!(a >= 0 && b >= a);
    }
}
