//! Atomic result files: everything is written to a temporary file in the target's
//! directory and renamed over the target, so a reader (or a resumed run) never sees a
//! half-written file and an interrupted write leaves the previous version intact.

use std::path::{Path, PathBuf};

/// An I/O failure naming the path.
#[derive(Debug, thiserror::Error)]
#[error("{action} `{path}`: {source}")]
pub struct IoError {
    /// What was being done.
    pub action: &'static str,
    /// The path.
    pub path: PathBuf,
    /// The OS error.
    #[source]
    pub source: std::io::Error,
}

fn io_err<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> IoError + 'a {
    move |source| IoError {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically ([`rdrl::checkpoint::write_atomic`]: temporary
/// sibling unique per thread, fsync, rename; parent folders created).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    rdrl::checkpoint::write_atomic(path, bytes).map_err(|e| IoError {
        action: "cannot write",
        path: path.to_path_buf(),
        source: match e {
            rdrl::CheckpointError::Io { source, .. } => source,
            other => std::io::Error::other(other.to_string()),
        },
    })
}

/// An exclusive advisory lock on a file, held until dropped. The operating system
/// releases it when the holding process dies, so a lock left by a killed run is taken
/// over by the next process that asks for it.
#[derive(Debug)]
pub struct FileLock {
    _file: std::fs::File,
}

impl FileLock {
    /// Blocks until this process holds the lock on `path` (created if absent, with its
    /// parent folders). Two threads of one process exclude each other as well.
    pub fn acquire(path: &Path) -> Result<FileLock, IoError> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io_err("cannot create directory", dir))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(io_err("cannot open lock file", path))?;
        file.lock().map_err(io_err("cannot lock", path))?;
        Ok(FileLock { _file: file })
    }
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), IoError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| IoError {
        action: "cannot serialise",
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Writes rows of `serde` records as CSV with a header, atomically.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<(), IoError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| IoError {
            action: "cannot serialise",
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
    }
    let bytes = w.into_inner().map_err(|e| IoError {
        action: "cannot serialise",
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })?;
    write_atomic(path, &bytes)
}
