//! UVC webcams and video files through OpenCV's videoio (feature `uvc`).
//!
//! Timestamps: a webcam frame is stamped when `grab` returns (host arrival,
//! plugin clock), before decoding; the exposure happened earlier by the
//! camera's transfer latency, which the calibration's `camera_latency_us`
//! compensates. A video file's frames carry the file's presentation time
//! (`CAP_PROP_POS_MSEC`), unchanged or shifted to start now ([`FileClock`]).

use super::clock;
use super::intrinsics_file::load_intrinsics;
use super::source::{
    AccelSample, FileClock, Frame, FrameSource, Pace, SourceError, SourceKind, SourceSpec,
};
use super::{FrameLayout, PixelFormat};
use crate::geometry::CameraIntrinsics;
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
use opencv::videoio::{self, VideoCapture, VideoCaptureTrait, VideoCaptureTraitConst};
use std::path::PathBuf;
use std::time::Instant;

enum Input {
    Webcam { index: u32 },
    File { path: PathBuf },
}

/// A webcam or a video file.
pub struct UvcSource {
    capture: VideoCapture,
    input: Input,
    intrinsics: Option<CameraIntrinsics>,
    pace: Pace,
    clock: FileClock,
    mat: Mat,
    /// Continuous copy when OpenCV hands out a non-continuous Mat (rare).
    contiguous: Mat,
    /// First frame's file time (µs) and the plugin time it was delivered at.
    file_start: Option<(i64, i64, Instant)>,
    frames: u64,
}

fn cv_err(what: &str, e: opencv::Error) -> String {
    format!("OpenCV {what}: {e}")
}

impl UvcSource {
    pub fn open(spec: &SourceSpec) -> Result<Self, SourceError> {
        let input = match &spec.kind {
            SourceKind::Uvc { index } => Input::Webcam { index: *index },
            SourceKind::Video { path } => Input::File { path: path.clone() },
            other => {
                return Err(SourceError::Open(format!(
                    "{other:?} is not a UVC camera or video file"
                )))
            }
        };
        let intrinsics = spec
            .options
            .intrinsics_file
            .as_deref()
            .map(load_intrinsics)
            .transpose()
            .map_err(SourceError::Open)?;
        let name = describe(&input);
        let open_err = |m: String| SourceError::Open(format!("{name}: {m}"));
        let mut capture = match &input {
            Input::Webcam { index } => {
                let index = i32::try_from(*index)
                    .map_err(|_| open_err(format!("index {index} is too large")))?;
                VideoCapture::new(index, videoio::CAP_ANY)
            }
            Input::File { path } => {
                if !path.is_file() {
                    return Err(open_err("no such file".into()));
                }
                VideoCapture::from_file(path, videoio::CAP_ANY)
            }
        }
        .map_err(|e| open_err(cv_err("VideoCapture", e)))?;
        if !capture.is_opened().unwrap_or(false) {
            return Err(open_err(match input {
                Input::Webcam { .. } => "no such camera, or it is in use".into(),
                Input::File { .. } => "OpenCV cannot decode this file".into(),
            }));
        }
        if let (Input::Webcam { .. }, Some(mode)) = (&input, spec.options.mode) {
            // Drivers pick the nearest mode they have; checked on the first frame.
            for (prop, v) in [
                (videoio::CAP_PROP_FRAME_WIDTH, mode.width),
                (videoio::CAP_PROP_FRAME_HEIGHT, mode.height),
                (videoio::CAP_PROP_FPS, mode.fps),
            ] {
                capture
                    .set(prop, v as f64)
                    .map_err(|e| open_err(cv_err("set mode", e)))?;
            }
        }
        Ok(UvcSource {
            capture,
            input,
            intrinsics,
            pace: spec.options.pace,
            clock: spec.options.clock,
            mat: Mat::default(),
            contiguous: Mat::default(),
            file_start: None,
            frames: 0,
        })
    }
}

fn describe(input: &Input) -> String {
    match input {
        Input::Webcam { index } => format!("webcam uvc:{index}"),
        Input::File { path } => format!("video {}", path.display()),
    }
}

impl FrameSource for UvcSource {
    fn description(&self) -> String {
        describe(&self.input)
    }

    fn next_frame(
        &mut self,
        _accel: &mut Vec<AccelSample>,
    ) -> Result<Option<Frame<'_>>, SourceError> {
        let name = describe(&self.input);
        let stream_err = |m: String| SourceError::Stream(format!("{name}: {m}"));
        let grabbed = self
            .capture
            .grab()
            .map_err(|e| stream_err(cv_err("grab", e)))?;
        let arrival = Instant::now();
        if !grabbed {
            return match self.input {
                Input::File { .. } => Ok(None),
                // A webcam that stops delivering was unplugged (or its driver died).
                Input::Webcam { .. } => Err(SourceError::Disconnected(format!(
                    "{name}: the camera stopped delivering frames (unplugged?)"
                ))),
            };
        }
        let timestamp_us = match self.input {
            Input::Webcam { .. } => clock::instant_to_us(arrival),
            Input::File { .. } => {
                // The frame just read is number POS_FRAMES − 1 ("the frame to
                // be decoded next" is documented for every backend; POS_MSEC is
                // the current frame's time with FFmpeg but the next one's with
                // OpenCV's own MJPEG reader).
                let next = self
                    .capture
                    .get(videoio::CAP_PROP_POS_FRAMES)
                    .map_err(|e| stream_err(cv_err("CAP_PROP_POS_FRAMES", e)))?;
                let fps = self
                    .capture
                    .get(videoio::CAP_PROP_FPS)
                    .map_err(|e| stream_err(cv_err("CAP_PROP_FPS", e)))?;
                let ms = if next >= 1.0 && fps > 0.0 && fps.is_finite() {
                    (next - 1.0) * 1000.0 / fps
                } else {
                    self.capture
                        .get(videoio::CAP_PROP_POS_MSEC)
                        .map_err(|e| stream_err(cv_err("CAP_PROP_POS_MSEC", e)))?
                };
                if !ms.is_finite() {
                    return Err(stream_err(format!("frame time {ms} ms is not finite")));
                }
                let file_us = (ms * 1000.0).round() as i64;
                let &mut (first_file_us, first_plugin_us, started) = self
                    .file_start
                    .get_or_insert((file_us, clock::now_us(), arrival));
                if self.pace == Pace::Realtime {
                    if let Some(wait) =
                        clock::pace_wait(started, first_file_us, file_us, Instant::now())
                    {
                        std::thread::sleep(wait);
                    }
                }
                match self.clock {
                    FileClock::File => file_us,
                    FileClock::Live => clock::rebase_us(file_us, first_file_us, first_plugin_us),
                }
            }
        };
        let retrieved = self
            .capture
            .retrieve(&mut self.mat, 0)
            .map_err(|e| stream_err(cv_err("retrieve", e)))?;
        if !retrieved || self.mat.empty() {
            return Err(stream_err(format!(
                "frame {} could not be decoded",
                self.frames
            )));
        }
        self.frames += 1;
        let format = match self.mat.typ() {
            t if t == opencv::core::CV_8UC3 => PixelFormat::Bgr24,
            t if t == opencv::core::CV_8UC1 => PixelFormat::Gray8,
            t => {
                return Err(stream_err(format!(
                    "OpenCV delivered pixels of type {t}, expected 8-bit BGR or grey"
                )))
            }
        };
        let mat = if self.mat.is_continuous() {
            &self.mat
        } else {
            self.contiguous = self
                .mat
                .try_clone()
                .map_err(|e| stream_err(cv_err("clone", e)))?;
            &self.contiguous
        };
        let (width, height) = (mat.cols() as u32, mat.rows() as u32);
        if let Some(c) = &self.intrinsics {
            if (c.width, c.height) != (width, height) {
                return Err(stream_err(format!(
                    "frames are {width}x{height} but the intrinsics file is for {}x{}",
                    c.width, c.height
                )));
            }
        }
        let data = mat
            .data_bytes()
            .map_err(|e| stream_err(cv_err("data", e)))?;
        Ok(Some(Frame {
            timestamp_us,
            layout: FrameLayout {
                width,
                height,
                stride_bytes: (width as usize * format.bytes_per_pixel()) as i64,
                format,
            },
            data,
            intrinsics: self.intrinsics,
        }))
    }

    fn reconnect(&mut self) -> Result<bool, SourceError> {
        let Input::Webcam { index } = self.input else {
            return Ok(false);
        };
        let name = describe(&self.input);
        let capture = VideoCapture::new(index as i32, videoio::CAP_ANY)
            .map_err(|e| SourceError::Open(format!("{name}: {}", cv_err("VideoCapture", e))))?;
        if capture.is_opened().unwrap_or(false) {
            self.capture = capture;
            Ok(true)
        } else {
            Err(SourceError::Disconnected(format!("{name}: not back yet")))
        }
    }
}
