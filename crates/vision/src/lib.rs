//! # binpick-vision
//!
//! binpick's 2D vision, after section 2 of the pistons paper: edge maps, one-pixel curves,
//! direct ellipse fitting and hierarchical multi-ellipse detection. Free functions over image
//! types, with an options struct per stage.
//!
//! This first part holds the direct least-squares ellipse fit ([`fit`]); the detector's other
//! stages land with the rest of the 2D work.
#![deny(missing_docs)]

pub mod error;
pub mod fit;

pub use error::VisionError;
pub use fit::fit_ellipse_direct;
