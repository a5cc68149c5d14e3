//! The error type of binpick-calib.

/// What went wrong in a calibration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibError {
    /// The board was not found in an image.
    #[error("{pattern} {cols}x{rows} not found: {why}")]
    PatternNotFound {
        /// The pattern's name.
        pattern: &'static str,
        /// Columns of the grid.
        cols: usize,
        /// Rows of the grid.
        rows: usize,
        /// What the detector saw instead.
        why: String,
    },
    /// Too few views (or points) for the estimate.
    #[error("{what}: needs at least {needed}, got {got}")]
    TooFew {
        /// What was being estimated, and of what it needs more.
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// The data do not determine the estimate (parallel views, motions about one axis, ...).
    #[error("{what}: {why}")]
    Degenerate {
        /// What was being estimated.
        what: &'static str,
        /// Why it is not determined.
        why: String,
    },
    /// A parameter out of its range.
    #[error("`{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A name or a size written in text that does not parse (a pattern, a grid).
    #[error("{what} `{text}`: {why}")]
    Unparsable {
        /// What the text should name.
        what: &'static str,
        /// The text.
        text: String,
        /// What it should look like.
        why: String,
    },
    /// Inputs of different lengths that must match.
    #[error("{what}: {a} against {b}")]
    LengthMismatch {
        /// What was paired.
        what: &'static str,
        /// One length.
        a: usize,
        /// The other.
        b: usize,
    },
}

/// Result with [`CalibError`].
pub type Result<T> = std::result::Result<T, CalibError>;

impl From<binpick_core::CoreError> for CalibError {
    fn from(e: binpick_core::CoreError) -> Self {
        CalibError::Degenerate { what: "geometry", why: e.to_string() }
    }
}
