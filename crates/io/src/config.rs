//! TOML configuration files deserialised into options structs.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{read_bytes, IoError, Result};
use crate::write::atomic_write;

/// Parses a TOML file into `T`, with the line and column of any error.
///
/// # Errors
/// [`IoError::Format`] for a non-UTF-8 file, [`IoError::Parse`] for bad TOML or a shape that
/// does not match `T` (unknown keys included, when `T` denies them).
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_bytes(path)?;
    let text = String::from_utf8(bytes).map_err(|_| IoError::format(path, "not a TOML file (not UTF-8 text)"))?;
    toml::from_str(&text).map_err(|e| {
        let (line, column) = e.span().map_or((1, None), |s| {
            let before = &text[..s.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            (line, Some(col))
        });
        IoError::Parse { path: path.to_path_buf(), line, column, detail: e.message().to_string() }
    })
}

/// Writes `value` as TOML, atomically.
///
/// # Errors
/// [`IoError::Format`] when the value has no TOML form, [`IoError::Io`].
pub fn write_toml<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = toml::to_string_pretty(value).map_err(|e| IoError::format(path, e.to_string()))?;
    atomic_write(path, |w| std::io::Write::write_all(w, text.as_bytes()).map_err(|e| IoError::io(path, e)))
}
