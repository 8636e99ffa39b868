//! The frame pipeline behind `vrp_feed_frame`: a bounded queue of pooled grey
//! buffers, filled by the callers' threads, drained by one detection worker
//! thread per context.
//!
//! Locks: the queue, the camera, the detections, the session and the
//! recorder each have their own mutex. The queue and detections locks are
//! never held while taking another; the only nesting is session → recorder →
//! camera (recording, see `recorder.rs`), so there is no cycle. The queue lock
//! is only held for a few pointer moves; detection runs with no lock held.

use super::context::Shared;
use super::status::VrpStatus;
use super::types::{VrpDetection, VrpFrameStats, VrpPose};
use crate::calibration::{CalibrationResult, MarkerSpec, SessionState};
use crate::camera::GrayImage;
use crate::geometry::CameraIntrinsics;
use crate::vision::{Dictionary, FrameObservation, FrameProcessor, VisionError};
use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Frames waiting for the worker. Small: a late frame is worth less than a
/// fresh one, and each one waiting adds latency to the overlay.
pub(crate) const QUEUE_CAPACITY: usize = 2;
/// Spare buffers kept for reuse: the queue, the frame being processed and
/// one being converted. More only appear with several feeding threads.
const POOL_CAPACITY: usize = QUEUE_CAPACITY + 2;

/// The camera frames are checked against and processed with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CameraSetup {
    pub dictionary: Dictionary,
    pub intrinsics: CameraIntrinsics,
}

pub(crate) struct QueuedFrame {
    pub image: GrayImage,
    pub timestamp_us: i64,
    pub camera: Arc<CameraSetup>,
}

#[derive(Default)]
struct QueueState {
    queued: VecDeque<QueuedFrame>,
    pool: Vec<GrayImage>,
    /// The worker is processing a frame it took from the queue.
    busy: bool,
    stop: bool,
    received: u64,
    processed: u64,
    dropped: u64,
    detection_errors: u64,
    usable: u64,
    last_worker_status: Option<VrpStatus>,
}

pub(crate) struct FrameQueue {
    state: Mutex<QueueState>,
    /// A frame was queued, or stop was requested.
    wake_worker: Condvar,
    /// The worker finished a frame (for `flush`).
    progress: Condvar,
}

/// The detections of the last processed frame, for overlays.
#[derive(Default)]
pub(crate) struct DetectionSnapshot {
    /// None before the first frame was processed.
    pub timestamp_us: Option<i64>,
    pub markers: Vec<VrpDetection>,
}

impl FrameQueue {
    pub(crate) fn new() -> Self {
        FrameQueue {
            state: Mutex::new(QueueState {
                queued: VecDeque::with_capacity(QUEUE_CAPACITY + 1),
                ..QueueState::default()
            }),
            wake_worker: Condvar::new(),
            progress: Condvar::new(),
        }
    }

    /// No code holding this lock can panic, but stay usable if it ever did.
    fn lock(&self) -> MutexGuard<'_, QueueState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A buffer to convert the next frame into: a pooled one after warm-up.
    pub(crate) fn take_buffer(&self) -> GrayImage {
        self.lock()
            .pool
            .pop()
            .unwrap_or_else(|| GrayImage::new(0, 0))
    }

    /// Returns a buffer that was not queued (the conversion failed).
    pub(crate) fn give_back(&self, image: GrayImage) {
        recycle(&mut self.lock(), image);
    }

    /// Queues a converted frame, dropping the oldest waiting one if full.
    pub(crate) fn push(&self, frame: QueuedFrame) {
        let mut s = self.lock();
        s.received += 1;
        if s.queued.len() >= QUEUE_CAPACITY {
            if let Some(old) = s.queued.pop_front() {
                s.dropped += 1;
                recycle(&mut s, old.image);
            }
        }
        s.queued.push_back(frame);
        drop(s);
        self.wake_worker.notify_one();
    }

    pub(crate) fn stop(&self) {
        self.lock().stop = true;
        self.wake_worker.notify_all();
    }

    pub(crate) fn stats(&self) -> VrpFrameStats {
        let s = self.lock();
        let pending = s.queued.len() + usize::from(s.busy);
        VrpFrameStats {
            frames_received: s.received,
            frames_processed: s.processed,
            frames_dropped: s.dropped,
            detection_errors: s.detection_errors,
            frames_usable: s.usable,
            frames_pending: u32::try_from(pending).unwrap_or(u32::MAX),
            last_worker_status: s.last_worker_status.unwrap_or(VrpStatus::Ok),
        }
    }

    /// Waits until no frame is queued or being processed; false on timeout.
    pub(crate) fn flush(&self, timeout: Duration) -> bool {
        self.wait_until(timeout, |s| s.queued.is_empty() && !s.busy)
    }

    /// After `stop`: waits until the worker is not inside a frame (it then
    /// exits at once); false on timeout.
    pub(crate) fn wait_not_busy(&self, timeout: Duration) -> bool {
        self.wait_until(timeout, |s| !s.busy)
    }

    /// Waits on the progress condition until `done` holds; false on timeout.
    fn wait_until(&self, timeout: Duration, done: impl Fn(&QueueState) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        let mut s = self.lock();
        while !done(&s) {
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            s = self
                .progress
                .wait_timeout(s, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        true
    }

    /// The next frame for the worker (marking it busy), or None once stopped.
    fn next(&self) -> Option<QueuedFrame> {
        let mut s = self.lock();
        loop {
            if s.stop {
                return None;
            }
            if let Some(frame) = s.queued.pop_front() {
                s.busy = true;
                return Some(frame);
            }
            s = self.wake_worker.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }

    fn finish(&self, image: Option<GrayImage>, outcome: Outcome) {
        let mut s = self.lock();
        s.busy = false;
        s.processed += 1;
        s.usable += u64::from(outcome.usable);
        if !matches!(outcome.status, VrpStatus::Ok | VrpStatus::CalibrationFailed) {
            s.detection_errors += 1;
        }
        s.last_worker_status = Some(outcome.status);
        if let Some(image) = image {
            recycle(&mut s, image);
        }
        drop(s);
        self.progress.notify_all();
    }

    /// The worker died outside a frame (should not happen): unblock `flush`.
    fn worker_gone(&self) {
        self.lock().busy = false;
        self.progress.notify_all();
    }
}

fn recycle(s: &mut QueueState, image: GrayImage) {
    if s.pool.len() < POOL_CAPACITY {
        s.pool.push(image);
    }
}

struct Outcome {
    status: VrpStatus,
    usable: bool,
}

/// What the worker keeps between frames: the processor (rebuilt only when the
/// camera or the markers change) and the detections' buffer.
struct WorkerState {
    processor: Option<(FrameProcessor, Arc<CameraSetup>, MarkerSpec, MarkerSpec)>,
    detections: Vec<VrpDetection>,
    observation: FrameObservation,
}

/// The worker thread's body. Each frame runs inside its own panic boundary: a
/// panic costs that frame (reported as `VRP_STATUS_PANIC` in the stats and the
/// last error), never the process or the thread.
pub(crate) fn run(shared: Arc<Shared>) {
    // Detection keeps up on this one thread: OpenCV must not spread its
    // loops over the game's cores (a failure only costs speed).
    let _ = crate::vision::set_opencv_threads(1);
    let body = AssertUnwindSafe(|| {
        let mut state = WorkerState {
            processor: None,
            detections: Vec::new(),
            observation: FrameObservation::default(),
        };
        while let Some(frame) = shared.frames.next() {
            #[cfg(test)]
            drop(shared.hooks.gate.lock());
            let result = catch_unwind(AssertUnwindSafe(|| process(&shared, &mut state, &frame)));
            let outcome = result.unwrap_or_else(|payload| {
                // The processor may have been left half updated: rebuild it.
                state.processor = None;
                shared.set_error(&format!(
                    "detection worker panicked: {}",
                    super::boundary::panic_message(payload.as_ref())
                ));
                Outcome {
                    status: VrpStatus::Panic,
                    usable: false,
                }
            });
            shared.frames.finish(Some(frame.image), outcome);
        }
    });
    if catch_unwind(body).is_err() {
        shared.set_error("the detection worker stopped after a panic; the next frame restarts it");
        shared.frames.worker_gone();
    }
}

fn vision_status(e: &VisionError) -> VrpStatus {
    match e {
        VisionError::InvalidInput(_) => VrpStatus::InvalidArgument,
        VisionError::Degenerate(_) | VisionError::OpenCv(_) => VrpStatus::Internal,
    }
}

fn process(shared: &Shared, state: &mut WorkerState, frame: &QueuedFrame) -> Outcome {
    #[cfg(test)]
    if shared
        .hooks
        .panic_next_frame
        .swap(false, std::sync::atomic::Ordering::Relaxed)
    {
        panic!("test-only panic in the detection worker");
    }
    let fail = |status: VrpStatus, message: String| {
        shared.set_error(&format!("detection worker: {message}"));
        Outcome {
            status,
            usable: false,
        }
    };
    let (table, head) = {
        let session = shared.session();
        (session.config().table_marker, session.config().head_marker)
    };
    let current = matches!(&state.processor,
        Some((_, camera, t, h)) if Arc::ptr_eq(camera, &frame.camera) && *t == table && *h == head);
    if !current {
        state.processor = None;
        let camera = *frame.camera;
        match FrameProcessor::new(camera.dictionary, camera.intrinsics, table, head) {
            Ok(p) => state.processor = Some((p, frame.camera.clone(), table, head)),
            Err(e) => return fail(VrpStatus::InvalidConfig, e.to_string()),
        }
    }
    let Some((processor, ..)) = state.processor.as_mut() else {
        return fail(VrpStatus::Internal, "no frame processor".into());
    };
    // A new camera setup got a fresh processor above; a time jump (source
    // reopened) resets the tracking, exactly as replay does.
    processor.begin_frame(frame.timestamp_us);
    let observation = &mut state.observation;
    if let Err(e) = processor.process_into(&frame.image, observation) {
        return fail(vision_status(&e), e.to_string());
    }

    // Publish for overlays: swap the filled buffer in, no allocation once warm.
    state.detections.clear();
    state
        .detections
        .extend(observation.markers.iter().map(VrpDetection::from_core));
    {
        let mut snapshot = shared.detections.lock().unwrap_or_else(|p| p.into_inner());
        std::mem::swap(&mut snapshot.markers, &mut state.detections);
        snapshot.timestamp_us = Some(frame.timestamp_us);
    }

    super::head_offset::after_frame(shared, observation, frame.timestamp_us);

    // As replay's Pipeline: ambiguous poses go on with both solutions; a frame
    // without a usable pair is counted by reason (and advances the timeout).
    let mut session = shared.session();
    let before = session.state();
    let (completed, usable) = match observation.sample_poses() {
        Ok((table, head)) => match session.feed_marker_poses(frame.timestamp_us, table, head) {
            Ok(c) => (c, true),
            Err(e) => {
                drop(session);
                let e = super::status::FfiError::from(e);
                return fail(e.status, e.message);
            }
        },
        Err(reason) => {
            session.reject_frame(frame.timestamp_us, reason);
            (None, false)
        }
    };
    let status = publish_completed(shared, &session, before, completed);
    let watch_input = super::watch::pair_frame(&session, observation, frame.timestamp_us);
    drop(session);
    super::watch::after_frame(shared, &watch_input);
    match status {
        Ok(()) => Outcome {
            status: VrpStatus::Ok,
            usable,
        },
        Err(e) => Outcome {
            usable,
            ..fail(e.status, e.message)
        },
    }
}

/// Publishes a calibration completed by a feed, or reports one that failed
/// during it (shared with the exported feed functions).
pub(crate) fn publish_completed(
    shared: &Shared,
    session: &MutexGuard<'_, crate::calibration::CalibrationSession>,
    state_before: SessionState,
    completed: Option<CalibrationResult>,
) -> Result<(), super::status::FfiError> {
    if let Some(result) = completed {
        shared
            .published
            .publish(session, &VrpPose::from_core(&result.world_from_rig));
        super::watch::on_calibrated(shared, session, &result);
        return Ok(());
    }
    // The state alone on every frame: the status copies the failure message.
    if state_before == SessionState::Collecting && session.state() == SessionState::Failed {
        return Err(super::status::FfiError::new(
            VrpStatus::CalibrationFailed,
            session
                .status()
                .failure
                .unwrap_or_else(|| "the calibration failed".to_owned()),
        ));
    }
    Ok(())
}
