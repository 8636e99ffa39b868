//! Recording what a context is fed (`vrp_record_start` / `vrp_record_stop`):
//! the grey frames after conversion and the accepted VR poses, written as a
//! session folder (DESIGN §7) by a background writer thread, so that
//! `replay` can run the same input again.
//!
//! The feeding threads never wait for the disk: they copy a frame into a
//! pooled buffer and queue it. The queue is bounded (frames, their bytes, VR
//! poses); an item that does not fit is dropped and counted, never blocking
//! the caller and never lost silently.
//!
//! Locks: the recorder's mutex is a leaf except for the camera's, which
//! `vrp_record_start` and `vrp_set_camera` take inside it so the recorded
//! camera cannot change under a recording. Order: session → recorder → camera.

use super::context::{Shared, VrpContext};
use super::status::{FfiError, VrpStatus};
use super::types::{VrpConfig, VrpRecordStats};
use super::worker::CameraSetup;
use crate::calibration::{AccelSample, CalibrationConfig, VrPose};
use crate::camera::{GrayImage, SessionInfo, SessionWriter};
use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// Frames waiting for the writer. A PNG of a 720p frame takes tens of ms to
/// encode: this absorbs a hiccup of the disk without holding much memory.
pub(crate) const RECORD_QUEUE_FRAMES: usize = 8;
/// ... and at most this many bytes of them (large cameras).
const RECORD_QUEUE_BYTES: usize = 64 << 20;
/// VR poses waiting: over a minute at 120 Hz (they are tiny).
const RECORD_QUEUE_POSES: usize = 8192;
/// Accelerometer readings waiting: over a minute at 250 Hz.
const RECORD_QUEUE_ACCEL: usize = 16_384;

enum Item {
    Frame { timestamp_us: i64, image: GrayImage },
    VrPose(VrPose),
    Accel(AccelSample),
}

/// What the recording's `session.json` describes: changing it while
/// recording would make the recording lie.
#[derive(Clone)]
struct Recorded {
    folder: PathBuf,
    config: CalibrationConfig,
    camera: Arc<CameraSetup>,
}

#[derive(Default)]
struct RecState {
    /// Set from the start of `vrp_record_start` until `vrp_record_stop`.
    recorded: Option<Recorded>,
    /// Items are accepted.
    active: bool,
    /// The writer finishes once nothing is queued or in flight.
    stop: bool,
    queue: VecDeque<Item>,
    queued_frames: usize,
    queued_bytes: usize,
    queued_poses: usize,
    queued_accel: usize,
    /// Frames admitted but still being copied by a feeding thread.
    in_flight: usize,
    /// The writer is writing a frame it took from the queue.
    writing_frame: bool,
    pool: Vec<GrayImage>,
    last_frame_us: Option<i64>,
    stats: Counters,
    first_error: Option<String>,
}

#[derive(Default, Clone, Copy)]
struct Counters {
    frames_received: u64,
    frames_recorded: u64,
    frames_dropped: u64,
    frames_out_of_order: u64,
    frames_failed: u64,
    vr_poses_recorded: u64,
    vr_poses_dropped: u64,
}

#[derive(Default)]
pub(crate) struct Recorder {
    state: Mutex<RecState>,
    /// An item was queued, or stop was requested.
    wake: Condvar,
}

fn frame_bytes(image: &GrayImage) -> usize {
    image.pixels.len()
}

impl Recorder {
    fn lock(&self) -> MutexGuard<'_, RecState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues a copy of a converted frame, if recording. Never waits for the disk.
    pub(crate) fn offer_frame(&self, timestamp_us: i64, image: &GrayImage) {
        let len = frame_bytes(image);
        let mut buffer = {
            let mut s = self.lock();
            if !s.active {
                return;
            }
            s.stats.frames_received += 1;
            if s.last_frame_us.is_some_and(|last| timestamp_us < last) {
                // frames.csv must be in time order to be replayed.
                s.stats.frames_out_of_order += 1;
                return;
            }
            let waiting = s.queued_frames + s.in_flight;
            if waiting >= RECORD_QUEUE_FRAMES
                || (waiting > 0 && s.queued_bytes + len > RECORD_QUEUE_BYTES)
            {
                s.stats.frames_dropped += 1;
                return;
            }
            s.last_frame_us = Some(timestamp_us);
            s.in_flight += 1;
            s.queued_bytes += len;
            s.pool.pop().unwrap_or_else(|| GrayImage::new(0, 0))
        };
        // The copy runs without the lock held.
        buffer.width = image.width;
        buffer.height = image.height;
        buffer.pixels.clear();
        buffer.pixels.extend_from_slice(&image.pixels);
        let mut s = self.lock();
        s.in_flight -= 1;
        s.queued_frames += 1;
        s.queue.push_back(Item::Frame {
            timestamp_us,
            image: buffer,
        });
        drop(s);
        self.wake.notify_one();
    }

    /// Queues a VR pose the session accepted, if recording. Called with the
    /// session locked, so poses are queued in the order the session took them.
    pub(crate) fn offer_vr_pose(&self, pose: VrPose) {
        let mut s = self.lock();
        if !s.active {
            return;
        }
        if s.queued_poses >= RECORD_QUEUE_POSES {
            s.stats.vr_poses_dropped += 1;
            return;
        }
        s.queued_poses += 1;
        s.queue.push_back(Item::VrPose(pose));
        drop(s);
        self.wake.notify_one();
    }

    /// Queues accelerometer readings the session accepted, if recording
    /// (`accel.csv`). Called with the session locked, as VR poses are.
    pub(crate) fn offer_accel(&self, readings: &[AccelSample]) {
        let mut s = self.lock();
        if !s.active || readings.is_empty() {
            return;
        }
        // Beyond the bound the readings are left out (the level check of a
        // replay needs only a fraction of them); VrpRecordStats keeps its layout.
        for r in readings {
            if s.queued_accel >= RECORD_QUEUE_ACCEL {
                break;
            }
            s.queued_accel += 1;
            s.queue.push_back(Item::Accel(*r));
        }
        drop(s);
        self.wake.notify_one();
    }

    pub(crate) fn stats(&self) -> VrpRecordStats {
        let s = self.lock();
        let c = s.stats;
        let pending = s.queued_frames + s.in_flight + usize::from(s.writing_frame);
        VrpRecordStats {
            frames_received: c.frames_received,
            frames_recorded: c.frames_recorded,
            frames_dropped: c.frames_dropped,
            frames_out_of_order: c.frames_out_of_order,
            frames_failed: c.frames_failed,
            vr_poses_recorded: c.vr_poses_recorded,
            vr_poses_dropped: c.vr_poses_dropped,
            frames_pending: u32::try_from(pending).unwrap_or(u32::MAX),
            recording: u32::from(s.active),
        }
    }

    /// The next item for the writer, or None once stopped and drained.
    fn next(&self) -> Option<Item> {
        let mut s = self.lock();
        loop {
            if let Some(item) = s.queue.pop_front() {
                match &item {
                    Item::Frame { image, .. } => {
                        s.queued_frames -= 1;
                        s.queued_bytes -= frame_bytes(image);
                        s.writing_frame = true;
                    }
                    Item::VrPose(_) => s.queued_poses -= 1,
                    Item::Accel(_) => s.queued_accel -= 1,
                }
                return Some(item);
            }
            if s.stop && s.in_flight == 0 {
                return None;
            }
            s = self.wake.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }

    fn frame_written(&self, image: GrayImage, result: Result<(), String>) {
        let mut s = self.lock();
        s.writing_frame = false;
        match result {
            Ok(()) => s.stats.frames_recorded += 1,
            Err(m) => {
                s.stats.frames_failed += 1;
                s.first_error.get_or_insert(m);
            }
        }
        if s.pool.len() <= RECORD_QUEUE_FRAMES {
            s.pool.push(image);
        }
    }

    fn pose_written(&self) {
        self.lock().stats.vr_poses_recorded += 1;
    }

    /// Stops accepting items and tells the writer to finish.
    fn stop(&self) {
        let mut s = self.lock();
        s.active = false;
        s.stop = true;
        s.recorded = None;
        drop(s);
        self.wake.notify_all();
    }

    /// Frees the pooled frame buffers (up to a queue's worth, ~8 MiB at
    /// 1280x720) once the writer is gone: a game records now and then, and
    /// should not carry them between recordings.
    fn release_buffers(&self) {
        self.lock().pool = Vec::new();
    }
}

/// For `vrp_set_config` and `vrp_load` (session locked): while recording,
/// the configuration to apply instead of `new`, or BUSY if `new` changes what
/// the recording's `session.json` says. Values equal at the ABI's f32
/// precision are no change: the recorded ones are kept exactly, so that the
/// session keeps using what `session.json` holds (and a replay gives the
/// same bits).
pub(crate) fn check_config_change(
    c: &VrpContext,
    new: CalibrationConfig,
) -> Result<CalibrationConfig, FfiError> {
    let s = c.shared.recorder.lock();
    let Some(r) = &s.recorded else {
        return Ok(new);
    };
    let abi = |config: &CalibrationConfig| {
        let v = VrpConfig::from_core(config);
        (
            v.table_marker_id,
            v.table_marker_size_m,
            v.head_marker_id,
            v.head_marker_size_m,
            v.world_from_table_marker,
            v.center_eye_from_head_marker,
        )
    };
    if abi(&r.config) != abi(&new) {
        return Err(FfiError::new(
            VrpStatus::Busy,
            format!(
                "a recording to {} is running: the markers and their poses cannot change until vrp_record_stop",
                r.folder.display()
            ),
        ));
    }
    Ok(CalibrationConfig {
        table_marker: r.config.table_marker,
        head_marker: r.config.head_marker,
        world_from_table_marker: r.config.world_from_table_marker,
        center_eye_from_head_marker: r.config.center_eye_from_head_marker,
        ..new
    })
}

/// For `vrp_set_camera`: stores the camera, unless a recording runs with another one.
pub(crate) fn set_camera(c: &VrpContext, setup: Arc<CameraSetup>) -> Result<(), FfiError> {
    set_camera_shared(&c.shared, setup)
}

/// [`set_camera`] for the capture thread of the context's own camera.
pub(crate) fn set_camera_shared(
    shared: &super::context::Shared,
    setup: Arc<CameraSetup>,
) -> Result<(), FfiError> {
    let s = shared.recorder.lock();
    if let Some(r) = &s.recorded {
        if *r.camera != *setup {
            return Err(FfiError::new(
                VrpStatus::Busy,
                format!(
                    "a recording to {} is running: the camera cannot change until vrp_record_stop",
                    r.folder.display()
                ),
            ));
        }
    }
    *shared.camera.lock().unwrap_or_else(|p| p.into_inner()) = Some(setup);
    Ok(())
}

pub(crate) fn start(c: &VrpContext, folder: &Path) -> Result<(), FfiError> {
    let mut slot = c.recording.lock().unwrap_or_else(|p| p.into_inner());
    {
        // Reserve: from here on the configuration and camera are frozen.
        let session = c.session();
        let mut s = c.shared.recorder.lock();
        if let Some(r) = &s.recorded {
            return Err(FfiError::new(
                VrpStatus::Busy,
                format!("already recording to {}", r.folder.display()),
            ));
        }
        let camera = c
            .shared
            .camera
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
            .ok_or_else(|| {
                FfiError::new(
                    VrpStatus::CameraNotSet,
                    "no camera is set: call vrp_set_camera before recording (session.json holds its intrinsics)",
                )
            })?;
        s.recorded = Some(Recorded {
            folder: folder.to_path_buf(),
            config: session.config().clone(),
            camera,
        });
    }
    // The slot holds a finished writer only if it stopped after a panic
    // (vrp_record_stop takes it otherwise); its outcome was reported then.
    if let Some(old) = slot.take() {
        let _ = old.join();
    }
    let writer = create_writer(c, folder).inspect_err(|_| {
        c.shared.recorder.lock().recorded = None;
    })?;
    {
        let mut s = c.shared.recorder.lock();
        s.active = true;
        s.stop = false;
        s.last_frame_us = None;
        s.stats = Counters::default();
        s.first_error = None;
    }
    let shared = c.shared.clone();
    let handle = std::thread::Builder::new()
        .name("vrparity-record".into())
        .spawn(move || write_all(&shared, writer))
        .map_err(|e| {
            c.shared.recorder.stop();
            FfiError::new(
                VrpStatus::Internal,
                format!("cannot start the recording thread: {e}"),
            )
        })?;
    *slot = Some(handle);
    Ok(())
}

fn create_writer(c: &VrpContext, folder: &Path) -> Result<SessionWriter, FfiError> {
    let info_path = folder.join("session.json");
    if info_path.exists() {
        return Err(FfiError::new(
            VrpStatus::InvalidArgument,
            format!(
                "{} already holds a recorded session: choose a new folder",
                folder.display()
            ),
        ));
    }
    let info = {
        let s = c.shared.recorder.lock();
        let r = s
            .recorded
            .as_ref()
            .ok_or_else(|| FfiError::new(VrpStatus::Internal, "the recording was not reserved"))?;
        SessionInfo::new(r.camera.intrinsics, r.camera.dictionary, &r.config)
    };
    SessionWriter::create(folder, &info).map_err(|m| FfiError::new(VrpStatus::IoError, m))
}

/// The writer thread: drains the queue into the session folder, then
/// finishes it (frames.csv and vr_poses.csv written atomically).
fn write_all(shared: &Shared, mut writer: SessionWriter) -> Result<(), String> {
    let recorder = &shared.recorder;
    let body = AssertUnwindSafe(|| {
        while let Some(item) = recorder.next() {
            match item {
                Item::Frame {
                    timestamp_us,
                    image,
                } => {
                    let r = writer.add_frame(timestamp_us, &image);
                    recorder.frame_written(image, r);
                }
                Item::Accel(a) => writer.add_accel(&a),
                Item::VrPose(pose) => {
                    writer.add_vr_pose(&pose);
                    recorder.pose_written();
                }
            }
        }
        writer.finish()
    });
    let finished = catch_unwind(body).unwrap_or_else(|payload| {
        recorder.stop();
        Err(format!(
            "the recording writer panicked: {}",
            super::boundary::panic_message(payload.as_ref())
        ))
    });
    let first_error = recorder.lock().first_error.take();
    match (finished, first_error) {
        (Err(m), _) => Err(m),
        (Ok(_), Some(m)) => Err(format!("some frames could not be written: {m}")),
        (Ok(_), None) => Ok(()),
    }
}

/// Stops the recording and waits for the writer to finish. Ok if none ran.
pub(crate) fn stop(c: &VrpContext) -> Result<(), FfiError> {
    // The slot stays locked until the writer is joined, so a concurrent
    // vrp_record_start cannot slip in between.
    let mut slot = c.recording.lock().unwrap_or_else(|p| p.into_inner());
    c.shared.recorder.stop();
    let Some(handle) = slot.take() else {
        return Ok(());
    };
    let joined = handle.join();
    c.shared.recorder.release_buffers();
    match joined {
        Ok(Ok(())) => Ok(()),
        Ok(Err(m)) => Err(FfiError::new(VrpStatus::IoError, m)),
        Err(_) => Err(FfiError::new(
            VrpStatus::Internal,
            "the recording thread stopped unexpectedly",
        )),
    }
}

/// For the context's `Drop`: finish a running recording; its outcome has no one to go to.
pub(crate) fn stop_on_drop(
    shared: &Shared,
    handle: Option<std::thread::JoinHandle<RecordOutcome>>,
) {
    shared.recorder.stop();
    if let Some(handle) = handle {
        let _ = handle.join();
    }
}

pub(crate) type RecordOutcome = Result<(), String>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    #[test]
    fn a_full_queue_drops_and_counts_without_blocking() {
        // No writer thread: nothing leaves the queue, so the bounds are what is seen.
        let recorder = Recorder::default();
        let image = GrayImage::new(64, 48);
        recorder.offer_frame(0, &image);
        assert_eq!(
            recorder.stats().frames_received,
            0,
            "not recording: ignored"
        );
        recorder.lock().active = true;
        for t in 0..20 {
            recorder.offer_frame(t, &image);
        }
        recorder.offer_frame(5, &image);
        let pose = VrPose {
            timestamp_us: 0,
            world_from_rig: Pose::IDENTITY,
            rig_from_center_eye: Pose::IDENTITY,
        };
        for _ in 0..RECORD_QUEUE_POSES + 3 {
            recorder.offer_vr_pose(pose);
        }
        let s = recorder.stats();
        assert_eq!(s.frames_received, 21);
        assert_eq!(s.frames_pending as usize, RECORD_QUEUE_FRAMES);
        assert_eq!(s.frames_dropped, 20 - RECORD_QUEUE_FRAMES as u64);
        assert_eq!(s.frames_out_of_order, 1);
        assert_eq!(
            s.frames_received,
            s.frames_recorded
                + s.frames_dropped
                + s.frames_out_of_order
                + s.frames_failed
                + s.frames_pending as u64
        );
        assert_eq!(s.vr_poses_dropped, 3);
        // The queued frames are copies of the offered ones, in order.
        let mut stamps = Vec::new();
        recorder.stop();
        while let Some(item) = recorder.next() {
            if let Item::Frame {
                timestamp_us,
                image: copy,
            } = item
            {
                assert_eq!((copy.width, copy.height), (64, 48));
                stamps.push(timestamp_us);
                recorder.frame_written(copy, Ok(()));
            }
        }
        assert_eq!(stamps, (0..RECORD_QUEUE_FRAMES as i64).collect::<Vec<_>>());
        let s = recorder.stats();
        assert_eq!(s.frames_recorded as usize, RECORD_QUEUE_FRAMES);
        assert_eq!((s.frames_pending, s.recording), (0, 0));
    }

    #[test]
    fn the_byte_bound_keeps_one_large_frame_and_drops_the_next() {
        let recorder = Recorder::default();
        recorder.lock().active = true;
        // Larger than the byte bound on its own: one is still accepted.
        let big = GrayImage::new(8192, 8193);
        assert!(big.pixels.len() > RECORD_QUEUE_BYTES);
        recorder.offer_frame(0, &big);
        recorder.offer_frame(1, &big);
        let s = recorder.stats();
        assert_eq!((s.frames_pending, s.frames_dropped), (1, 1));
    }
}
