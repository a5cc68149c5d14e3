//! The error type of binpick-vision.

/// What went wrong in a vision computation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VisionError {
    /// Too few points for a fit.
    #[error("{what}: needs at least {needed} points, got {got}")]
    NotEnoughPoints {
        /// What was being computed.
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// The points determine no ellipse (collinear, NaN, a single point, ...).
    #[error("{what}: {why}")]
    Degenerate {
        /// What was being computed.
        what: &'static str,
        /// Why.
        why: String,
    },
    /// An option out of its range.
    #[error("option `{name}` = {value}: {reason}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// An image beyond the configured size.
    #[error(
        "the image is {width}x{height}, more than the {max_pixels} pixels allowed (raise max_pixels or downscale)"
    )]
    TooLarge {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// The limit.
        max_pixels: u64,
    },
}
