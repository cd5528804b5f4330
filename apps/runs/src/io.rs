//! Atomic result files and file locks.
//!
//! Everything is written to a temporary sibling and renamed over the target
//! ([`rdrl::checkpoint::write_atomic`], the one implementation), so a reader (or a
//! resumed run) never sees a half-written file and an interrupted write leaves the
//! previous version intact; the temporary file such an interruption leaves is found by
//! [`stale_temporaries`].

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// An I/O failure naming the path. Its message carries the OS error, so it is not also
/// given as the error's `source()` (an error chain would print it twice).
#[derive(Debug, thiserror::Error)]
#[error("{action} `{path}`: {cause}")]
pub struct IoError {
    /// What was being done.
    pub action: &'static str,
    /// The path.
    pub path: PathBuf,
    /// The OS error.
    pub cause: std::io::Error,
}

impl IoError {
    /// An error of `action` on `path` from any displayable cause.
    pub fn other(action: &'static str, path: &Path, cause: impl std::fmt::Display) -> IoError {
        IoError {
            action,
            path: path.to_path_buf(),
            cause: std::io::Error::other(cause.to_string()),
        }
    }

    /// Whether the path does not exist.
    pub fn is_not_found(&self) -> bool {
        self.cause.kind() == std::io::ErrorKind::NotFound
    }
}

/// A closure mapping an OS error on `path` to an [`IoError`].
pub fn io_err<'a>(
    action: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> IoError + 'a {
    move |cause| IoError {
        action,
        path: path.to_path_buf(),
        cause,
    }
}

/// Reads a whole regular file ([`rdrl::checkpoint::read_regular`]: what the store wrote
/// is one; a device or pipe in its place is an error, not an endless read).
pub fn read_file(path: &Path) -> Result<Vec<u8>, IoError> {
    rdrl::checkpoint::read_regular(path).map_err(io_err("cannot read", path))
}

/// Writes `bytes` to `path` atomically ([`rdrl::checkpoint::write_atomic`]: temporary
/// sibling unique per thread, fsync, rename; parent folders created).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    rdrl::checkpoint::write_atomic(path, bytes).map_err(|e| IoError {
        action: "cannot write",
        path: path.to_path_buf(),
        cause: match e {
            rdrl::CheckpointError::Io { source, .. } => source,
            other => std::io::Error::other(other.to_string()),
        },
    })
}

/// The temporary files an interrupted [`write_atomic`] of a file in `dir` left behind:
/// exactly the writer's names (`.<name>.tmp<pid>-ThreadId(<n>)-<k>`,
/// [`rdrl::checkpoint::is_write_atomic_temporary`]), plain files, never a user's file that
/// merely looks like one. Only a process holding the lock of whatever writes `dir` may
/// remove them: no write of its own is then in flight.
pub fn stale_temporaries(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(rdrl::checkpoint::is_write_atomic_temporary)
        })
        .collect();
    found.sort();
    found
}

/// Refuses a path that is a symbolic link: the run store writes, truncates and moves only
/// what lies inside its output folder, and a link would lead it outside.
pub fn refuse_symlink(path: &Path) -> Result<(), IoError> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(IoError::other(
            "refusing to follow",
            path,
            "it is a symbolic link (the run store writes only inside its output folder); remove it",
        )),
        _ => Ok(()),
    }
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), IoError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| IoError::other("cannot serialise", path, e))?;
    write_atomic(path, text.as_bytes())
}

/// Writes rows of `serde` records as CSV with a header, atomically.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<(), IoError> {
    write_atomic(path, &csv_bytes(path, rows)?)
}

/// The CSV text (with a header) of `rows`, as [`write_csv`] writes it.
pub fn csv_bytes<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<Vec<u8>, IoError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| IoError::other("cannot serialise", path, e))?;
    }
    w.into_inner()
        .map_err(|e| IoError::other("cannot serialise", path, e))
}

/// An exclusive advisory lock on a file, held until dropped. The operating system
/// releases it when the holding process dies, so a lock left by a killed run is taken
/// over by the next process that asks for it. The holder writes its process id into the
/// file, so a process that has to wait can say whom it waits for (a *stopped* process
/// keeps its locks: the message names it).
#[derive(Debug)]
pub struct FileLock {
    _file: std::fs::File,
}

impl FileLock {
    /// Blocks until this process holds the lock on `path` (created if absent, with its
    /// parent folders). Two threads of one process exclude each other as well.
    pub fn acquire(path: &Path) -> Result<FileLock, IoError> {
        FileLock::acquire_telling(path, &|_| {})
    }

    /// As [`FileLock::acquire`], telling `notice` once, before it waits, that the lock is
    /// held and by which process.
    pub fn acquire_telling(path: &Path, notice: &dyn Fn(&str)) -> Result<FileLock, IoError> {
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            refuse_symlink(dir)?;
            std::fs::create_dir_all(dir).map_err(io_err("cannot create directory", dir))?;
        }
        refuse_symlink(path)?;
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)
            .map_err(io_err("cannot open lock file", path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(path).unwrap_or_default();
                let holder = holder.trim();
                let who = if holder.is_empty() {
                    "another process".to_string()
                } else if Path::new("/proc").join(holder).exists() {
                    format!("process {holder}")
                } else {
                    format!("process {holder} (or one that took it after it)")
                };
                notice(&format!(
                    "waiting for `{}`, held by {who}; a stopped holder keeps it until it is continued or killed",
                    path.display()
                ));
                file.lock().map_err(io_err("cannot lock", path))?;
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_err("cannot lock", path)(e)),
        }
        // Record the holder (best effort: the lock works without it).
        let _ = file.set_len(0);
        let _ = write!(file, "{}", std::process::id());
        Ok(FileLock { _file: file })
    }
}
