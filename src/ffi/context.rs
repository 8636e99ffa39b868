//! The context behind the opaque `VrpContext *` handle.
//!
//! Threads: every function but `vrp_context_destroy` may be called on one
//! context from any number of threads at once. The calibration session sits
//! behind a mutex (feeding and control calls take it briefly); the published
//! transform is a seqlock of atomics, so `vrp_get_transform` — called every VR
//! frame — never takes a lock. The shared state is behind an `Arc` so that a
//! detection worker thread can hold it too.
//!
//! Frames (`vrp_feed_frame`): the calling thread converts into a pooled grey
//! buffer and pushes it into a bounded queue (the oldest frame is dropped and
//! counted when full); a worker thread owned by `VrpContext` (stopped in its
//! `Drop`; joined unless a long detection is in flight, see `DESTROY_WAIT`) detects, estimates the marker
//! poses and feeds them through the same session path as
//! `vrp_feed_observation`, publishing like it does. See `worker.rs`.
//!
//! Recording (`vrp_record_start`): the fed frames and VR poses are also
//! queued for a writer thread, also owned by `VrpContext`. See `recorder.rs`.

use super::recorder::{RecordOutcome, Recorder};
use super::types::VrpPose;
use super::worker::{CameraSetup, DetectionSnapshot, FrameQueue};
use crate::calibration::{CalibrationConfig, CalibrationSession};
use std::hint::spin_loop;
use std::sync::atomic::{fence, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// An opaque vrparity plugin instance: one calibration session, its
/// configuration, the last published transform and the last error message.
/// Create with `vrp_context_create`, release with `vrp_context_destroy`.
pub struct VrpContext {
    pub(crate) shared: Arc<Shared>,
    /// The detection worker, started by the first accepted frame; stopped and
    /// joined when the context is dropped, unless it is inside a frame's
    /// detection for longer than `DESTROY_WAIT`: then it finishes that frame
    /// alone (holding only the shared state) and exits.
    pub(crate) worker: Mutex<Option<JoinHandle<()>>>,
    /// The recording writer while recording (`vrp_record_start`); joined by
    /// `vrp_record_stop` or, finishing the recording, when the context is dropped.
    pub(crate) recording: Mutex<Option<JoinHandle<RecordOutcome>>>,
    /// The context's own camera (`vrp_open_source`); stopped first on drop.
    pub(crate) source: Mutex<Option<crate::camera::CaptureThread>>,
}

pub(crate) struct Shared {
    session: Mutex<CalibrationSession>,
    pub(crate) published: PublishedTransform,
    last_error: Mutex<String>,
    /// Set by `vrp_set_camera`; each queued frame holds the one it was checked against.
    pub(crate) camera: Mutex<Option<Arc<CameraSetup>>>,
    pub(crate) frames: FrameQueue,
    pub(crate) detections: Mutex<DetectionSnapshot>,
    pub(crate) recorder: Recorder,
    pub(crate) source_rejections: Mutex<super::source::SourceRejections>,
    /// The head-offset procedure (issue 15): fed by the VR poses and the worker.
    head_offset: Mutex<crate::calibration::head_offset::HeadOffsetProcedure>,
    /// The drift watch (issue 17): fed by the worker; taken after the session, never before.
    watch: Mutex<super::watch::WatchSlot>,
    #[cfg(test)]
    pub(crate) hooks: test_hooks::WorkerHooks,
}

impl VrpContext {
    pub(crate) fn new_boxed() -> Box<VrpContext> {
        Box::new(VrpContext {
            shared: Arc::new(Shared {
                session: Mutex::new(CalibrationSession::new(CalibrationConfig::default())),
                published: PublishedTransform::new(),
                last_error: Mutex::new(String::new()),
                camera: Mutex::new(None),
                frames: FrameQueue::new(),
                detections: Mutex::new(DetectionSnapshot::default()),
                recorder: Recorder::default(),
                source_rejections: Mutex::default(),
                head_offset: Mutex::new(super::head_offset::new_procedure()),
                watch: Mutex::default(),
                #[cfg(test)]
                hooks: test_hooks::WorkerHooks::default(),
            }),
            worker: Mutex::new(None),
            recording: Mutex::new(None),
            source: Mutex::new(None),
        })
    }

    /// Locks the session (see [`Shared::session`]).
    pub(crate) fn session(&self) -> MutexGuard<'_, CalibrationSession> {
        let guard = self.shared.session();
        #[cfg(test)]
        if test_hooks::PANIC_WHILE_LOCKED.with(|p| p.replace(false)) {
            panic!("test-only panic while the session is locked");
        }
        guard
    }

    pub(crate) fn set_error(&self, message: &str) {
        self.shared.set_error(message);
    }

    pub(crate) fn last_error(&self) -> String {
        self.shared
            .last_error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// How long destroy waits for the detection of a frame in flight.
const DESTROY_WAIT: std::time::Duration = std::time::Duration::from_millis(50);

impl Drop for VrpContext {
    fn drop(&mut self) {
        // The capture thread feeds the queue: stop it before the worker.
        let source = self
            .source
            .get_mut()
            .unwrap_or_else(|p| p.into_inner())
            .take();
        if let Some(source) = source {
            source.stop();
        }
        self.shared.frames.stop();
        let handle = self
            .worker
            .get_mut()
            .unwrap_or_else(|p| p.into_inner())
            .take();
        if let Some(handle) = handle {
            // Destroy runs on the Editor's main thread: it must not wait for a
            // detection (about 1 s for a 16384² frame). A worker still inside
            // a frame after DESTROY_WAIT is left to finish it on its own: it
            // owns its `Arc<Shared>`, publishes nowhere anyone can read, and
            // exits as soon as the frame is done (docs/reliability.md).
            if self.shared.frames.wait_not_busy(DESTROY_WAIT) {
                // The worker catches its own panics; an Err here has nothing left to report to.
                let _ = handle.join();
            }
        }
        // After the worker: every frame fed is in the recorder's queue by now.
        let recording = self
            .recording
            .get_mut()
            .unwrap_or_else(|p| p.into_inner())
            .take();
        super::recorder::stop_on_drop(&self.shared, recording);
    }
}

impl Shared {
    /// Locks the session. A mutex poisoned by a caught panic does not make the
    /// context unusable: the session (whose state the panic may have left half
    /// updated) is restarted with the same configuration; the published
    /// transform is untouched.
    pub(crate) fn session(&self) -> MutexGuard<'_, CalibrationSession> {
        match self.session.lock() {
            Ok(guard) => guard,
            Err(poisoned) => {
                let mut guard = poisoned.into_inner();
                let config = guard.config().clone();
                *guard = CalibrationSession::new(config);
                self.session.clear_poison();
                guard
            }
        }
    }

    /// Locks the head-offset procedure (a poisoned lock is taken over: the
    /// procedure holds no invariant a caught panic could break beyond its buffers).
    pub(crate) fn head_offset(
        &self,
    ) -> MutexGuard<'_, crate::calibration::head_offset::HeadOffsetProcedure> {
        self.head_offset.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Locks the drift watch (a poisoned lock is taken over: a panic inside
    /// a frame's test costs at most that frame's entry).
    pub(crate) fn watch(&self) -> MutexGuard<'_, super::watch::WatchSlot> {
        self.watch.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn set_error(&self, message: &str) {
        let mut e = self.last_error.lock().unwrap_or_else(|p| p.into_inner());
        e.clear();
        e.push_str(message);
    }
}

/// A hidden trigger for the tests of the panic boundary: the next `session()`
/// call on this thread panics while holding the lock (poisoning it).
#[cfg(test)]
pub(crate) mod test_hooks {
    use std::cell::Cell;
    use std::sync::atomic::AtomicBool;
    use std::sync::Mutex;
    thread_local! {
        pub(crate) static PANIC_WHILE_LOCKED: Cell<bool> = const { Cell::new(false) };
    }

    /// Hooks into the detection worker (other thread, so not thread-locals).
    #[derive(Default)]
    pub(crate) struct WorkerHooks {
        /// The worker locks this before processing each frame: holding it pauses the worker.
        pub(crate) gate: Mutex<()>,
        /// The worker panics while processing the next frame.
        pub(crate) panic_next_frame: AtomicBool,
    }
}

/// Readers give up after this many attempts that overlapped a write. A write
/// is a handful of stores, so this only happens if the writer thread was
/// descheduled mid-write; the reader then reports BUSY instead of waiting.
const MAX_READ_ATTEMPTS: usize = 1024;

/// The last converged `world_from_rig`, readable without a lock (a seqlock:
/// the sequence is odd while a write is in progress). Generation 0 means
/// nothing was published yet.
pub(crate) struct PublishedTransform {
    sequence: AtomicU64,
    generation: AtomicU64,
    /// position x, y, z, rotation x, y, z, w as f32 bits.
    words: [AtomicU32; 7],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Published {
    Nothing,
    /// A write kept overlapping the read (see `MAX_READ_ATTEMPTS`).
    Busy,
    Transform {
        pose: VrpPose,
        generation: u64,
    },
}

fn pose_words(p: &VrpPose) -> [f32; 7] {
    let (t, q) = (p.position, p.rotation);
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

impl PublishedTransform {
    fn new() -> Self {
        PublishedTransform {
            sequence: AtomicU64::new(0),
            generation: AtomicU64::new(0),
            words: std::array::from_fn(|_| AtomicU32::new(0)),
        }
    }

    /// Publishes a new transform and returns its generation. Taking the session
    /// guard proves the caller is the only writer.
    pub(crate) fn publish(
        &self,
        _writer: &MutexGuard<'_, CalibrationSession>,
        pose: &VrpPose,
    ) -> u64 {
        let s = self.sequence.load(Ordering::Relaxed);
        self.sequence.store(s.wrapping_add(1), Ordering::Relaxed);
        fence(Ordering::Release);
        for (slot, v) in self.words.iter().zip(pose_words(pose)) {
            slot.store(v.to_bits(), Ordering::Relaxed);
        }
        let generation = self.generation.load(Ordering::Relaxed) + 1;
        self.generation.store(generation, Ordering::Relaxed);
        self.sequence.store(s.wrapping_add(2), Ordering::Release);
        generation
    }

    /// The generation as seen by the (single) writer; call with the session locked.
    pub(crate) fn generation_locked(&self, _writer: &MutexGuard<'_, CalibrationSession>) -> u64 {
        self.generation.load(Ordering::Relaxed)
    }

    /// Never blocks and never waits for a lock.
    pub(crate) fn read(&self) -> Published {
        for _ in 0..MAX_READ_ATTEMPTS {
            let before = self.sequence.load(Ordering::Acquire);
            if before & 1 == 1 {
                spin_loop();
                continue;
            }
            let w: [f32; 7] =
                std::array::from_fn(|i| f32::from_bits(self.words[i].load(Ordering::Relaxed)));
            let generation = self.generation.load(Ordering::Relaxed);
            fence(Ordering::Acquire);
            if self.sequence.load(Ordering::Relaxed) != before {
                spin_loop();
                continue;
            }
            if generation == 0 {
                return Published::Nothing;
            }
            let pose = VrpPose {
                position: super::types::VrpVec3 {
                    x: w[0],
                    y: w[1],
                    z: w[2],
                },
                rotation: super::types::VrpQuat {
                    x: w[3],
                    y: w[4],
                    z: w[5],
                    w: w[6],
                },
            };
            return Published::Transform { pose, generation };
        }
        Published::Busy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::types::{VrpQuat, VrpVec3};

    fn pose_with(v: f32) -> VrpPose {
        // A pose whose every word is derived from one value, so a torn read shows.
        VrpPose {
            position: VrpVec3 { x: v, y: v, z: v },
            rotation: VrpQuat {
                x: v,
                y: v,
                z: v,
                w: v,
            },
        }
    }

    #[test]
    fn nothing_before_the_first_publication() {
        let ctx = VrpContext::new_boxed();
        assert_eq!(ctx.shared.published.read(), Published::Nothing);
        let guard = ctx.session();
        let g = ctx.shared.published.publish(&guard, &pose_with(1.5));
        assert_eq!(g, 1);
        assert_eq!(
            ctx.shared.published.read(),
            Published::Transform {
                pose: pose_with(1.5),
                generation: 1
            }
        );
    }

    #[test]
    fn concurrent_reads_are_never_torn() {
        let ctx = VrpContext::new_boxed();
        let shared = ctx.shared.clone();
        let reader = std::thread::spawn(move || {
            let mut seen = 0u64;
            let mut last_generation = 0;
            while last_generation < 2000 {
                if let Published::Transform { pose, generation } = shared.published.read() {
                    let w = pose_words(&pose);
                    assert!(w.iter().all(|&x| x == w[0]), "torn read {w:?}");
                    // Publication i carries the value i: generation and data agree.
                    assert_eq!(w[0], generation as f32);
                    assert!(generation >= last_generation);
                    last_generation = generation;
                    seen += 1;
                }
            }
            seen
        });
        for i in 1..=2000u32 {
            let guard = ctx.session();
            ctx.shared.published.publish(&guard, &pose_with(i as f32));
        }
        assert!(reader.join().unwrap() > 0);
    }

    #[test]
    fn poisoned_session_is_restarted_with_its_config() {
        let ctx = VrpContext::new_boxed();
        let mut config = ctx.session().config().clone();
        config.sample_count = 7;
        ctx.session().set_config(config).unwrap();
        ctx.session().begin().unwrap();
        let shared = ctx.shared.clone();
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let r = std::thread::spawn(move || {
            let _g = shared.session.lock();
            panic!("poison the session");
        })
        .join();
        std::panic::set_hook(hook);
        assert!(r.is_err());
        assert!(ctx.shared.session.is_poisoned());
        let s = ctx.session();
        assert_eq!(s.config().sample_count, 7);
        assert_eq!(s.status().state, crate::calibration::SessionState::Idle);
        drop(s);
        assert!(!ctx.shared.session.is_poisoned());
    }
}
