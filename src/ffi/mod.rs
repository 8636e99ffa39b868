//! The C ABI of the vrparity Unity plugin (its version: [`VRP_ABI_VERSION`],
//! not repeated here so that it cannot go stale). Thin by design: it checks
//! and converts at the boundary (f32 Unity poses, OpenCV rvec/tvec, raw
//! pointers) and calls the calibration core, which never sees a raw pointer.
//!
//! Rules every exported function follows (modelled on rustls-ffi):
//! - a panic boundary with a typed fallback (`boundary.rs`): a panic becomes
//!   `VRP_STATUS_PANIC` plus a last-error message, never an abort;
//! - every pointer is checked for NULL (and alignment) before anything else;
//! - poses are checked: NaN/Inf gives `VRP_STATUS_NOT_FINITE`, a quaternion whose
//!   norm is not within 1e-3 of 1 gives `VRP_STATUS_NOT_UNIT_QUATERNION`, a
//!   nearly unit one is renormalised;
//! - enum-valued *inputs* are plain `uint32_t` typedefs with `#define`d values,
//!   so an out-of-range value from C is an `INVALID_ARGUMENT`, not undefined
//!   behaviour; `#[repr(u32)]` enums are only ever written by Rust.
//!
//! The header `include/vrparity.h` is generated from this module by cbindgen
//! (see `cbindgen.toml`, `tests/header.rs`); never edit it by hand.

#![deny(unsafe_op_in_unsafe_fn)]

#[macro_use]
mod boundary;
mod api;
mod context;
mod frames;
mod head_offset;
mod recorder;
mod source;
mod status;
mod types;
mod watch;
mod worker;

pub use api::*;
pub use context::VrpContext;
pub use frames::*;
pub use head_offset::*;
pub use source::*;
pub use status::VrpStatus;
pub use types::*;
pub use watch::*;

/// Version of this C ABI. Bumped on any incompatible change to a function
/// signature, a struct layout or a constant's meaning. Compare it with
/// `vrp_abi_version()` at load time.
pub const VRP_ABI_VERSION: u32 = 6;
