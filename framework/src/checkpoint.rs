//! Safetensors checkpoints of named `f32` tensors plus string metadata, written
//! atomically (temporary file in the same directory, `fsync`, then `rename`).

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Errors reading or writing a checkpoint.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("checkpoint I/O error on {path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Safetensors encoding or decoding failed.
    #[error("safetensors error: {0}")]
    Format(String),
    /// The object cannot be stored in or restored from a checkpoint.
    #[error("checkpoint not supported: {0}")]
    Unsupported(String),
    /// A tensor or metadata key is missing.
    #[error("checkpoint is missing `{0}`")]
    Missing(String),
    /// A tensor or metadata value does not match what the loader expects.
    #[error("checkpoint entry `{name}` is invalid: {reason}")]
    Invalid {
        /// The entry.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// One named tensor, row-major `f32`.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// Key in the file (e.g. `"actor.layer0.weight"`).
    pub name: String,
    /// Shape; the product equals `data.len()`.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f32>,
}

/// The content of a checkpoint file: tensors and string metadata.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Checkpoint {
    /// Tensors, in insertion order.
    pub tensors: Vec<NamedTensor>,
    /// String metadata (sorted by key).
    pub metadata: BTreeMap<String, String>,
}

impl Checkpoint {
    /// Adds a tensor.
    pub fn push(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f32>) {
        self.tensors.push(NamedTensor {
            name: name.into(),
            shape,
            data,
        });
    }

    /// Adds a metadata entry, serialised as JSON.
    pub fn set_meta<T: serde::Serialize>(
        &mut self,
        key: &str,
        value: &T,
    ) -> Result<(), CheckpointError> {
        let s = serde_json::to_string(value).map_err(|e| CheckpointError::Invalid {
            name: key.into(),
            reason: e.to_string(),
        })?;
        self.metadata.insert(key.into(), s);
        Ok(())
    }

    /// Reads a JSON metadata entry.
    pub fn meta<T: serde::de::DeserializeOwned>(&self, key: &str) -> Result<T, CheckpointError> {
        let s = self
            .metadata
            .get(key)
            .ok_or_else(|| CheckpointError::Missing(key.into()))?;
        serde_json::from_str(s).map_err(|e| CheckpointError::Invalid {
            name: key.into(),
            reason: e.to_string(),
        })
    }

    /// The tensor called `name`, checked to have `len` elements.
    pub fn tensor(&self, name: &str, len: usize) -> Result<&NamedTensor, CheckpointError> {
        let t = self
            .tensors
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| CheckpointError::Missing(name.into()))?;
        if t.data.len() != len {
            return Err(CheckpointError::Invalid {
                name: name.into(),
                reason: format!("has {} elements, expected {len}", t.data.len()),
            });
        }
        Ok(t)
    }

    /// Encodes to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CheckpointError> {
        let bytes: Vec<Vec<u8>> = self
            .tensors
            .iter()
            .map(|t| t.data.iter().flat_map(|x| x.to_le_bytes()).collect())
            .collect();
        let mut views = Vec::with_capacity(self.tensors.len());
        for (t, b) in self.tensors.iter().zip(&bytes) {
            let v =
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, t.shape.clone(), b)
                    .map_err(|e| CheckpointError::Format(e.to_string()))?;
            views.push((t.name.clone(), v));
        }
        let meta: HashMap<String, String> = self.metadata.clone().into_iter().collect();
        let bytes = safetensors::tensor::serialize(views, &Some(meta))
            .map_err(|e| CheckpointError::Format(e.to_string()))?;
        canonical_header(&bytes)
    }

    /// Decodes safetensors bytes (only `f32` tensors are accepted).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CheckpointError> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| CheckpointError::Format(e.to_string()))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| CheckpointError::Format(e.to_string()))?;
        let mut out = Checkpoint::default();
        if let Some(m) = header.metadata() {
            out.metadata = m.clone().into_iter().collect();
        }
        let mut names: Vec<String> = st.names().into_iter().cloned().collect();
        names.sort();
        for name in names {
            let v = st
                .tensor(&name)
                .map_err(|e| CheckpointError::Format(e.to_string()))?;
            if v.dtype() != safetensors::Dtype::F32 {
                return Err(CheckpointError::Invalid {
                    name,
                    reason: format!("dtype {:?}, expected F32", v.dtype()),
                });
            }
            let data = v
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            out.push(name, v.shape().to_vec(), data);
        }
        Ok(out)
    }

    /// Writes atomically to `path`: a temporary sibling file is written and synced,
    /// then renamed over `path`, so a crash never leaves a half-written checkpoint.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), CheckpointError> {
        write_atomic(path.as_ref(), &self.to_bytes()?)
    }

    /// Reads a checkpoint file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, CheckpointError> {
        let path = path.as_ref();
        let bytes = read_regular(path).map_err(|source| CheckpointError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }
}

/// The same safetensors bytes with the JSON header's keys in sorted order. `safetensors`
/// writes the metadata from a `HashMap`, so two encodings of one checkpoint differed in
/// the order of their metadata keys; sorted, the same content always gives the same bytes
/// (a recomputed run's files match their manifest). The header is padded with spaces to a
/// multiple of 8 bytes, as the format asks; the tensor data and its offsets are unchanged.
pub fn canonical_header(bytes: &[u8]) -> Result<Vec<u8>, CheckpointError> {
    let bad = |why: String| CheckpointError::Format(format!("safetensors header: {why}"));
    let n = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize)
        .ok_or_else(|| bad("shorter than its length".into()))?;
    let header = 8usize
        .checked_add(n)
        .and_then(|end| bytes.get(8..end))
        .ok_or_else(|| bad(format!("length {n} beyond the file")))?;
    let mut top: BTreeMap<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| bad(e.to_string()))?;
    if let Some(meta) = top.get_mut("__metadata__") {
        let sorted: BTreeMap<String, String> =
            serde_json::from_value(meta.take()).map_err(|e| bad(e.to_string()))?;
        *meta = serde_json::to_value(sorted).map_err(|e| bad(e.to_string()))?;
    }
    let mut text = serde_json::to_vec(&top).map_err(|e| bad(e.to_string()))?;
    text.resize(text.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

/// The bytes of the regular file at `path` (a link to one is followed): a device, pipe or
/// directory in its place is an error, so a `checkpoint.json` or `summary.json` replaced
/// by a link to `/dev/zero` cannot make a reader read until memory runs out. What
/// [`write_atomic`] writes is always a regular file.
pub fn read_regular(path: &Path) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a device, pipe or directory where a file was written)",
        ));
    }
    std::fs::read(path)
}

/// What [`write_atomic`] puts between a file's name and its writer's identity in the name
/// of its temporary sibling: `.<name>.tmp<pid>-ThreadId(<n>)-<k>`.
const TMP_MARK: &str = ".tmp";

/// Whether `name` is the name of a temporary file [`write_atomic`] writes (and an
/// interrupted write leaves behind): `.<name>.tmp<pid>-ThreadId(<n>)-<k>` exactly, so a
/// user's `.notes.tmp` is never taken for one.
pub fn is_write_atomic_temporary(name: &str) -> bool {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let Some(rest) = name.strip_prefix('.') else {
        return false;
    };
    let Some(at) = rest.rfind(TMP_MARK) else {
        return false;
    };
    let (target, id) = (&rest[..at], &rest[at + TMP_MARK.len()..]);
    let mut parts = id.splitn(3, '-');
    let (Some(pid), Some(thread), Some(k)) = (parts.next(), parts.next(), parts.next()) else {
        return false;
    };
    !target.is_empty()
        && digits(pid)
        && digits(k)
        && thread
            .strip_prefix("ThreadId(")
            .and_then(|t| t.strip_suffix(')'))
            .is_some_and(digits)
}

/// Writes `bytes` to `path` atomically: parent folders are created, the bytes go to a
/// temporary sibling whose name is unique per process, thread and call, which is synced
/// and renamed over `path`. A reader never sees a half-written file; concurrent writers
/// never share a temporary file; an interrupted write leaves the previous version.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| CheckpointError::Io { path: p, source }
    };
    let file_name = path
        .file_name()
        .ok_or_else(|| CheckpointError::Invalid {
            name: path.display().to_string(),
            reason: "not a file path".into(),
        })?
        .to_string_lossy()
        .into_owned();
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let unique = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_file_name(format!(
        ".{file_name}{TMP_MARK}{}-{:?}-{unique}",
        std::process::id(),
        std::thread::current().id()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    written.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        CheckpointError::Io {
            path: path.into(),
            source: e,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_regular_file_is_read() {
        if Path::new("/dev/zero").exists() {
            let e = read_regular(Path::new("/dev/zero")).unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
            let dir = std::env::temp_dir().join(format!("rdrl-regular-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let link = dir.join("summary.json");
            let _ = std::fs::remove_file(&link);
            std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
            assert!(read_regular(&link).is_err());
            assert!(Checkpoint::read(&link).is_err());
            std::fs::write(dir.join("a"), b"x").unwrap();
            assert_eq!(read_regular(&dir.join("a")).unwrap(), b"x");
            assert!(read_regular(&dir).is_err());
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    #[test]
    fn a_header_length_beyond_the_file_is_an_error_not_an_overflow() {
        for n in [u64::MAX, u64::MAX - 7, 100] {
            let mut bytes = n.to_le_bytes().to_vec();
            bytes.extend_from_slice(b"{}");
            let e = canonical_header(&bytes).unwrap_err();
            assert!(e.to_string().contains("beyond the file"), "{n}: {e}");
        }
    }

    #[test]
    fn the_same_checkpoint_always_encodes_to_the_same_bytes() {
        let mut c = Checkpoint::default();
        for k in 0..40 {
            c.metadata
                .insert(format!("key{k}"), format!("\"value {k}\""));
        }
        c.push("b.w", vec![2, 3], (0..6).map(|x| x as f32).collect());
        c.push("a.w", vec![1], vec![0.5]);
        let first = c.to_bytes().unwrap();
        // Each encoding builds a new HashMap (its own random order) for safetensors.
        for _ in 0..20 {
            assert_eq!(c.to_bytes().unwrap(), first);
        }
        let back = Checkpoint::from_bytes(&first).unwrap();
        assert_eq!(back.metadata, c.metadata);
        for t in &c.tensors {
            assert!(back.tensors.contains(t), "{}", t.name);
        }
        assert_eq!(back.to_bytes().unwrap(), first);
        let n = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
        assert_eq!(n % 8, 0, "header padded to 8 bytes");
    }

    #[test]
    fn only_the_writers_own_temporaries_are_taken_for_them() {
        let dir = std::env::temp_dir().join(format!("rdrl-tmp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A write that fails after creating its temporary (the target is a folder) leaves
        // nothing; the name it would use is recognised.
        let target = dir.join("a.tmp.json");
        write_atomic(&target, b"x").unwrap();
        let name = format!(
            ".a.tmp.json{TMP_MARK}{}-{:?}-7",
            std::process::id(),
            std::thread::current().id()
        );
        assert!(is_write_atomic_temporary(&name), "{name}");
        for user in [
            ".notes.tmp",
            ".notes.tmp1",
            ".x.tmp12-ThreadId(3)",
            ".x.tmp12-Thread(3)-1",
            ".tmp12-ThreadId(3)-1",
            "x.tmp12-ThreadId(3)-1",
            ".x.tmp1a-ThreadId(3)-1",
        ] {
            assert!(!is_write_atomic_temporary(user), "{user}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
