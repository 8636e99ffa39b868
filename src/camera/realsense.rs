//! Intel RealSense cameras and recordings through realsense-rust (feature
//! `realsense`): the colour stream with the device's factory intrinsics, and
//! the accelerometer (D435i) brought into the colour camera's frame.
//!
//! Timestamps (see docs/cameras.md): a live device stamps frames in its
//! global-time domain (the camera clock, continuously mapped by librealsense
//! onto the host's wall clock, at the middle of exposure); those are mapped
//! onto the plugin clock by the current wall-clock/plugin-clock offset. Frames
//! in the hardware or an unknown domain are stamped at arrival. Recordings
//! keep the recorded timeline (or start now, `clock=live`).

use super::clock;
use super::source::{
    AccelSample, ColorMode, FileClock, Frame, FrameSource, Pace, SourceError, SourceKind,
    SourceSpec,
};
use super::{FrameLayout, PixelFormat};
use crate::geometry::CameraIntrinsics;
use nalgebra::{Matrix3, Vector3};
use realsense_rust::base::Rs2Intrinsics;
use realsense_rust::config::Config;
use realsense_rust::context::Context;
use realsense_rust::device::Device;
use realsense_rust::frame::{AccelFrame, ColorFrame, FrameEx};
use realsense_rust::kind::{
    Rs2CameraInfo, Rs2DistortionModel, Rs2Format, Rs2StreamKind, Rs2TimestampDomain,
};
use realsense_rust::pipeline::{ActivePipeline, InactivePipeline};
use realsense_rust::stream_profile::StreamProfile;
use std::collections::HashSet;
use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long a live device may stay silent before it counts as unplugged.
const LIVE_TIMEOUT: Duration = Duration::from_secs(3);
/// How long a recording may stay silent before it counts as ended.
const FILE_TIMEOUT: Duration = Duration::from_millis(1500);
/// Colour frames missing at the end of a recording before it "ended early".
const EARLY_END_FRAMES: f64 = 3.0;

enum Target {
    Device {
        serial: Option<String>,
    },
    File {
        path: PathBuf,
        duration_us: Option<i64>,
    },
}

/// A RealSense device or recording, streaming.
pub struct RealSenseSource {
    context: Context,
    pipeline: Option<ActivePipeline>,
    target: Target,
    mode: ColorMode,
    clock: FileClock,
    description: String,
    intrinsics: Option<CameraIntrinsics>,
    /// Rotation from the accelerometer's frame to the colour camera's (OpenCV axes).
    color_from_accel: Matrix3<f64>,
    /// Why `color_from_accel` is what it is, when it is not the device's own.
    extrinsics_note: Option<String>,
    buffer: Vec<u8>,
    layout: Option<FrameLayout>,
    frames: u64,
    /// The first file time seen (any stream) and the plugin time then (`clock=live`).
    file_origin: Option<(i64, i64)>,
    /// File times of the first and the last colour frame.
    first_color_us: Option<i64>,
    last_color_us: i64,
}

fn rs_err(what: &str, e: impl std::fmt::Display) -> String {
    format!("librealsense: {what}: {e}")
}

impl RealSenseSource {
    pub fn open(spec: &SourceSpec) -> Result<Self, SourceError> {
        let target = match &spec.kind {
            SourceKind::RealSense { serial } => Target::Device {
                serial: serial.clone(),
            },
            SourceKind::Recording { path } => {
                if !path.is_file() {
                    return Err(SourceError::Open(format!(
                        "recording {}: no such file",
                        path.display()
                    )));
                }
                if spec.options.pace == Pace::Max {
                    return Err(SourceError::Open(format!(
                        "recording {}: pace=max is not supported, librealsense plays recordings in real time",
                        path.display()
                    )));
                }
                Target::File {
                    path: path.clone(),
                    duration_us: recording_duration_us(path).ok(),
                }
            }
            other => {
                return Err(SourceError::Open(format!(
                    "{other:?} is not a RealSense source"
                )))
            }
        };
        if spec.options.intrinsics_file.is_some() {
            return Err(SourceError::Open(
                "RealSense sources use the device's factory intrinsics: drop intrinsics=".into(),
            ));
        }
        let context =
            Context::new().map_err(|e| SourceError::Open(rs_err("cannot create a context", e)))?;
        let mut source = RealSenseSource {
            context,
            pipeline: None,
            target,
            mode: spec.options.mode.unwrap_or(ColorMode::DEFAULT),
            clock: spec.options.clock,
            description: String::new(),
            intrinsics: None,
            color_from_accel: Matrix3::identity(),
            extrinsics_note: None,
            buffer: Vec::new(),
            layout: None,
            frames: 0,
            file_origin: None,
            first_color_us: None,
            last_color_us: 0,
        };
        source.description = source.target_name();
        source.start().map_err(|e| match e {
            SourceError::Disconnected(m) => SourceError::Open(m),
            e => e,
        })?;
        Ok(source)
    }

    fn target_name(&self) -> String {
        match &self.target {
            Target::Device { serial: Some(s) } => format!("RealSense {s}"),
            Target::Device { serial: None } => "RealSense".into(),
            Target::File { path, .. } => format!("recording {}", path.display()),
        }
    }

    /// The serial to open: the one asked for, or the first device's.
    fn find_device(&self) -> Result<(Device, String), SourceError> {
        let Target::Device { serial } = &self.target else {
            return Err(SourceError::Open("not a device".into()));
        };
        for device in self.context.query_devices(HashSet::new()) {
            let found = info(&device, Rs2CameraInfo::SerialNumber);
            if serial.as_ref().is_none_or(|s| *s == found) {
                return Ok((device, found));
            }
        }
        Err(SourceError::Disconnected(match serial {
            Some(s) => format!("RealSense {s}: not connected"),
            None => "no RealSense device is connected".into(),
        }))
    }

    fn start(&mut self) -> Result<(), SourceError> {
        self.pipeline = None;
        let name = self.target_name();
        let open = |m: String| SourceError::Open(format!("{name}: {m}"));
        let mut config = Config::new();
        match &self.target {
            Target::File { path, .. } => {
                config
                    .enable_device_from_file(path, false)
                    .map_err(|e| open(rs_err("enable_device_from_file", e)))?;
            }
            Target::Device { .. } => {
                let (device, serial) = self.find_device()?;
                let has_accel = device.sensors().iter().any(|s| {
                    s.stream_profiles()
                        .iter()
                        .any(|p| p.kind() == Rs2StreamKind::Accel)
                });
                let serial_c = CString::new(serial.clone())
                    .map_err(|_| open("serial contains a NUL byte".into()))?;
                config
                    .enable_device_from_serial(&serial_c)
                    .map_err(|e| open(rs_err("enable_device_from_serial", e)))?;
                config
                    .enable_stream(
                        Rs2StreamKind::Color,
                        None,
                        self.mode.width as usize,
                        self.mode.height as usize,
                        Rs2Format::Rgb8,
                        self.mode.fps as usize,
                    )
                    .map_err(|e| open(rs_err("colour stream", e)))?;
                if has_accel {
                    config
                        .enable_stream(Rs2StreamKind::Accel, None, 0, 0, Rs2Format::MotionXyz32F, 0)
                        .map_err(|e| open(rs_err("accelerometer stream", e)))?;
                }
                self.description =
                    format!("RealSense {} {serial}", info(&device, Rs2CameraInfo::Name));
            }
        }
        let pipeline =
            InactivePipeline::try_from(&self.context).map_err(|e| open(rs_err("pipeline", e)))?;
        let active = pipeline.start(Some(config)).map_err(|e| {
            open(format!(
                "{} (mode {}; `vrparity cameras` lists the modes)",
                rs_err("cannot start streaming", e),
                self.mode
            ))
        })?;
        let streams = active.profile().streams();
        let color = streams
            .iter()
            .find(|p| p.kind() == Rs2StreamKind::Color)
            .ok_or_else(|| open("no colour stream".into()))?;
        let intrinsics = color
            .intrinsics()
            .map_err(|e| open(rs_err("colour intrinsics", e)))?;
        self.intrinsics = Some(intrinsics_from_rs(&intrinsics).map_err(open)?);
        let accel = streams.iter().find(|p| p.kind() == Rs2StreamKind::Accel);
        (self.color_from_accel, self.extrinsics_note) = match accel {
            None => (Matrix3::identity(), Some("no accelerometer stream".into())),
            Some(a) => color_from_accel(a, color),
        };
        self.pipeline = Some(active);
        Ok(())
    }

    /// Why the accelerometer-to-colour rotation is not the device's own, if it is not.
    pub fn extrinsics_note(&self) -> Option<&str> {
        self.extrinsics_note.as_deref()
    }

    fn wait(&mut self) -> Result<Option<realsense_rust::frame::CompositeFrame>, SourceError> {
        let live = matches!(self.target, Target::Device { .. });
        let timeout = if live { LIVE_TIMEOUT } else { FILE_TIMEOUT };
        let name = self.description.clone();
        let Some(pipeline) = self.pipeline.as_mut() else {
            return Err(SourceError::Disconnected(format!("{name}: not streaming")));
        };
        match pipeline.wait(Some(timeout)) {
            Ok(frames) => Ok(Some(frames)),
            Err(realsense_rust::pipeline::FrameWaitError::DidTimeoutBeforeFrameArrival) => {
                if live {
                    Err(SourceError::Disconnected(format!(
                        "{name}: no frame for {} s (unplugged?)",
                        timeout.as_secs()
                    )))
                } else {
                    Ok(None)
                }
            }
            Err(e) if live => Err(SourceError::Disconnected(format!(
                "{name}: {e} (unplugged?)"
            ))),
            Err(e) => Err(SourceError::Stream(format!("{name}: {e}"))),
        }
    }

    /// A recording stopped delivering: its end, or an early end if colour
    /// frames stop well before the recording does.
    fn file_end(&self) -> Result<Option<Frame<'_>>, SourceError> {
        let Target::File { duration_us, .. } = &self.target else {
            return Ok(None);
        };
        let interval_us = 1e6 / self.mode_fps();
        let span_us = self
            .first_color_us
            .map_or(0, |first| self.last_color_us.saturating_sub(first));
        if let Some(duration_us) = *duration_us {
            let missing = duration_us.saturating_sub(span_us) as f64 / interval_us;
            if self.frames == 0 || missing > EARLY_END_FRAMES {
                return Err(SourceError::Stream(format!(
                    "{}: the recording ended early: colour frames stop after {} frames ({:.2} s) of a {:.2} s recording",
                    self.description,
                    self.frames,
                    span_us as f64 * 1e-6,
                    duration_us as f64 * 1e-6
                )));
            }
        }
        Ok(None)
    }

    fn mode_fps(&self) -> f64 {
        self.pipeline
            .as_ref()
            .and_then(|p| {
                p.profile()
                    .streams()
                    .iter()
                    .find(|s| s.kind() == Rs2StreamKind::Color)
                    .map(|s| s.framerate() as f64)
            })
            .filter(|f| *f > 0.0)
            .unwrap_or(self.mode.fps as f64)
    }
}

fn info(device: &Device, what: Rs2CameraInfo) -> String {
    device
        .info(what)
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The recording's length from librealsense's playback device (µs).
fn recording_duration_us(path: &Path) -> Result<i64, String> {
    use realsense_sys as sys;
    let path_c = CString::new(path.to_string_lossy().as_bytes()).map_err(|e| e.to_string())?;
    let take_error = |err: *mut sys::rs2_error| -> Result<(), String> {
        if err.is_null() {
            return Ok(());
        }
        // SAFETY: err is a live error object from librealsense; freed once here.
        let m = unsafe {
            let m = std::ffi::CStr::from_ptr(sys::rs2_get_error_message(err))
                .to_string_lossy()
                .into_owned();
            sys::rs2_free_error(err);
            m
        };
        Err(m)
    };
    // SAFETY: plain C API calls on objects created here and released before
    // returning; every error object is checked and freed.
    unsafe {
        let mut err = std::ptr::null_mut();
        let ctx = sys::rs2_create_context(sys::RS2_API_VERSION as i32, &mut err);
        take_error(err)?;
        let mut err = std::ptr::null_mut();
        let device = sys::rs2_context_add_device(ctx, path_c.as_ptr(), &mut err);
        let result = take_error(err).and_then(|()| {
            let mut err = std::ptr::null_mut();
            let ns = sys::rs2_playback_get_duration(device, &mut err);
            take_error(err).map(|()| (ns / 1000) as i64)
        });
        if !device.is_null() {
            sys::rs2_delete_device(device);
            let mut err = std::ptr::null_mut();
            sys::rs2_context_remove_device(ctx, path_c.as_ptr(), &mut err);
            let _ = take_error(err);
        }
        sys::rs2_delete_context(ctx);
        result
    }
}

/// Factory intrinsics as our pinhole + OpenCV distortion. librealsense's
/// pixel convention (ppx, ppy at integer pixel centres) is OpenCV's; its
/// Brown-Conrady coefficients are OpenCV's (k1, k2, p1, p2, k3).
pub fn intrinsics_from_rs(i: &Rs2Intrinsics) -> Result<CameraIntrinsics, String> {
    let d = i.distortion();
    let coeffs = d.coeffs.map(f64::from);
    let zero = coeffs.iter().all(|c| *c == 0.0);
    let distortion = match d.model {
        Rs2DistortionModel::BrownConrady | Rs2DistortionModel::None => coeffs,
        _ if zero => [0.0; 5],
        // The D4xx colour sensor reports (modified / inverse) Brown-Conrady
        // with small coefficients; the forward model is their first-order match.
        Rs2DistortionModel::BrownConradyModified | Rs2DistortionModel::BrownConradyInverse => {
            coeffs
        }
        other => return Err(format!("unsupported distortion model {other:?}")),
    };
    let c = CameraIntrinsics {
        width: i.width() as u32,
        height: i.height() as u32,
        fx: i.fx() as f64,
        fy: i.fy() as f64,
        cx: i.ppx() as f64,
        cy: i.ppy() as f64,
        distortion,
    };
    c.validate()?;
    Ok(c)
}

/// The rotation from the accelerometer to the colour camera, from the
/// device's extrinsics; identity when it has none (the D435i's IMU axes are
/// the depth camera's, within about a degree of the colour camera's).
fn color_from_accel(
    accel: &StreamProfile,
    color: &StreamProfile,
) -> (Matrix3<f64>, Option<String>) {
    match accel.extrinsics(color) {
        // librealsense stores the rotation column-major.
        Ok(e) => (
            Matrix3::from_column_slice(&e.rotation().map(f64::from)),
            None,
        ),
        Err(e) => (
            Matrix3::identity(),
            Some(format!(
                "no accelerometer-to-colour extrinsics ({e}); assuming the IMU axes are the colour camera's"
            )),
        ),
    }
}

fn pixel_format(f: Rs2Format) -> Option<PixelFormat> {
    Some(match f {
        Rs2Format::Rgb8 => PixelFormat::Rgb24,
        Rs2Format::Bgr8 => PixelFormat::Bgr24,
        Rs2Format::Rgba8 => PixelFormat::Rgba32,
        Rs2Format::Bgra8 => PixelFormat::Bgra32,
        Rs2Format::Y8 => PixelFormat::Gray8,
        _ => return None,
    })
}

impl FrameSource for RealSenseSource {
    fn description(&self) -> String {
        self.description.clone()
    }

    fn next_frame(
        &mut self,
        accel: &mut Vec<AccelSample>,
    ) -> Result<Option<Frame<'_>>, SourceError> {
        let timestamp_us = loop {
            let Some(frames) = self.wait()? else {
                return self.file_end();
            };
            let arrival = Instant::now();
            for a in frames.frames_of_type::<AccelFrame>() {
                let v = a.acceleration();
                let reading = Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64);
                if let Some(t) = self.stamp(a.timestamp(), a.timestamp_domain(), arrival) {
                    accel.push(AccelSample {
                        timestamp_us: t,
                        camera_cv: self.color_from_accel * reading,
                    });
                }
            }
            let Some(color) = frames.frames_of_type::<ColorFrame>().into_iter().next() else {
                continue;
            };
            let name = &self.description;
            let format = color.stream_profile().format();
            let format = pixel_format(format).ok_or_else(|| {
                SourceError::Stream(format!("{name}: colour format {format:?} is not supported"))
            })?;
            let (w, h, stride) = (color.width(), color.height(), color.stride());
            let len = color.get_data_size();
            if stride < w * format.bytes_per_pixel() || len < stride * h {
                return Err(SourceError::Stream(format!(
                    "{name}: colour frame of {len} bytes does not hold {w}x{h} with stride {stride}"
                )));
            }
            // SAFETY: librealsense hands out `len` readable bytes that live as
            // long as `color`; they are copied out before it is dropped.
            let data = unsafe {
                std::slice::from_raw_parts(
                    (color.get_data() as *const std::ffi::c_void).cast::<u8>(),
                    len,
                )
            };
            self.buffer.clear();
            self.buffer.extend_from_slice(&data[..stride * h]);
            let Some(timestamp_us) =
                self.stamp(color.timestamp(), color.timestamp_domain(), arrival)
            else {
                return Err(SourceError::Stream(format!(
                    "{}: frame timestamp {} is not finite",
                    self.description,
                    color.timestamp()
                )));
            };
            if let Target::File { .. } = self.target {
                let file_us = (color.timestamp() * 1000.0).round() as i64;
                self.first_color_us.get_or_insert(file_us);
                self.last_color_us = file_us;
            }
            self.frames += 1;
            self.layout = Some(FrameLayout {
                width: w as u32,
                height: h as u32,
                stride_bytes: stride as i64,
                format,
            });
            break timestamp_us;
        };
        let layout = self
            .layout
            .ok_or_else(|| SourceError::Stream("no frame".into()))?;
        Ok(Some(Frame {
            timestamp_us,
            layout,
            data: &self.buffer,
            intrinsics: self.intrinsics,
        }))
    }

    fn reconnect(&mut self) -> Result<bool, SourceError> {
        if matches!(self.target, Target::File { .. }) {
            return Ok(false);
        }
        // Not back yet: the error is `Disconnected`, and the capture thread retries.
        self.start()?;
        Ok(true)
    }
}

impl RealSenseSource {
    /// A frame's time (ms in `domain`) on the plugin clock or the file's timeline.
    fn stamp(&mut self, ms: f64, domain: Rs2TimestampDomain, arrival: Instant) -> Option<i64> {
        if !ms.is_finite() {
            return None;
        }
        match self.target {
            Target::File { .. } => {
                let file_us = (ms * 1000.0).round() as i64;
                let (origin_file, origin_plugin) =
                    *self.file_origin.get_or_insert((file_us, clock::now_us()));
                Some(match self.clock {
                    FileClock::File => file_us,
                    FileClock::Live => clock::rebase_us(file_us, origin_file, origin_plugin),
                })
            }
            Target::Device { .. } => match domain {
                Rs2TimestampDomain::GlobalTime | Rs2TimestampDomain::SystemTime => {
                    clock::unix_ms_to_us(ms)
                }
                // The camera's own clock has an unknown origin: arrival time.
                _ => Some(clock::instant_to_us(arrival)),
            },
        }
    }
}

/// The connected devices with their colour modes and factory intrinsics.
pub fn list_devices() -> Result<Vec<super::source::RealSenseDevice>, SourceError> {
    use super::source::{RealSenseDevice, RealSenseMode};
    let context =
        Context::new().map_err(|e| SourceError::Open(rs_err("cannot create a context", e)))?;
    let mut out = Vec::new();
    for device in context.query_devices(HashSet::new()) {
        let mut modes = Vec::new();
        let mut has_accelerometer = false;
        for sensor in device.sensors() {
            for profile in sensor.stream_profiles() {
                match profile.kind() {
                    Rs2StreamKind::Accel => has_accelerometer = true,
                    Rs2StreamKind::Color => {
                        let intrinsics = profile
                            .intrinsics()
                            .ok()
                            .and_then(|i| intrinsics_from_rs(&i).ok());
                        let (width, height) = intrinsics.map_or((0, 0), |i| (i.width, i.height));
                        modes.push(RealSenseMode {
                            mode: ColorMode {
                                width,
                                height,
                                fps: profile.framerate().max(0) as u32,
                            },
                            format: format!("{:?}", profile.format()).to_uppercase(),
                            intrinsics,
                        });
                    }
                    _ => {}
                }
            }
        }
        modes.sort_by_key(|m| (m.mode.width, m.mode.height, m.mode.fps, m.format.clone()));
        modes.dedup();
        out.push(RealSenseDevice {
            name: info(&device, Rs2CameraInfo::Name),
            serial: info(&device, Rs2CameraInfo::SerialNumber),
            firmware: info(&device, Rs2CameraInfo::FirmwareVersion),
            has_accelerometer,
            color_modes: modes,
        });
    }
    Ok(out)
}
