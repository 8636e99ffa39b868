//! The head-offset procedure at the C ABI (issue 15): begin, status, result,
//! apply. Frames and VR poses are fed as usual (`vrp_feed_frame`,
//! `vrp_feed_vr_pose`); the worker collects the head marker's views and
//! solves there, so no call here waits for camera work.

use super::api::copy_message;
use super::context::VrpContext;
use super::status::{FfiError, VrpStatus};
use super::types::VrpPose;
use crate::calibration::head_offset::{
    HeadOffsetOptions, HeadOffsetProcedure, HeadOffsetResult, HeadOffsetState,
};
use std::ffi::c_char;

/// State of the head-offset procedure.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpHeadOffsetState {
    /// Not started (or cancelled).
    Idle = 0,
    /// Collecting: the user turns and nods; see `VrpHeadOffsetStatus.coverage`.
    Collecting = 1,
    /// Enough motion: the worker is solving.
    Solving = 2,
    /// Measured: `vrp_head_offset_result` has the result.
    Done = 3,
    /// Failed: `vrp_head_offset_guidance` says why (for example the missing motion).
    Failed = 4,
}

/// Progress of the head-offset procedure, from `vrp_head_offset_status`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpHeadOffsetStatus {
    pub state: VrpHeadOffsetState,
    /// 0 to 1: the smaller of the time collected and the motion covered.
    pub progress: f32,
    /// 0 to 1: how much of the needed rotation (about two axes) was covered.
    pub coverage: f32,
    /// Peak-to-peak turning (about the head's vertical) and nodding, degrees.
    pub turn_range_deg: f32,
    pub nod_range_deg: f32,
    /// Frames with the head marker collected.
    pub views: u32,
}

/// A measured head-marker mounting and camera latency, from `vrp_head_offset_result`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpHeadOffsetResult {
    /// The head marker's pose under the centre-eye camera (Unity convention,
    /// metres): the configuration's `center_eye_from_head_marker`.
    pub center_eye_from_head_marker: VrpPose,
    /// The camera's latency against the VR clock, µs: the configuration's `camera_latency_us`.
    pub camera_latency_us: i64,
    /// Standard errors: position along the centre eye's x, y, z (mm), rotation
    /// about them (degrees), latency (µs).
    pub position_std_error_mm: [f32; 3],
    pub rotation_std_error_deg: [f32; 3],
    pub latency_std_error_us: f32,
    /// RMS corner residual, px and mm on the marker.
    pub residual_rms_px: f32,
    pub residual_rms_mm: f32,
    pub samples_used: u32,
    pub samples_rejected: u32,
}

impl VrpHeadOffsetResult {
    fn from_core(r: &HeadOffsetResult) -> Self {
        let f3 = |v: [f64; 3]| v.map(|x| x as f32);
        VrpHeadOffsetResult {
            center_eye_from_head_marker: VrpPose::from_core(&r.center_eye_from_head_marker),
            camera_latency_us: r.camera_latency_us,
            position_std_error_mm: f3(r.position_std_error_mm),
            rotation_std_error_deg: f3(r.rotation_std_error_deg),
            latency_std_error_us: r.latency_std_error_us as f32,
            residual_rms_px: r.residual_rms_px as f32,
            residual_rms_mm: r.residual_rms_mm as f32,
            samples_used: r.samples_used.min(u32::MAX as usize) as u32,
            samples_rejected: r.samples_rejected.min(u32::MAX as usize) as u32,
        }
    }
}

fn state_of(s: HeadOffsetState) -> VrpHeadOffsetState {
    match s {
        HeadOffsetState::Idle => VrpHeadOffsetState::Idle,
        HeadOffsetState::Collecting => VrpHeadOffsetState::Collecting,
        HeadOffsetState::Ready => VrpHeadOffsetState::Solving,
        HeadOffsetState::Done => VrpHeadOffsetState::Done,
        HeadOffsetState::Failed => VrpHeadOffsetState::Failed,
    }
}

/// Starts the head-offset procedure: the user stands about 1 m in front of
/// the camera, faces it and for at least `duration_ms` (0: 4000) slowly turns
/// the head left and right and nods it up and down; the rig must not move.
/// Needs the camera (`vrp_set_camera`, CAMERA_NOT_SET otherwise); uses the
/// configuration's head marker. Gives up after 30 s without enough motion
/// (state FAILED, the guidance names the missing motion). The calibration
/// session is independent of it.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_begin(
    ctx: *mut VrpContext,
    duration_ms: u32,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_head_offset_begin", |c| {
        let camera = c
            .shared
            .camera
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
            .ok_or_else(|| {
                FfiError::new(
                    VrpStatus::CameraNotSet,
                    "the head-offset procedure needs the camera: call vrp_set_camera first",
                )
            })?;
        let head = c.session().config().head_marker;
        let options = HeadOffsetOptions::new(camera.intrinsics, head.size_m);
        let duration_us = if duration_ms == 0 {
            4_000_000
        } else {
            i64::from(duration_ms) * 1000
        };
        c.shared
            .head_offset()
            .begin(options, duration_us, duration_us.max(30_000_000));
        Ok(())
    })
}

/// Stops a running head-offset procedure; the last result stays.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_cancel(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_head_offset_cancel", |c| {
        c.shared.head_offset().cancel();
        Ok(())
    })
}

/// The procedure's state, progress and motion coverage.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpHeadOffsetStatus`.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_status(
    ctx: *mut VrpContext,
    out: *mut VrpHeadOffsetStatus,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_head_offset_status", out, |c| {
        let s = c.shared.head_offset().status();
        Ok(VrpHeadOffsetStatus {
            state: state_of(s.state),
            progress: s.progress as f32,
            coverage: s.coverage.fraction as f32,
            turn_range_deg: s.coverage.turn_range_deg as f32,
            nod_range_deg: s.coverage.nod_range_deg as f32,
            views: s.views.min(u32::MAX as usize) as u32,
        })
    })
}

/// What the user should do now ("nod as well as turn", …), or why the
/// procedure failed; copied like `vrp_last_error`.
///
/// # Safety
/// As `vrp_last_error`.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_guidance(
    ctx: *mut VrpContext,
    buf: *mut c_char,
    len: usize,
    out_needed: *mut usize,
) -> VrpStatus {
    unsafe {
        super::boundary::catch(ctx, "vrp_head_offset_guidance", || {
            let Some(c) = ctx.as_ref() else {
                return VrpStatus::NullPointer;
            };
            let guidance = c.shared.head_offset().status().guidance;
            copy_message(&guidance, buf, len, out_needed)
        })
    }
}

/// The last measured mounting and latency; NO_RESULT before the first.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpHeadOffsetResult`.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_result(
    ctx: *mut VrpContext,
    out: *mut VrpHeadOffsetResult,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_head_offset_result", out, |c| {
        let result = c.shared.head_offset().result().copied().ok_or_else(|| {
            FfiError::new(VrpStatus::NoResult, "no head offset has been measured yet")
        })?;
        Ok(VrpHeadOffsetResult::from_core(&result))
    })
}

/// Puts the last measured result into the configuration
/// (`center_eye_from_head_marker`, and `camera_latency_us` when `apply_latency`
/// is not 0; a latency measured below 0 — within its error of 0 — is set to
/// 0), so that calibrations use it and `vrp_save` stores it. NO_RESULT before
/// a measurement; BUSY while a calibration is collecting (or recording).
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_head_offset_apply(
    ctx: *mut VrpContext,
    apply_latency: u32,
) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_head_offset_apply", |c| {
        let result = c.shared.head_offset().result().copied().ok_or_else(|| {
            FfiError::new(VrpStatus::NoResult, "no head offset has been measured yet")
        })?;
        let mut session = c.session();
        let mut config = session.config().clone();
        // Through the ABI's own f32 conversion: what get_config reports back.
        config.center_eye_from_head_marker =
            VrpPose::from_core(&result.center_eye_from_head_marker)
                .to_core("center_eye_from_head_marker")?;
        if apply_latency != 0 {
            config.camera_latency_us = result.camera_latency_us.clamp(0, 2_000_000);
        }
        let config = super::recorder::check_config_change(c, config)?;
        session.set_config(config)?;
        Ok(())
    })
}

/// The worker's part, after a frame's detection: the head marker's view
/// goes to a collecting procedure; a ready one is solved here, outside the
/// lock, so that status calls never wait for it.
pub(crate) fn after_frame(
    shared: &super::context::Shared,
    observation: &crate::vision::FrameObservation,
    timestamp_us: i64,
) {
    let problem = {
        let mut procedure = shared.head_offset();
        if procedure.state() == HeadOffsetState::Collecting {
            if let Some(view) = observation.head_marker_view(timestamp_us) {
                if let Err(e) = procedure.feed_view(view) {
                    shared.set_error(&format!("head-offset procedure: {e}"));
                }
            }
        }
        procedure.take_problem()
    };
    if let Some((generation, problem)) = problem {
        let outcome = problem.solve();
        shared.head_offset().complete(generation, outcome);
    }
}

/// A fresh procedure for a new context.
pub(crate) fn new_procedure() -> HeadOffsetProcedure {
    HeadOffsetProcedure::new(HeadOffsetOptions::new(
        crate::geometry::CameraIntrinsics::d435i_like(1280, 720),
        0.08,
    ))
}
