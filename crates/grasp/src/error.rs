//! The error type of binpick-grasp.

/// What went wrong in grasp planning.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GraspError {
    /// A gripper or grasp definition is invalid.
    #[error("{what}: {reason}")]
    Invalid {
        /// Which item (e.g. `parts[2].half`, `grasps[0].dofs[1].step`).
        what: String,
        /// What is wrong with it.
        reason: String,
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
}

impl GraspError {
    pub(crate) fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { what: what.into(), reason: reason.into() }
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, GraspError>;
