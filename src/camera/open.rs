//! The source factory: turns a [`SourceSpec`] into the frame source it
//! names. It lives beside the trait's file, not in it, so that `source.rs`
//! does not import its implementations.

use super::source::{FrameSource, RealSenseDevice, SourceError, SourceKind, SourceSpec};

/// Opens the source a spec names. Sources whose feature is not compiled in
/// give [`SourceError::NotCompiled`] naming the feature.
pub fn open_source(spec: &SourceSpec) -> Result<Box<dyn FrameSource>, SourceError> {
    match &spec.kind {
        SourceKind::RealSense { .. } | SourceKind::Recording { .. } => open_realsense(spec),
        SourceKind::Uvc { .. } | SourceKind::Video { .. } => open_uvc(spec),
    }
}

#[cfg(feature = "realsense")]
fn open_realsense(spec: &SourceSpec) -> Result<Box<dyn FrameSource>, SourceError> {
    Ok(Box::new(super::realsense::RealSenseSource::open(spec)?))
}

#[cfg(not(feature = "realsense"))]
fn open_realsense(_spec: &SourceSpec) -> Result<Box<dyn FrameSource>, SourceError> {
    Err(not_compiled_realsense())
}

#[cfg(not(feature = "realsense"))]
fn not_compiled_realsense() -> SourceError {
    SourceError::NotCompiled(
        "RealSense support is not compiled in: this build of vrparity was made without the \
         `realsense` cargo feature (see docs/cameras.md); a D435i can still be opened as a \
         webcam with uvc:<index>"
            .into(),
    )
}

#[cfg(feature = "uvc")]
fn open_uvc(spec: &SourceSpec) -> Result<Box<dyn FrameSource>, SourceError> {
    Ok(Box::new(super::uvc::UvcSource::open(spec)?))
}

#[cfg(not(feature = "uvc"))]
fn open_uvc(_spec: &SourceSpec) -> Result<Box<dyn FrameSource>, SourceError> {
    Err(SourceError::NotCompiled(
        "UVC camera and video file support is not compiled in: this build of vrparity was \
         made without the `uvc` cargo feature (see docs/cameras.md)"
            .into(),
    ))
}

/// The connected RealSense devices, or [`SourceError::NotCompiled`] in a
/// build without the `realsense` feature.
pub fn realsense_devices() -> Result<Vec<RealSenseDevice>, SourceError> {
    #[cfg(feature = "realsense")]
    return super::realsense::list_devices();
    #[cfg(not(feature = "realsense"))]
    Err(not_compiled_realsense())
}
