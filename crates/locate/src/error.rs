//! The error type of binpick-locate.

/// What went wrong in localisation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LocateError {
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
    /// The model mesh cannot serve as a model (no area, too small, ...).
    #[error("model: {0}")]
    Model(String),
    /// A value is NaN or infinite.
    #[error("{what}: non-finite value")]
    NonFinite {
        /// Which value.
        what: &'static str,
    },
    /// A model cache file is foreign, corrupt, from another format version or from another mesh.
    #[error("model cache: {0}")]
    Cache(String),
    /// An error from binpick-core.
    #[error(transparent)]
    Core(#[from] binpick_core::CoreError),
}

impl LocateError {
    pub(crate) fn param(name: &'static str, value: f64, reason: &'static str) -> Self {
        Self::InvalidParameter { name, value, reason }
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, LocateError>;
