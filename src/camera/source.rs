//! Frame sources: the plugin's own cameras. One trait, [`FrameSource`], for a
//! RealSense device or recording, a UVC webcam and a video file; a source
//! string names one ([`SourceSpec::parse`]); [`CaptureThread`] runs a source on
//! a thread its owner holds and hands every frame to a sink (the detection
//! path that `vrp_feed_frame` feeds, or a [`crate::pipeline::Pipeline`]).
//!
//! Source strings: `kind[:argument][?key=value&key=value…]`
//!
//! | string                 | source                                              |
//! |------------------------|-----------------------------------------------------|
//! | `realsense`            | the first RealSense device (feature `realsense`)    |
//! | `realsense:<serial>`   | the RealSense device with that serial number        |
//! | `recording:<path>`     | a RealSense recording (`.db3`/`.bag`) played back   |
//! | `uvc:<index>`          | a webcam by OpenCV index (feature `uvc`)            |
//! | `video:<path>`         | a video file played as a camera (feature `uvc`)     |
//!
//! Options: `mode=<w>x<h>@<fps>` (colour mode; RealSense default 1280x720@30),
//! `intrinsics=<file>` (OpenCV camera file or our `camera` JSON; see
//! [`super::intrinsics_file`]), `pace=realtime|max` (files: play at the
//! recorded rate, the default, or as fast as the consumer takes frames),
//! `clock=file|live` (files: stamp frames with the file's own timeline, the
//! default, or shift it to start now on the plugin clock). A path may not
//! contain `?`.

use super::{FrameLayout, GrayImage};
use crate::geometry::CameraIntrinsics;
use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

/// Which camera a source string names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceKind {
    /// A RealSense device; `None` = the first one found.
    RealSense { serial: Option<String> },
    /// A RealSense recording played back.
    Recording { path: PathBuf },
    /// A UVC webcam by its OpenCV capture index.
    Uvc { index: u32 },
    /// A video file played as a camera.
    Video { path: PathBuf },
}

/// A colour stream mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColorMode {
    pub width: u32,
    pub height: u32,
    pub fps: u32,
}

impl ColorMode {
    /// The D435i's colour stream the plugin asks for by default.
    pub const DEFAULT: ColorMode = ColorMode {
        width: 1280,
        height: 720,
        fps: 30,
    };
}

impl fmt::Display for ColorMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}@{}", self.width, self.height, self.fps)
    }
}

/// How fast a file source delivers frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pace {
    /// At the recorded frame rate, like a camera.
    #[default]
    Realtime,
    /// As fast as the consumer takes them (tests, batch processing).
    Max,
}

/// Which timeline a file source stamps its frames with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FileClock {
    /// The file's own timestamps (µs), unchanged: pairs with VR poses recorded with it.
    #[default]
    File,
    /// The file's timeline shifted so that its first frame is "now" on the plugin clock.
    Live,
}

#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SourceOptions {
    pub mode: Option<ColorMode>,
    pub intrinsics_file: Option<PathBuf>,
    pub pace: Pace,
    pub clock: FileClock,
}

/// A parsed source string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceSpec {
    pub kind: SourceKind,
    pub options: SourceOptions,
}

/// What went wrong with a source; the message names the source and the cause.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceError {
    /// The source string is malformed.
    Spec(String),
    /// The source needs a cargo feature this build does not have.
    NotCompiled(String),
    /// The camera or file could not be opened or configured.
    Open(String),
    /// The device went away (unplugged); a reconnect may bring it back.
    Disconnected(String),
    /// Reading a frame failed, or a recording ended before its announced end.
    Stream(String),
}

impl fmt::Display for SourceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SourceError::Spec(m) => write!(f, "bad source string: {m}"),
            SourceError::NotCompiled(m)
            | SourceError::Open(m)
            | SourceError::Disconnected(m)
            | SourceError::Stream(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SourceError {}

const KINDS: &str = "realsense, realsense:<serial>, recording:<path>, uvc:<index>, video:<path>";

impl SourceSpec {
    /// Parses `kind[:argument][?key=value&…]` (see the module documentation).
    pub fn parse(s: &str) -> Result<SourceSpec, SourceError> {
        let bad = |m: String| SourceError::Spec(format!("{s:?}: {m}"));
        let s_trim = s.trim();
        if s_trim.is_empty() {
            return Err(bad(format!("empty; expected one of {KINDS}")));
        }
        let (main, query) = match s_trim.split_once('?') {
            Some((m, q)) => (m, Some(q)),
            None => (s_trim, None),
        };
        let (kind, arg) = match main.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (main, None),
        };
        let need_arg = |what: &str| -> Result<&str, SourceError> {
            match arg {
                Some(a) if !a.is_empty() => Ok(a),
                _ => Err(bad(format!("{kind} needs {what}: {kind}:<{what}>"))),
            }
        };
        let kind = match kind.to_ascii_lowercase().as_str() {
            "realsense" => SourceKind::RealSense {
                serial: match arg {
                    None => None,
                    Some("") => return Err(bad("empty serial after realsense:".into())),
                    Some(a) => Some(a.to_owned()),
                },
            },
            "recording" => SourceKind::Recording {
                path: PathBuf::from(need_arg("path")?),
            },
            "video" => SourceKind::Video {
                path: PathBuf::from(need_arg("path")?),
            },
            "uvc" => {
                let a = need_arg("index")?;
                SourceKind::Uvc {
                    index: a.parse().map_err(|_| {
                        bad(format!(
                            "uvc index {a:?} is not a non-negative integer (0 = first webcam)"
                        ))
                    })?,
                }
            }
            other => {
                return Err(bad(format!(
                    "unknown source kind {other:?}; expected one of {KINDS}"
                )))
            }
        };
        let mut options = SourceOptions::default();
        for pair in query.into_iter().flat_map(|q| q.split('&')) {
            if pair.is_empty() {
                continue;
            }
            let Some((key, value)) = pair.split_once('=') else {
                return Err(bad(format!("option {pair:?} is not key=value")));
            };
            match key {
                "mode" => options.mode = Some(parse_mode(value).map_err(bad)?),
                "intrinsics" if value.is_empty() => {
                    return Err(bad("intrinsics= needs a file path".into()))
                }
                "intrinsics" => options.intrinsics_file = Some(PathBuf::from(value)),
                "pace" => {
                    options.pace = match value {
                        "realtime" => Pace::Realtime,
                        "max" => Pace::Max,
                        _ => return Err(bad(format!("pace {value:?}: expected realtime or max"))),
                    }
                }
                "clock" => {
                    options.clock = match value {
                        "file" => FileClock::File,
                        "live" => FileClock::Live,
                        _ => return Err(bad(format!("clock {value:?}: expected file or live"))),
                    }
                }
                _ => {
                    return Err(bad(format!(
                        "unknown option {key:?}; expected mode, intrinsics, pace or clock"
                    )))
                }
            }
        }
        Ok(SourceSpec { kind, options })
    }
}

fn parse_mode(value: &str) -> Result<ColorMode, String> {
    let err = || format!("mode {value:?}: expected <width>x<height>@<fps>, e.g. 1280x720@30");
    let (size, fps) = value.split_once('@').ok_or_else(err)?;
    let (w, h) = size.split_once('x').ok_or_else(err)?;
    let mode = ColorMode {
        width: w.parse().map_err(|_| err())?,
        height: h.parse().map_err(|_| err())?,
        fps: fps.parse().map_err(|_| err())?,
    };
    if mode.width == 0 || mode.height == 0 || mode.fps == 0 {
        return Err(err());
    }
    Ok(mode)
}

/// Accelerometer samples are core data (the calibration's level check takes them).
pub use crate::calibration::AccelSample;

/// A frame as a source delivers it, borrowed from the source's buffer until
/// the next call.
#[derive(Debug)]
pub struct Frame<'a> {
    /// Exposure time on the plugin clock, or the file's timeline (see [`FileClock`]).
    pub timestamp_us: i64,
    pub layout: FrameLayout,
    pub data: &'a [u8],
    /// What the source knows of its intrinsics (device factory calibration,
    /// recording, or an intrinsics file); `None` = use the context's camera.
    pub intrinsics: Option<CameraIntrinsics>,
}

impl Frame<'_> {
    /// The frame in grey (BT.601 luma), into `out`, as `vrp_feed_frame` converts it.
    pub fn to_gray(&self, out: &mut GrayImage) -> Result<(), String> {
        out.convert_from(&self.layout, self.data)
    }
}

/// A camera, a recording or a video file delivering frames in order.
pub trait FrameSource: Send {
    /// What this source is, for messages ("RealSense D435i 123456", "video a.mkv").
    fn description(&self) -> String;

    /// Blocks until the next frame; `Ok(None)` when a file ended normally. A
    /// live camera never ends: it waits (with a timeout error) or reports
    /// [`SourceError::Disconnected`]. Accelerometer samples that arrived since
    /// the previous call are appended to `accel` (sources without a motion
    /// stream append none).
    fn next_frame(
        &mut self,
        accel: &mut Vec<AccelSample>,
    ) -> Result<Option<Frame<'_>>, SourceError>;

    /// After [`SourceError::Disconnected`]: tries once to open the device
    /// again; `Ok(true)` when it streams again. Sources that cannot return
    /// say `Ok(false)` and the capture thread ends.
    fn reconnect(&mut self) -> Result<bool, SourceError> {
        Ok(false)
    }
}

/// A colour mode a RealSense device offers, with its factory intrinsics.
#[derive(Debug, Clone, PartialEq)]
pub struct RealSenseMode {
    pub mode: ColorMode,
    /// librealsense's name of the pixel format (`RGB8`, `YUYV`, …).
    pub format: String,
    pub intrinsics: Option<CameraIntrinsics>,
}

/// A connected RealSense device (`vrparity cameras`).
#[derive(Debug, Clone, PartialEq)]
pub struct RealSenseDevice {
    pub name: String,
    pub serial: String,
    pub firmware: String,
    /// Whether it has an accelerometer (D435i, D455…) for the level check.
    pub has_accelerometer: bool,
    pub color_modes: Vec<RealSenseMode>,
}

/// Where a capture thread is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceState {
    /// Delivering frames.
    Streaming,
    /// The device went away; trying to open it again.
    Reconnecting,
    /// A file ended normally.
    Ended,
    /// Stopped by its owner.
    Stopped,
    /// A read failed and the source cannot go on (see `message`).
    Failed,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SourceStatus {
    pub state: SourceState,
    pub frames: u64,
    pub disconnects: u64,
    /// The last error or event worth telling (unplugged, reconnected, failed).
    pub message: Option<String>,
    pub intrinsics: Option<CameraIntrinsics>,
}

/// What the sink tells the capture thread after a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SinkControl {
    Continue,
    Stop,
}

struct CaptureShared {
    stop: AtomicBool,
    status: Mutex<SourceStatus>,
}

impl CaptureShared {
    fn status(&self) -> MutexGuard<'_, SourceStatus> {
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Time between reconnection attempts after an unplug.
const RECONNECT_INTERVAL: Duration = Duration::from_millis(500);

/// A source running on its own thread; stopping (or dropping) this joins it.
pub struct CaptureThread {
    shared: Arc<CaptureShared>,
    handle: Option<JoinHandle<()>>,
}

impl CaptureThread {
    /// Starts reading `source` on a new thread, calling `sink` with every frame
    /// and the accelerometer samples received since the previous one. The sink
    /// runs on the capture thread: it should hand the frame on (convert and
    /// queue), not process it.
    pub fn start<F>(mut source: Box<dyn FrameSource>, mut sink: F) -> Result<Self, SourceError>
    where
        F: FnMut(&Frame<'_>, &[AccelSample]) -> SinkControl + Send + 'static,
    {
        let shared = Arc::new(CaptureShared {
            stop: AtomicBool::new(false),
            status: Mutex::new(SourceStatus {
                state: SourceState::Streaming,
                frames: 0,
                disconnects: 0,
                message: None,
                intrinsics: None,
            }),
        });
        let thread_shared = shared.clone();
        let name = source.description();
        let handle = std::thread::Builder::new()
            .name("vrparity-capture".into())
            .spawn(move || {
                let shared = thread_shared;
                let body = std::panic::AssertUnwindSafe(|| {
                    capture_loop(&shared, source.as_mut(), &mut sink)
                });
                if let Err(payload) = std::panic::catch_unwind(body) {
                    let mut s = shared.status();
                    s.state = SourceState::Failed;
                    s.message = Some(format!(
                        "{name}: the capture thread panicked: {}",
                        panic_text(payload.as_ref())
                    ));
                }
            })
            .map_err(|e| SourceError::Open(format!("cannot start the capture thread: {e}")))?;
        Ok(CaptureThread {
            shared,
            handle: Some(handle),
        })
    }

    pub fn status(&self) -> SourceStatus {
        self.shared.status().clone()
    }

    /// True once the thread ended (file end, failure, sink stop).
    pub fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(|h| h.is_finished())
    }

    /// Waits for the thread to end by itself (a file source's end) and
    /// returns the final status.
    pub fn join(mut self) -> SourceStatus {
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        self.status()
    }

    /// Asks the thread to stop after the frame it is reading, and joins it.
    pub fn stop(mut self) -> SourceStatus {
        self.stop_and_join();
        self.status()
    }

    fn stop_and_join(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for CaptureThread {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_owned()
    }
}

fn capture_loop<F>(shared: &CaptureShared, source: &mut dyn FrameSource, sink: &mut F)
where
    F: FnMut(&Frame<'_>, &[AccelSample]) -> SinkControl,
{
    let mut accel = Vec::new();
    let finish = |state: SourceState, message: Option<String>| {
        let mut s = shared.status();
        s.state = state;
        if message.is_some() {
            s.message = message;
        }
    };
    loop {
        if shared.stop.load(Ordering::Relaxed) {
            return finish(SourceState::Stopped, None);
        }
        accel.clear();
        match source.next_frame(&mut accel) {
            Ok(Some(frame)) => {
                {
                    let mut s = shared.status();
                    s.state = SourceState::Streaming;
                    s.frames += 1;
                    s.intrinsics = frame.intrinsics;
                }
                let control = sink(&frame, &accel);
                if control == SinkControl::Stop {
                    return finish(SourceState::Stopped, None);
                }
            }
            Ok(None) => return finish(SourceState::Ended, None),
            Err(SourceError::Disconnected(m)) => {
                {
                    let mut s = shared.status();
                    s.state = SourceState::Reconnecting;
                    s.disconnects += 1;
                    s.message = Some(m.clone());
                }
                loop {
                    if shared.stop.load(Ordering::Relaxed) {
                        return finish(SourceState::Stopped, None);
                    }
                    match source.reconnect() {
                        Ok(true) => {
                            let mut s = shared.status();
                            s.state = SourceState::Streaming;
                            s.message =
                                Some(format!("{}: reconnected after: {m}", source.description()));
                            break;
                        }
                        Ok(false) => return finish(SourceState::Failed, Some(m)),
                        Err(SourceError::Disconnected(_)) => std::thread::sleep(RECONNECT_INTERVAL),
                        Err(e) => return finish(SourceState::Failed, Some(e.to_string())),
                    }
                }
            }
            Err(e) => return finish(SourceState::Failed, Some(e.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PixelFormat;
    use nalgebra::Vector3;
    use std::collections::VecDeque;

    #[test]
    fn source_strings_parse_into_kinds_and_options() {
        let p = |s: &str| SourceSpec::parse(s).unwrap();
        assert_eq!(p("realsense").kind, SourceKind::RealSense { serial: None });
        assert_eq!(
            p("realsense:123456789012").kind,
            SourceKind::RealSense {
                serial: Some("123456789012".into())
            }
        );
        assert_eq!(p("uvc:2").kind, SourceKind::Uvc { index: 2 });
        assert_eq!(
            p("recording:/data/a b.db3").kind,
            SourceKind::Recording {
                path: "/data/a b.db3".into()
            }
        );
        // Windows paths keep their drive colon.
        assert_eq!(
            p(r"video:C:\clips\lab.avi").kind,
            SourceKind::Video {
                path: r"C:\clips\lab.avi".into()
            }
        );
        let spec = p("uvc:0?mode=1920x1080@15&intrinsics=cam.yml&pace=max&clock=live");
        assert_eq!(
            spec.options,
            SourceOptions {
                mode: Some(ColorMode {
                    width: 1920,
                    height: 1080,
                    fps: 15
                }),
                intrinsics_file: Some("cam.yml".into()),
                pace: Pace::Max,
                clock: FileClock::Live,
            }
        );
        assert_eq!(p("realsense").options, SourceOptions::default());
    }

    #[test]
    fn bad_source_strings_say_what_is_wrong() {
        for (s, needle) in [
            ("", "empty"),
            ("webcam:0", "unknown source kind \"webcam\""),
            ("uvc", "uvc needs index"),
            ("uvc:-1", "not a non-negative integer"),
            ("video:", "video needs path"),
            ("realsense:", "empty serial"),
            ("uvc:0?mode=1280x720", "mode \"1280x720\""),
            ("uvc:0?mode=0x720@30", "mode"),
            ("uvc:0?fps=30", "unknown option \"fps\""),
            // Failed before: "unknown option \"intrinsics\"; expected … intrinsics".
            ("uvc:0?intrinsics=", "intrinsics= needs a file path"),
            ("video:a.avi?pace=slow", "pace \"slow\""),
            ("video:a.avi?clock", "not key=value"),
        ] {
            match SourceSpec::parse(s) {
                Err(SourceError::Spec(m)) => assert!(m.contains(needle), "{s:?}: {m}"),
                other => panic!("{s:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn sources_without_their_feature_say_so() {
        #[cfg(not(feature = "realsense"))]
        {
            let e = crate::camera::open_source(&SourceSpec::parse("realsense").unwrap())
                .err()
                .unwrap();
            assert!(
                matches!(&e, SourceError::NotCompiled(m) if m.contains("RealSense support is not compiled in")),
                "{e}"
            );
        }
        #[cfg(not(feature = "uvc"))]
        {
            let e = crate::camera::open_source(&SourceSpec::parse("uvc:0").unwrap())
                .err()
                .unwrap();
            assert!(
                matches!(&e, SourceError::NotCompiled(m) if m.contains("`uvc`")),
                "{e}"
            );
        }
    }

    /// A scripted source: each step is a frame, an end, or an error.
    enum Step {
        Frame(i64),
        Fail(SourceError),
    }

    struct Scripted {
        steps: VecDeque<Step>,
        reconnects: VecDeque<Result<bool, SourceError>>,
        pixels: Vec<u8>,
    }

    impl FrameSource for Scripted {
        fn description(&self) -> String {
            "scripted".into()
        }
        fn next_frame(
            &mut self,
            accel: &mut Vec<AccelSample>,
        ) -> Result<Option<Frame<'_>>, SourceError> {
            match self.steps.pop_front() {
                None => Ok(None),
                Some(Step::Fail(e)) => Err(e),
                Some(Step::Frame(t)) => {
                    accel.push(AccelSample {
                        timestamp_us: t,
                        camera_cv: Vector3::new(0.0, -9.8, 0.0),
                    });
                    Ok(Some(Frame {
                        timestamp_us: t,
                        layout: FrameLayout {
                            width: 2,
                            height: 1,
                            stride_bytes: 2,
                            format: PixelFormat::Gray8,
                        },
                        data: &self.pixels,
                        intrinsics: None,
                    }))
                }
            }
        }
        fn reconnect(&mut self) -> Result<bool, SourceError> {
            self.reconnects.pop_front().unwrap_or(Ok(false))
        }
    }

    fn run(
        steps: Vec<Step>,
        reconnects: Vec<Result<bool, SourceError>>,
    ) -> (SourceStatus, Vec<i64>) {
        let source = Scripted {
            steps: steps.into(),
            reconnects: reconnects.into(),
            pixels: vec![1, 2],
        };
        let (tx, rx) = std::sync::mpsc::channel();
        let capture = CaptureThread::start(Box::new(source), move |frame, accel| {
            assert_eq!(accel.len(), 1, "the frame's own motion sample");
            tx.send(frame.timestamp_us).unwrap();
            SinkControl::Continue
        })
        .unwrap();
        let status = capture.join();
        (status, rx.iter().collect())
    }

    #[test]
    fn the_capture_thread_reports_end_failure_and_reconnection() {
        let (status, frames) = run(vec![Step::Frame(1), Step::Frame(2)], vec![]);
        assert_eq!((status.state, status.frames), (SourceState::Ended, 2));
        assert_eq!(frames, [1, 2]);

        let (status, frames) = run(
            vec![
                Step::Frame(1),
                Step::Fail(SourceError::Stream("recording ended early".into())),
                Step::Frame(3),
            ],
            vec![],
        );
        assert_eq!(status.state, SourceState::Failed);
        assert_eq!(status.message.as_deref(), Some("recording ended early"));
        assert_eq!(frames, [1]);

        // Unplugged, not back at the first attempt, back at the second.
        let (status, frames) = run(
            vec![
                Step::Frame(1),
                Step::Fail(SourceError::Disconnected("unplugged".into())),
                Step::Frame(5),
            ],
            vec![Err(SourceError::Disconnected("not yet".into())), Ok(true)],
        );
        assert_eq!((status.state, status.disconnects), (SourceState::Ended, 1));
        assert!(status
            .message
            .unwrap()
            .contains("reconnected after: unplugged"));
        assert_eq!(frames, [1, 5]);

        // A source that cannot come back fails with the unplug message.
        let (status, _) = run(
            vec![Step::Fail(SourceError::Disconnected("unplugged".into()))],
            vec![Ok(false)],
        );
        assert_eq!(status.state, SourceState::Failed);
        assert_eq!(status.message.as_deref(), Some("unplugged"));
    }

    #[test]
    fn stopping_ends_an_endless_source() {
        struct Endless(Vec<u8>, i64);
        impl FrameSource for Endless {
            fn description(&self) -> String {
                "endless".into()
            }
            fn next_frame(
                &mut self,
                _accel: &mut Vec<AccelSample>,
            ) -> Result<Option<Frame<'_>>, SourceError> {
                self.1 += 1;
                Ok(Some(Frame {
                    timestamp_us: self.1,
                    layout: FrameLayout {
                        width: 1,
                        height: 1,
                        stride_bytes: 1,
                        format: PixelFormat::Gray8,
                    },
                    data: &self.0,
                    intrinsics: None,
                }))
            }
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(0);
        let capture = CaptureThread::start(Box::new(Endless(vec![0], 0)), move |f, _| {
            // Blocks until the test takes the frame: the test paces the source.
            let _ = tx.send(f.timestamp_us);
            SinkControl::Continue
        })
        .unwrap();
        assert_eq!(rx.recv().unwrap(), 1);
        assert_eq!(rx.recv().unwrap(), 2);
        assert_eq!(capture.status().state, SourceState::Streaming);
        // Drop the receiver first so a sink blocked in send returns.
        drop(rx);
        let status = capture.stop();
        assert_eq!(status.state, SourceState::Stopped);
        assert!(status.frames >= 2);
    }
}
