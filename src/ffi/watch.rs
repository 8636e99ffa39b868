//! The drift watch at the C ABI (issue 17): status, reset (acknowledge) and
//! enable/disable. The watch itself runs on the context's detection worker,
//! after each frame's detection: no call here waits for camera work, and the
//! status only takes the watch's own lock (held by the worker for one
//! frame's test, well under a millisecond).
//!
//! Lifecycle: a calibration that converges (or finishes) starts a new watch
//! that takes its baselines from the calibration's own samples; `vrp_load`
//! of a file with a result starts one that learns its baselines from the next
//! frames with both markers. `vrp_watch_reset` starts afresh over the current
//! calibration (the therapist accepted the alignment as it is now).
//!
//! Lock order: session → watch (the worker and the calls below that need the
//! calibration take the session first), so there is no cycle.

use super::context::{Shared, VrpContext};
use super::status::{FfiError, VrpStatus};
use crate::calibration::watch::{pair, Pairing};
use crate::calibration::{
    CalibrationResult, CalibrationSession, DriftKind, DriftWatch, WatchInput, WatchSettings,
    WatchState,
};
use crate::vision::FrameObservation;

/// State of the drift watch.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpWatchState {
    /// Disabled (`vrp_watch_set_enabled`), or no calibration to watch yet.
    Off = 0,
    /// Collecting the frames (both markers seen) that set its baselines:
    /// after `vrp_load` or `vrp_watch_reset`; see `learn_frames_needed`.
    Learning = 1,
    /// Testing every frame with the head marker.
    Watching = 2,
    /// The alignment is off (`kind`, `offset_*`): recalibrate, or accept it
    /// with `vrp_watch_reset`. Latched until one of those.
    Drifted = 3,
}

/// What the latest detection was.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VrpDriftKind {
    /// No detection yet.
    None = 0,
    /// The VR runtime moved its tracking space (recenter, Guardian re-setup,
    /// tracking lost and found): the virtual head jumped, the real one did not.
    TrackingJump = 1,
    /// The camera was moved or bumped. The alignment still holds: the watch
    /// takes the new camera pose and goes on (no drift flag).
    CameraMoved = 2,
    /// The table (with its marker) was moved.
    TableMoved = 3,
    /// The head residual shifted while the table marker was out of view: a
    /// tracking jump or a camera move, which the watch cannot tell apart.
    Unknown = 4,
}

/// The drift watch's status, from `vrp_watch_status`. Timestamps are frame
/// timestamps as fed to `vrp_feed_frame` (µs, the VR poses' clock); 0 when
/// there is none.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VrpWatchStatus {
    /// Frames tested (head marker seen and paired with a VR pose).
    pub frames_tested: u64,
    /// Frames with the head marker that were not tested: no VR pose at their
    /// capture time, the head moving faster than the calibration's gates, no
    /// error model, no table reference yet, or a degenerate covariance.
    pub frames_skipped: u64,
    /// The last tested frame.
    pub last_frame_us: i64,
    /// The latest detection: the frame at which it was flagged, and the
    /// watch's estimate of the frame at which the change happened.
    pub detected_at_us: i64,
    pub change_start_us: i64,
    pub state: VrpWatchState,
    /// 1 while the alignment is off (state DRIFTED), else 0.
    pub drift: u32,
    pub kind: VrpDriftKind,
    /// Detections since this watch started (camera moves included).
    pub detections: u32,
    /// 1 when `residual_*` and `current_offset_*` hold values (a frame was tested).
    pub has_residual: u32,
    /// The last tested frame's head residual against the baseline: the real
    /// head marker against the virtual one, mm and degrees (one frame: noisy).
    pub residual_mm: f32,
    pub residual_deg: f32,
    /// The windowed (robust) estimate of the offset now, mm and degrees.
    pub current_offset_mm: f32,
    pub current_offset_deg: f32,
    /// The latest detection's estimated offset: for a tracking jump, a moved
    /// table or an unknown change the real head marker minus the virtual one
    /// (world frame, Unity axes, mm); for a moved camera the table marker's
    /// shift in the camera frame (OpenCV axes, mm). Norm and rotation (degrees).
    pub offset_mm: [f32; 3],
    pub offset_norm_mm: f32,
    pub rotation_offset_deg: f32,
    /// The latest detection's test statistic (χ²₆ under no change) and the threshold.
    pub statistic: f32,
    pub threshold: f32,
    /// 1 when the latest detection breaks the alignment (every kind but CAMERA_MOVED).
    pub recalibrate: u32,
    /// 1 when the last tested frame saw the table marker too.
    pub table_seen: u32,
    /// 1 when the watch is enabled (the default), 0 after `vrp_watch_set_enabled(ctx, 0)`.
    pub enabled: u32,
    /// Frames with both markers still needed before testing starts (state LEARNING).
    pub learn_frames_needed: u32,
}

/// The watch behind a context.
pub(crate) struct WatchSlot {
    enabled: bool,
    watch: Option<DriftWatch>,
    /// The camera latency the watch's calibration used: added back to its
    /// capture times so that the status speaks in frame timestamps.
    latency_us: i64,
    /// Frames with the head marker and no VR pose at their capture time.
    without_vr_pose: u64,
}

impl Default for WatchSlot {
    fn default() -> Self {
        WatchSlot {
            enabled: true,
            watch: None,
            latency_us: 0,
            without_vr_pose: 0,
        }
    }
}

impl WatchSlot {
    fn start(&mut self, watch: DriftWatch, latency_us: i64) {
        self.watch = Some(watch);
        self.latency_us = latency_us;
        self.without_vr_pose = 0;
    }

    /// A watch that learns its baselines from the next frames, over the
    /// session's current result (none: off until the next calibration).
    fn start_learning(&mut self, session: &CalibrationSession) -> Result<(), FfiError> {
        self.watch = None;
        let Some(result) = session.result() else {
            return Ok(());
        };
        let config = session.config().clone();
        let latency = config.camera_latency_us;
        let w = DriftWatch::new(config, result.world_from_rig, WatchSettings::default())?;
        self.start(w, latency);
        Ok(())
    }

    fn status(&self) -> VrpWatchStatus {
        let mut out = VrpWatchStatus {
            frames_tested: 0,
            frames_skipped: 0,
            last_frame_us: 0,
            detected_at_us: 0,
            change_start_us: 0,
            state: VrpWatchState::Off,
            drift: 0,
            kind: VrpDriftKind::None,
            detections: 0,
            has_residual: 0,
            residual_mm: 0.0,
            residual_deg: 0.0,
            current_offset_mm: 0.0,
            current_offset_deg: 0.0,
            offset_mm: [0.0; 3],
            offset_norm_mm: 0.0,
            rotation_offset_deg: 0.0,
            statistic: 0.0,
            threshold: 0.0,
            recalibrate: 0,
            table_seen: 0,
            enabled: u32::from(self.enabled),
            learn_frames_needed: 0,
        };
        let Some(w) = self.watch.as_ref().filter(|_| self.enabled) else {
            return out;
        };
        let s = w.status();
        let k = s.skipped;
        let lat = self.latency_us;
        out.frames_tested = s.frames_tested;
        out.frames_skipped = self.without_vr_pose
            + k.no_error_model
            + k.head_moving
            + k.no_table_reference
            + k.degenerate;
        out.state = match s.state {
            WatchState::Learning => VrpWatchState::Learning,
            WatchState::Watching => VrpWatchState::Watching,
            WatchState::Drifted => VrpWatchState::Drifted,
        };
        out.drift = u32::from(s.state == WatchState::Drifted);
        out.detections = s.detections;
        out.threshold = w.threshold() as f32;
        out.learn_frames_needed = u32::try_from(w.learning_frames_needed()).unwrap_or(u32::MAX);
        if let Some(f) = s.last_frame {
            out.has_residual = 1;
            out.last_frame_us = f.timestamp_us.saturating_add(lat);
            out.residual_mm = f.residual_mm as f32;
            out.residual_deg = f.residual_deg as f32;
            out.table_seen = u32::from(f.table_seen);
            out.current_offset_mm = s.current_offset_mm.unwrap_or(f.residual_mm) as f32;
            out.current_offset_deg = s.current_offset_deg.unwrap_or(f.residual_deg) as f32;
        }
        if let Some(d) = s.detection {
            out.detected_at_us = d.timestamp_us.saturating_add(lat);
            out.change_start_us = d.change_start_us.saturating_add(lat);
            out.kind = match d.kind {
                DriftKind::TrackingJump => VrpDriftKind::TrackingJump,
                DriftKind::CameraMoved => VrpDriftKind::CameraMoved,
                DriftKind::TableMoved => VrpDriftKind::TableMoved,
                DriftKind::Unknown => VrpDriftKind::Unknown,
            };
            out.offset_mm = d.offset_mm.map(|v| v as f32);
            out.offset_norm_mm = d.offset_norm_mm as f32;
            out.rotation_offset_deg = d.rotation_offset_deg as f32;
            out.statistic = d.statistic as f32;
            out.recalibrate = u32::from(d.recalibrate);
        }
        out
    }
}

/// A calibration converged (or finished): a new watch over its result, with
/// the baselines from its samples. Called with the session locked.
pub(crate) fn on_calibrated(
    shared: &Shared,
    session: &CalibrationSession,
    result: &CalibrationResult,
) {
    let mut slot = shared.watch();
    if !slot.enabled {
        return;
    }
    let config = session.config().clone();
    let latency = config.camera_latency_us;
    match DriftWatch::from_calibration(
        config,
        result.world_from_rig,
        session.samples(),
        WatchSettings::default(),
    ) {
        Ok(w) => slot.start(w, latency),
        Err(e) => {
            slot.watch = None;
            drop(slot);
            shared.set_error(&format!("drift watch not started: {e}"));
        }
    }
}

/// A calibration file was loaded: a new watch that learns its baselines.
/// Called with the session locked.
pub(crate) fn on_loaded(shared: &Shared, session: &CalibrationSession) {
    let mut slot = shared.watch();
    if !slot.enabled {
        return;
    }
    let r = slot.start_learning(session);
    drop(slot);
    if let Err(e) = r {
        shared.set_error(&format!("drift watch not started: {}", e.message));
    }
}

/// What the worker pairs for the watch, with the session locked. By value,
/// once per frame: boxing the input would allocate on the worker's hot path.
#[allow(clippy::large_enum_variant)]
pub(crate) enum WatchFrameInput {
    NoHeadMarker,
    NoVrPose,
    Ready(WatchInput),
}

pub(crate) fn pair_frame(
    session: &CalibrationSession,
    observation: &FrameObservation,
    frame_timestamp_us: i64,
) -> WatchFrameInput {
    let (table, head) = observation.watch_poses();
    let Some(head) = head else {
        return WatchFrameInput::NoHeadMarker;
    };
    match pair(session, frame_timestamp_us, table, head) {
        Pairing::Ready(input) => WatchFrameInput::Ready(input),
        // The worker runs behind the VR poses (the camera's latency): a frame
        // newer than every VR pose is rare and is not held back for the watch.
        Pairing::Wait | Pairing::NoVrPose => WatchFrameInput::NoVrPose,
    }
}

/// The worker's part, after a frame's detection and calibration feed (the
/// session unlocked): tests the frame.
pub(crate) fn after_frame(shared: &Shared, input: &WatchFrameInput) {
    let mut slot = shared.watch();
    if !slot.enabled || slot.watch.is_none() {
        return;
    }
    let outcome = match input {
        WatchFrameInput::NoHeadMarker => return,
        WatchFrameInput::NoVrPose => {
            slot.without_vr_pose += 1;
            return;
        }
        WatchFrameInput::Ready(input) => match slot.watch.as_mut() {
            Some(w) => w.observe(input),
            None => return,
        },
    };
    if let Err(e) = outcome {
        drop(slot);
        shared.set_error(&format!("drift watch: {e}"));
    }
}

/// The drift watch's state, the last frame's residual and the latest
/// detection (kind, offset, when). Never waits for camera work.
///
/// # Safety
/// `ctx` must be NULL or a live context; `out` NULL or a writable `VrpWatchStatus`.
#[no_mangle]
pub unsafe extern "C" fn vrp_watch_status(
    ctx: *mut VrpContext,
    out: *mut VrpWatchStatus,
) -> VrpStatus {
    ffi_boundary_out!(ctx, "vrp_watch_status", out, |c| Ok(c
        .shared
        .watch()
        .status()))
}

/// Acknowledges the alarm and starts the watch afresh over the current
/// calibration: its baselines are learnt again from the next frames with both
/// markers (state LEARNING), so the alignment as it is now becomes the
/// reference (the therapist accepted it). A new calibration does this by
/// itself (with its own samples as the baselines). NO_RESULT when there is no
/// calibration to watch; does nothing (OK) while the watch is disabled.
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_watch_reset(ctx: *mut VrpContext) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_watch_reset", |c| {
        let session = c.session();
        if session.result().is_none() {
            return Err(FfiError::new(
                VrpStatus::NoResult,
                "no calibration to watch: calibrate or vrp_load first",
            ));
        }
        let mut slot = c.shared.watch();
        if slot.enabled {
            slot.start_learning(&session)?;
        }
        Ok(())
    })
}

/// Enables (`enabled` 1, the default) or disables (0) the drift watch; any
/// other value is INVALID_ARGUMENT. Disabling drops the watch and its alarm;
/// enabling starts one that learns its baselines over the current calibration
/// (if any; otherwise the next calibration starts it).
///
/// # Safety
/// `ctx` must be NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn vrp_watch_set_enabled(ctx: *mut VrpContext, enabled: u32) -> VrpStatus {
    ffi_boundary!(ctx, "vrp_watch_set_enabled", |c| {
        let enabled = match enabled {
            0 => false,
            1 => true,
            v => {
                return Err(FfiError::new(
                    VrpStatus::InvalidArgument,
                    format!("enabled must be 0 or 1, not {v}"),
                ))
            }
        };
        let session = c.session();
        let mut slot = c.shared.watch();
        if enabled == slot.enabled {
            return Ok(());
        }
        slot.enabled = enabled;
        if enabled {
            slot.start_learning(&session)?;
        } else {
            slot.watch = None;
        }
        Ok(())
    })
}
