//! vrparity: puts the virtual world of a VR game exactly on the real one.
//!
//! A camera sees a marker on a real table (whose virtual twin is in the Unity
//! scene) and a marker on the headset. From many such views, vrparity computes
//! the pose of the VR rig (`world_from_rig`) that makes the virtual head and
//! table coincide with the real ones, correcting only a rotation about the
//! vertical axis so the floor never tilts. See `README.md` and `DESIGN.md`.

// `!(x > eps)` is deliberate throughout: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod calibration;
pub mod camera;
pub mod ffi;
pub mod geometry;
pub mod pipeline;
pub mod report;
pub mod synth;
pub mod vision;
