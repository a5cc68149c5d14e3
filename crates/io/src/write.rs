//! Atomic file writes: a failed write never leaves a half-written file behind.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{IoError, Result};

/// Writes a file through `fill`, atomically: the data goes to a temporary file in the same
/// folder, which is renamed over `path` only when `fill` succeeded and the data is flushed.
///
/// # Errors
/// [`IoError::Io`] when the folder cannot be written, or the error `fill` returned; in both
/// cases `path` is untouched and no temporary file is left.
pub fn atomic_write<F>(path: &Path, fill: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<std::fs::File>) -> Result<()>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().ok_or_else(|| IoError::format(path, "not a file name"))?.to_string_lossy().into_owned();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| IoError::io(&tmp, e))?;
        let mut w = BufWriter::new(file);
        fill(&mut w)?;
        w.flush().map_err(|e| IoError::io(path, e))?;
        let file = w.into_inner().map_err(|e| IoError::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| IoError::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| IoError::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Creates a folder and its parents, with the folder named in the error.
///
/// # Errors
/// [`IoError::Io`] when the folder cannot be created.
pub fn create_dir_all(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| IoError::io(dir, e))
}

/// Maps a write error onto the path being written.
pub(crate) fn werr(path: &Path) -> impl Fn(std::io::Error) -> IoError + '_ {
    move |e| IoError::io(path, e)
}

/// Writes bytes to `path` atomically (see [`atomic_write`]).
///
/// # Errors
/// [`IoError::Io`]; `path` is untouched on failure.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write(path, |w| std::io::Write::write_all(w, bytes).map_err(|e| IoError::io(path, e)))
}

/// Reads a whole file.
///
/// # Errors
/// [`IoError::Io`] naming the file.
pub fn read_all(path: &Path) -> Result<Vec<u8>> {
    crate::error::read_bytes(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        std::fs::write(&p, "old").unwrap();
        let r = atomic_write(&p, |w| {
            w.write_all(b"partial").unwrap();
            Err(IoError::format(&p, "boom"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        atomic_write(&p, |w| w.write_all(b"new").map_err(werr(&p))).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        assert!(atomic_write(&dir.path().join("missing/x.txt"), |_| Ok(())).is_err());
    }
}
