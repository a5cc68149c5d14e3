//! The error type of binpick-io.

use std::path::{Path, PathBuf};

/// What went wrong reading or writing a file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IoError {
    /// The operating system refused (missing file, permissions, disk full, ...).
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (shown in the message, so not repeated as a source).
        error: std::io::Error,
    },
    /// The file is not in the expected format, or is truncated or corrupt.
    #[error("{}: {detail}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// A text file failed to parse at a known place.
    #[error("{}:{line}{}: {detail}", path.display(), column.map(|c| format!(":{c}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column, when known.
        column: Option<usize>,
        /// What is wrong.
        detail: String,
    },
    /// A field has a missing or invalid value.
    #[error("{}: field `{field}` = {value}: {reason}", path.display())]
    Field {
        /// The file.
        path: PathBuf,
        /// The field's name (a dotted path for nested fields).
        field: String,
        /// The offending value as written.
        value: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The file's format is known but this variant of it is not supported.
    #[error("{}: unsupported: {what}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is not supported.
        what: String,
    },
}

impl IoError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            IoError::Io { path, .. }
            | IoError::Format { path, .. }
            | IoError::Parse { path, .. }
            | IoError::Field { path, .. }
            | IoError::Unsupported { path, .. } => path,
        }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        IoError::Io { path: path.to_path_buf(), error: source }
    }

    pub(crate) fn format(path: &Path, detail: impl Into<String>) -> Self {
        IoError::Format { path: path.to_path_buf(), detail: detail.into() }
    }

    pub(crate) fn field(
        path: &Path,
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        IoError::Field {
            path: path.to_path_buf(),
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    pub(crate) fn unsupported(path: &Path, what: impl Into<String>) -> Self {
        IoError::Unsupported { path: path.to_path_buf(), what: what.into() }
    }
}

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, IoError>;

/// Reads a whole file, mapping the OS error onto the path.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| IoError::io(path, e))
}

/// The lower-case extension of a path ("" if none).
pub(crate) fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}
