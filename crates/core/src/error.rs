//! The error type of binpick-core.

/// What went wrong in a core computation.
///
/// Every variant carries the values a caller needs to explain the failure to a user.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CoreError {
    /// Fewer inputs than the computation needs.
    #[error("{what}: needs at least {needed}, got {got}")]
    NotEnoughPoints {
        /// What was being computed.
        what: &'static str,
        /// The minimum number of inputs.
        needed: usize,
        /// The number given.
        got: usize,
    },
    /// Two inputs that must have the same length do not.
    #[error("{what}: lengths differ ({left} vs {right})")]
    LengthMismatch {
        /// What was being computed.
        what: &'static str,
        /// The first length.
        left: usize,
        /// The second length.
        right: usize,
    },
    /// The input is degenerate for the computation (collinear points, zero area, ...).
    #[error("{what}: degenerate input ({why})")]
    Degenerate {
        /// What was being computed.
        what: &'static str,
        /// Why the input is degenerate.
        why: String,
    },
    /// A value is NaN or infinite.
    #[error("{what}: non-finite value")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A parameter is out of its valid range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// A conic is not a real, non-degenerate ellipse.
    #[error("conic is not an ellipse ({why})")]
    NotAnEllipse {
        /// Which test failed.
        why: &'static str,
    },
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, CoreError>;
