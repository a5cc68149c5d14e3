//! # binpick-sim
//!
//! The scenes every binpick capability is tested and benchmarked on, with exact ground truth:
//! procedural parts and fixtures ([`shapes`]), parts dropped into bins and settled by rapier
//! ([`physics`]), a z-buffer rasteriser ([`render`]), a depth-sensor model ([`sensor`]), and
//! scene folders with their ground truth ([`scene`]).
//!
//! Every random choice takes a seed (ChaCha8), and nothing depends on the thread count, so the
//! same parameters and seed give the same scene byte for byte.
#![deny(missing_docs)]

pub mod bin_world;
pub mod calibration;
pub mod conveyor;
pub mod error;
pub mod physics;
pub mod pick;
pub mod push;
pub mod puzzle;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod servo;
pub mod shapes;

pub use error::{Result, SimError};
