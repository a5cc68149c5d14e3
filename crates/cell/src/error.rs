//! The cell's errors.

/// What went wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CellError {
    /// `cell.toml` or a file it names is missing, malformed or out of range.
    #[error("configuration: {0}")]
    Config(String),
    /// The source had nothing to give or gave something unreadable.
    #[error("source: {0}")]
    Source(String),
    /// A stage of the pipeline failed.
    #[error("{0}")]
    Pipeline(String),
    /// A socket or file error.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// The cell's results.
pub type Result<T> = std::result::Result<T, CellError>;
