//! The error type of binpick-control.

/// What went wrong in kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// The joint vector has the wrong length.
    #[error("{what}: expected {expected} joint values, got {got}")]
    JointCount {
        /// What was being computed.
        what: &'static str,
        /// The chain's joint count.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: non-finite value")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A robot description is invalid.
    #[error("robot description: {0}")]
    Description(String),
    /// Inverse kinematics found no joint vector within the limits that reaches the pose.
    #[error("no inverse-kinematics solution within the joint limits (best: {position_error:.2e} m, {orientation_error:.2e} rad off after {attempts} starts)")]
    Unreachable {
        /// Position error of the best attempt, metres.
        position_error: f64,
        /// Orientation error of the best attempt, radians.
        orientation_error: f64,
        /// Starts tried.
        attempts: usize,
    },
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, ControlError>;
