//! # binpick-vision
//!
//! binpick's 2D vision, after section 2 of the pistons paper: edge maps, one-pixel curves,
//! direct ellipse fitting and hierarchical multi-ellipse detection. Free functions over image
//! types, with an options struct per stage.
//!
//! The stages that are in: the edge map with noise-adaptive thresholds ([`edges`]), thinning
//! and branch-free curves ([`curves`]), the direct least-squares ellipse fit ([`fit`]) and the
//! seven-parameter curve descriptor with the size and direction tests ([`descriptor`]).
//! Candidate grouping, target validation and the piston classifier land with the rest of the
//! 2D work.
#![deny(missing_docs)]

pub mod curves;
pub mod descriptor;
pub mod detect;
pub mod edges;
pub mod error;
pub mod eval;
pub mod fit;

pub use detect::{detect_ellipses, DetectOptions, Detection, Detections};
pub use error::VisionError;
pub use fit::fit_ellipse_direct;
