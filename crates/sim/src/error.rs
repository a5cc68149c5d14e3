//! The error type of binpick-sim.

/// What went wrong making a scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A parameter is out of range.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: String,
        /// Its value.
        value: f64,
        /// Why it is invalid.
        reason: String,
    },
    /// A mesh cannot be used (no area, no convex hull for physics, ...).
    #[error("unusable mesh: {0}")]
    Mesh(String),
    /// Reading or writing a scene file failed.
    #[error(transparent)]
    Io(#[from] binpick_io::IoError),
    /// A core computation failed.
    #[error(transparent)]
    Core(#[from] binpick_core::CoreError),
}

impl SimError {
    pub(crate) fn param(name: &str, value: f64, reason: &str) -> Self {
        SimError::InvalidParameter { name: name.into(), value, reason: reason.into() }
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, SimError>;
