//! The run store: one folder per run under an output directory, each in exactly one of
//! these states ([`Found`]):
//!
//! | state | on disk | what a run does with it |
//! |---|---|---|
//! | finished | a sealed `manifest.json` of this run key; every file it lists present with its hash (files it lists may have been left out when results were landed, never edited) | reuses it |
//! | partial | a sealed `checkpoint.json` of this run key and code identity, naming a checkpoint and its rows, both matching their hashes | resumes it |
//! | foreign | a manifest or checkpoint of another run key, of another code identity, or written by a newer store format | refuses it with a conflict; never touches it |
//! | corrupt | a manifest or checkpoint that does not parse or whose files do not match their hashes | moves the folder to `<out>/.quarantine/` with a message ([`quarantine`]), then starts over |
//! | unsealed | results of a store before manifests (a `summary.json` and no manifest) | the application reads the summary and seals it or calls it foreign or corrupt |
//! | empty | no folder, or files of an attempt that never reached a checkpoint | starts the run (writing over its own file names only) |
//!
//! Nothing is ever deleted that the store did not write: a corrupt folder is moved aside,
//! not removed; the only files removed are the store's own checkpoint files once a newer
//! checkpoint or the finished result supersedes them, and the temporary files of an
//! interrupted atomic write ([`crate::io::stale_temporaries`]), by the process holding the
//! run's lock. Reading a state never writes; an I/O error other than "not found" is an
//! error, never a reason to start over.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::hash::{read_sealed, sha256_hex, write_sealed, SealError};
use crate::identity::CodeIdentity;
use crate::io::{io_err, read_file, IoError};

/// Version of the store's own files (manifests, checkpoint records); a folder written by a
/// newer one is foreign (read by nothing here, never touched).
pub const STORE_FORMAT: u32 = 1;
/// The manifest of a finished run, written last.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The record of a run's current checkpoint.
pub const PARTIAL_FILE: &str = "checkpoint.json";
/// The folder, inside the output directory, corrupt run folders are moved to.
pub const QUARANTINE_DIR: &str = ".quarantine";

/// What a finished run consists of: its key, the code that ran it and every file it wrote
/// with its SHA-256.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`STORE_FORMAT`].
    pub format: u32,
    /// The run key.
    pub run_key: String,
    /// The code that ran it (`None`: sealed from results of a store before code
    /// identities).
    pub code: Option<CodeIdentity>,
    /// File name (in the run folder) → SHA-256 of its bytes.
    pub files: BTreeMap<String, String>,
}

/// The record of a run's checkpoint: its key and code and the two files of its state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialRecord {
    /// [`STORE_FORMAT`].
    pub format: u32,
    /// The run key.
    pub run_key: String,
    /// The code that wrote it.
    pub code: CodeIdentity,
    /// Environment steps done.
    pub steps: u64,
    /// The checkpoint file (the learner's state) and its SHA-256.
    pub state: (String, String),
    /// The file of the rows recorded so far and its SHA-256.
    pub rows: (String, String),
}

/// A verified checkpoint, read whole.
#[derive(Debug, Clone)]
pub struct Partial {
    /// Its record.
    pub record: PartialRecord,
    /// The checkpoint's bytes.
    pub state: Vec<u8>,
    /// The rows' bytes.
    pub rows: Vec<u8>,
}

/// Where a run folder stands (see the module docs).
#[derive(Debug, Clone)]
pub enum Found {
    /// Finished with this key; `missing` lists the files the manifest names that are not
    /// present (left out when results were landed).
    Finished {
        /// The manifest.
        manifest: Manifest,
        /// Listed files not present.
        missing: Vec<String>,
    },
    /// A checkpoint of this key (and code identity, unless other code was allowed).
    Partial(Box<Partial>),
    /// Another run's, another code's or a newer format's: a conflict, never touched.
    Foreign {
        /// Why, for the message.
        reason: String,
    },
    /// Damaged or edited: to be quarantined.
    Corrupt {
        /// Why, for the message.
        reason: String,
    },
    /// A `summary.json` without a manifest: the application decides.
    Unsealed,
    /// A checkpoint of a store before checkpoint records (`legacy_checkpoint`): its code
    /// is unknown.
    LegacyCheckpoint(PathBuf),
    /// Nothing of a run that got as far as a checkpoint.
    Empty,
}

/// How a run folder is inspected.
#[derive(Debug, Clone, Copy)]
pub struct Expect<'a> {
    /// This run's key.
    pub run_key: &'a str,
    /// The running code.
    pub code: &'a CodeIdentity,
    /// Resume a checkpoint written by other code (the user said so).
    pub allow_other_code: bool,
    /// Files a finished run must have (the rest of its manifest may be missing).
    pub required: &'a [&'a str],
    /// The name of a checkpoint file of the store before checkpoint records.
    pub legacy_checkpoint: &'a str,
}

fn exists(path: &Path) -> Result<bool, IoError> {
    match std::fs::symlink_metadata(path) {
        Ok(_) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(io_err("cannot inspect", path)(e)),
    }
}

/// Reads a sealed store file whose `format` may be newer than this code's: `Ok(Err(why))`
/// for foreign, `Ok(Ok(None))`-style outcomes are folded into [`Found`] by the caller.
fn read_record<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Result<T, Found>, IoError> {
    match read_sealed::<serde_json::Value>(path) {
        Err(SealError::Io(e)) => Err(e),
        Err(e) => Ok(Err(Found::Corrupt {
            reason: e.to_string(),
        })),
        Ok(value) => {
            let format = value.get("format").and_then(|f| f.as_u64());
            match format {
                Some(f) if f > STORE_FORMAT as u64 => Ok(Err(Found::Foreign {
                    reason: format!(
                        "`{}` was written by a newer version (store format {f}; this one reads {STORE_FORMAT}): use that version, or another output directory",
                        path.display()
                    ),
                })),
                _ => Ok(serde_json::from_value(value).map_err(|e| Found::Corrupt {
                    reason: format!("`{}`: {e}", path.display()),
                })),
            }
        }
    }
}

/// Checks that `dir/name` has the SHA-256 `hash`: `Ok(None)` when it does, `Ok(Some(why))`
/// when it is missing (`missing` is set) or differs.
fn check_file(
    dir: &Path,
    name: &str,
    hash: &str,
    missing: &mut bool,
) -> Result<Option<String>, IoError> {
    let path = dir.join(name);
    if !safe_name(name) {
        return Ok(Some(format!(
            "the manifest names `{name}`, not a file of the run folder"
        )));
    }
    match read_file(&path) {
        Ok(bytes) => {
            let got = sha256_hex(&bytes);
            Ok((got != hash).then(|| {
                format!(
                    "`{}` does not match its SHA-256 in the manifest (the file was edited or damaged)",
                    path.display()
                )
            }))
        }
        Err(e) if e.is_not_found() => {
            *missing = true;
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

/// Whether `name` is a plain file name (no separator, not `.`/`..`): a name read from a
/// file must never lead out of its folder.
pub fn safe_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\', '\0'])
        && Path::new(name).components().count() == 1
}

/// Where the run folder `dir` stands for a run of `expect`. Reads only.
pub fn inspect(dir: &Path, expect: &Expect<'_>) -> Result<Found, IoError> {
    if !exists(dir)? {
        return Ok(Found::Empty);
    }
    let manifest_path = dir.join(MANIFEST_FILE);
    if exists(&manifest_path)? {
        let manifest: Manifest = match read_record(&manifest_path)? {
            Ok(m) => m,
            Err(found) => return Ok(found),
        };
        if manifest.run_key != expect.run_key {
            return Ok(Found::Foreign {
                reason: format!(
                    "`{}` holds a finished run of other inputs or settings (run key {}, this run {})",
                    dir.display(),
                    crate::hash::short(&manifest.run_key, 16),
                    crate::hash::short(expect.run_key, 16)
                ),
            });
        }
        let mut missing = Vec::new();
        for (name, hash) in &manifest.files {
            let mut gone = false;
            if let Some(reason) = check_file(dir, name, hash, &mut gone)? {
                return Ok(Found::Corrupt { reason });
            }
            if gone {
                missing.push(name.clone());
            }
        }
        if let Some(req) = expect
            .required
            .iter()
            .find(|r| missing.iter().any(|m| m == *r) || !manifest.files.contains_key(**r))
        {
            return Ok(Found::Corrupt {
                reason: format!(
                    "`{}` lacks `{req}`, which a finished run must have",
                    dir.display()
                ),
            });
        }
        return Ok(Found::Finished { manifest, missing });
    }
    if exists(&dir.join("summary.json"))? {
        return Ok(Found::Unsealed);
    }
    let partial_path = dir.join(PARTIAL_FILE);
    if exists(&partial_path)? {
        let record: PartialRecord = match read_record(&partial_path)? {
            Ok(r) => r,
            Err(found) => return Ok(found),
        };
        if record.run_key != expect.run_key {
            return Ok(Found::Foreign {
                reason: format!(
                    "`{}` holds a checkpoint of another run (run key {}, this run {})",
                    dir.display(),
                    crate::hash::short(&record.run_key, 16),
                    crate::hash::short(expect.run_key, 16)
                ),
            });
        }
        if &record.code != expect.code && !expect.allow_other_code {
            return Ok(Found::Foreign {
                reason: format!(
                    "`{}` holds a checkpoint written by other code ({}; this is {}): a resumed run would not continue its bits. Resume it anyway with --resume-other-code, or use another output directory",
                    partial_path.display(),
                    record.code.describe(),
                    expect.code.describe()
                ),
            });
        }
        let mut files = Vec::new();
        for (name, hash) in [&record.state, &record.rows] {
            if !safe_name(name) {
                return Ok(Found::Corrupt {
                    reason: format!(
                        "`{}` names `{name}`, not a file of the run folder",
                        partial_path.display()
                    ),
                });
            }
            let path = dir.join(name);
            let bytes = match read_file(&path) {
                Ok(b) => b,
                Err(e) if e.is_not_found() => {
                    return Ok(Found::Corrupt {
                        reason: format!(
                            "`{}` names `{name}`, which is missing",
                            partial_path.display()
                        ),
                    })
                }
                Err(e) => return Err(e),
            };
            if &sha256_hex(&bytes) != hash {
                return Ok(Found::Corrupt {
                    reason: format!(
                        "`{}` does not match its SHA-256 in `{PARTIAL_FILE}` (the file was edited or damaged)",
                        path.display()
                    ),
                });
            }
            files.push(bytes);
        }
        let rows = files.pop().unwrap_or_default();
        let state = files.pop().unwrap_or_default();
        return Ok(Found::Partial(Box::new(Partial {
            record,
            state,
            rows,
        })));
    }
    let legacy = dir.join(expect.legacy_checkpoint);
    if exists(&legacy)? {
        return Ok(Found::LegacyCheckpoint(legacy));
    }
    Ok(Found::Empty)
}

/// The manifest of the finished run in `dir`, its files checked, whatever its run key (for
/// a reader of results, such as a report): `Ok(None)` when there is none (results of a
/// store before manifests), `Err(why)` when it or a file it lists does not check out.
pub fn check_finished(dir: &Path, required: &[&str]) -> Result<Option<Manifest>, String> {
    let path = dir.join(MANIFEST_FILE);
    if !exists(&path).map_err(|e| e.to_string())? {
        return Ok(None);
    }
    let key = match read_record::<Manifest>(&path).map_err(|e| e.to_string())? {
        Ok(m) => m.run_key,
        Err(Found::Corrupt { reason } | Found::Foreign { reason }) => return Err(reason),
        Err(other) => return Err(format!("`{}`: {other:?}", path.display())),
    };
    let code = CodeIdentity::current("", "");
    let expect = Expect {
        run_key: &key,
        code: &code,
        allow_other_code: true,
        required,
        legacy_checkpoint: MANIFEST_FILE,
    };
    match inspect(dir, &expect).map_err(|e| e.to_string())? {
        Found::Finished { manifest, .. } => Ok(Some(manifest)),
        Found::Corrupt { reason } | Found::Foreign { reason } => Err(reason),
        other => Err(format!("`{}`: {other:?}", dir.display())),
    }
}

/// Seals the finished run in `dir`: writes its manifest (last) over those of `files` that
/// are present.
pub fn seal(
    dir: &Path,
    run_key: &str,
    code: Option<&CodeIdentity>,
    files: &[&str],
) -> Result<Manifest, IoError> {
    let mut listed = BTreeMap::new();
    for name in files {
        match read_file(&dir.join(name)) {
            Ok(bytes) => {
                listed.insert(name.to_string(), sha256_hex(&bytes));
            }
            Err(e) if e.is_not_found() => {}
            Err(e) => return Err(e),
        }
    }
    let manifest = Manifest {
        format: STORE_FORMAT,
        run_key: run_key.to_string(),
        code: code.cloned(),
        files: listed,
    };
    write_sealed(&dir.join(MANIFEST_FILE), &manifest)?;
    Ok(manifest)
}

/// Adds `name` (now present in `dir`) to the finished run's manifest.
pub fn add_to_manifest(dir: &Path, manifest: &Manifest, name: &str) -> Result<Manifest, IoError> {
    let bytes = read_file(&dir.join(name))?;
    let mut manifest = manifest.clone();
    manifest.files.insert(name.to_string(), sha256_hex(&bytes));
    write_sealed(&dir.join(MANIFEST_FILE), &manifest)?;
    Ok(manifest)
}

/// Writes a checkpoint of `steps` steps: the state and rows under step-numbered names,
/// then the record naming them (so an interruption anywhere leaves the previous
/// checkpoint whole), then removes the previous checkpoint's files.
pub fn write_partial(
    dir: &Path,
    run_key: &str,
    code: &CodeIdentity,
    steps: u64,
    state: &[u8],
    rows: &[u8],
) -> Result<(), IoError> {
    let previous = read_sealed::<PartialRecord>(&dir.join(PARTIAL_FILE)).ok();
    let state_name = format!("checkpoint-{steps}.safetensors");
    let rows_name = format!("checkpoint-{steps}.rows");
    crate::io::write_atomic(&dir.join(&state_name), state)?;
    crate::io::write_atomic(&dir.join(&rows_name), rows)?;
    let record = PartialRecord {
        format: STORE_FORMAT,
        run_key: run_key.to_string(),
        code: code.clone(),
        steps,
        state: (state_name.clone(), sha256_hex(state)),
        rows: (rows_name.clone(), sha256_hex(rows)),
    };
    write_sealed(&dir.join(PARTIAL_FILE), &record)?;
    if let Some(prev) = previous.filter(|p| p.run_key == run_key) {
        for name in [&prev.state.0, &prev.rows.0] {
            if name != &state_name && name != &rows_name && safe_name(name) {
                remove_if_present(&dir.join(name))?;
            }
        }
    }
    Ok(())
}

/// Removes the checkpoint of a run that has now finished (its record and the files the
/// record names, all written by the store for this run key).
pub fn remove_partial(dir: &Path, run_key: &str) -> Result<(), IoError> {
    let path = dir.join(PARTIAL_FILE);
    if let Ok(prev) = read_sealed::<PartialRecord>(&path) {
        if prev.run_key != run_key {
            return Ok(());
        }
        for name in [&prev.state.0, &prev.rows.0] {
            if safe_name(name) {
                remove_if_present(&dir.join(name))?;
            }
        }
        remove_if_present(&path)?;
    }
    Ok(())
}

/// The store's checkpoint files in `dir` that the record of run `run_key` does not name
/// (left by an interruption between writing a new pair and the record naming it): the
/// lock holder removes them. Only with a sealed record of this run key: a folder whose
/// record is missing, damaged or another run's is left whole (quarantined or refused by
/// [`inspect`], never swept first).
pub fn orphan_checkpoints(dir: &Path, run_key: &str) -> Vec<PathBuf> {
    let Ok(record) = read_sealed::<PartialRecord>(&dir.join(PARTIAL_FILE)) else {
        return Vec::new();
    };
    if record.run_key != run_key {
        return Vec::new();
    }
    let named = [record.state.0, record.rows.0];
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            // Exactly the names `write_partial` gives: checkpoint-<steps>.safetensors|.rows.
            let steps = name.strip_prefix("checkpoint-").and_then(|r| {
                r.strip_suffix(".safetensors")
                    .or_else(|| r.strip_suffix(".rows"))
            });
            let ours = steps
                .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
                && e.file_type().is_ok_and(|t| t.is_file());
            (ours && !named.contains(&name)).then(|| e.path())
        })
        .collect();
    found.sort();
    found
}

/// Removes `path` if it exists.
pub fn remove_if_present(path: &Path) -> Result<(), IoError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io_err("cannot remove", path)(e)),
        _ => Ok(()),
    }
}

/// Moves the run folder `dir` (inside `out`) to `out/.quarantine/<name>-<unix seconds>-<pid>/`
/// with a `REASON.txt`, and returns where it went. Nothing is deleted.
pub fn quarantine(out: &Path, dir: &Path, reason: &str) -> Result<PathBuf, IoError> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into());
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let root = out.join(QUARANTINE_DIR);
    crate::io::refuse_symlink(&root)?;
    std::fs::create_dir_all(&root).map_err(io_err("cannot create directory", &root))?;
    let mut to = root.join(format!("{name}-{stamp}-{}", std::process::id()));
    let mut n = 1;
    while exists(&to)? {
        to = root.join(format!("{name}-{stamp}-{}-{n}", std::process::id()));
        n += 1;
    }
    std::fs::rename(dir, &to).map_err(io_err("cannot move aside", dir))?;
    crate::io::write_atomic(&to.join("REASON.txt"), format!("{reason}\n").as_bytes())?;
    Ok(to)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("runs-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn expect<'a>(key: &'a str, code: &'a CodeIdentity) -> Expect<'a> {
        Expect {
            run_key: key,
            code,
            allow_other_code: false,
            required: &["summary.json"],
            legacy_checkpoint: "checkpoint.safetensors",
        }
    }

    #[test]
    fn the_sweep_finds_only_what_this_code_wrote_and_links_out_of_the_folder_are_refused() {
        let dir = scratch("sweep");
        let ours = [
            format!(".days.csv.tmp{}-ThreadId(2)-5", std::process::id()),
            "checkpoint-96.safetensors".to_string(),
            "checkpoint-96.rows".to_string(),
        ];
        let users = [
            ".notes.tmp",
            "checkpoint-7-mine.safetensors",
            "checkpoint-.rows",
            "checkpoint-12.safetensors.bak",
            "my-checkpoint-3.rows",
        ];
        for f in ours.iter().map(String::as_str).chain(users) {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
        let code = CodeIdentity::current("t", "1");
        // Without a record of this run nothing is the store's to sweep but temporaries.
        assert!(orphan_checkpoints(&dir, "k").is_empty());
        write_partial(&dir, "k", &code, 192, b"state", b"rows").unwrap();
        assert!(orphan_checkpoints(&dir, "another key").is_empty());
        let found: Vec<String> = crate::io::stale_temporaries(&dir)
            .into_iter()
            .chain(orphan_checkpoints(&dir, "k"))
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let mut want: Vec<String> = ours.to_vec();
        want.sort();
        let mut got = found.clone();
        got.sort();
        assert_eq!(got, want);
        // A lock file or a quarantine that is a symbolic link is refused, and the file it
        // points to is not touched.
        let outside = scratch("sweep-outside");
        let target = outside.join("precious.txt");
        std::fs::write(&target, b"keep me").unwrap();
        let locks = dir.join(".locks");
        std::fs::create_dir_all(&locks).unwrap();
        std::os::unix::fs::symlink(&target, locks.join("run.lock")).unwrap();
        let e = crate::FileLock::acquire(&locks.join("run.lock")).unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        std::os::unix::fs::symlink(&outside, dir.join(QUARANTINE_DIR)).unwrap();
        let run = dir.join("run");
        std::fs::create_dir_all(&run).unwrap();
        let e = quarantine(&dir, &run, "test").unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(run.exists());
        assert_eq!(std::fs::read(&target).unwrap(), b"keep me");
        assert_eq!(std::fs::read_dir(&outside).unwrap().count(), 1);
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(&outside);
    }

    #[test]
    fn every_folder_is_in_exactly_one_state_and_nothing_is_deleted() {
        let out = scratch("states");
        let code = CodeIdentity::current("t", "1");
        let dir = out.join("run");
        assert!(matches!(
            inspect(&dir, &expect("k", &code)).unwrap(),
            Found::Empty
        ));
        std::fs::create_dir_all(&dir).unwrap();
        // Partial: resumable by the same key and code, foreign to others.
        write_partial(&dir, "k", &code, 96, b"state1", b"rows1").unwrap();
        write_partial(&dir, "k", &code, 192, b"state2", b"rows2").unwrap();
        assert!(
            !dir.join("checkpoint-96.safetensors").exists(),
            "superseded"
        );
        match inspect(&dir, &expect("k", &code)).unwrap() {
            Found::Partial(p) => assert_eq!(
                (p.record.steps, &p.state[..], &p.rows[..]),
                (192, &b"state2"[..], &b"rows2"[..])
            ),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            inspect(&dir, &expect("other", &code)).unwrap(),
            Found::Foreign { .. }
        ));
        let other_code = CodeIdentity {
            git_commit: Some("0".repeat(40)),
            ..code.clone()
        };
        let refused = inspect(&dir, &expect("k", &other_code)).unwrap();
        assert!(
            matches!(&refused, Found::Foreign { reason } if reason.contains("--resume-other-code")),
            "{refused:?}"
        );
        let allowed = Expect {
            allow_other_code: true,
            ..expect("k", &other_code)
        };
        assert!(matches!(
            inspect(&dir, &allowed).unwrap(),
            Found::Partial(_)
        ));
        // An orphan of an interrupted checkpoint write is found; the named ones are not.
        std::fs::write(dir.join("checkpoint-288.safetensors"), b"half").unwrap();
        assert_eq!(
            orphan_checkpoints(&dir, "k"),
            [dir.join("checkpoint-288.safetensors")]
        );
        assert!(orphan_checkpoints(&dir, "other").is_empty());
        std::fs::remove_file(dir.join("checkpoint-288.safetensors")).unwrap();
        // One flipped byte in the state: corrupt.
        std::fs::write(dir.join("checkpoint-192.safetensors"), b"statE2").unwrap();
        assert!(matches!(
            inspect(&dir, &expect("k", &code)).unwrap(),
            Found::Corrupt { .. }
        ));
        // Finished: sealed; a file left out is missing, an edited one corrupt.
        std::fs::write(dir.join("summary.json"), b"{}").unwrap();
        std::fs::write(dir.join("steps.csv"), b"a\n1\n").unwrap();
        seal(
            &dir,
            "k",
            Some(&code),
            &["summary.json", "steps.csv", "stage.bin"],
        )
        .unwrap();
        remove_partial(&dir, "k").unwrap();
        assert!(!dir.join(PARTIAL_FILE).exists());
        std::fs::remove_file(dir.join("steps.csv")).unwrap();
        match inspect(&dir, &expect("k", &code)).unwrap() {
            Found::Finished { missing, .. } => assert_eq!(missing, ["steps.csv"]),
            other => panic!("{other:?}"),
        }
        std::fs::write(dir.join("summary.json"), b"{ }").unwrap();
        let Found::Corrupt { reason } = inspect(&dir, &expect("k", &code)).unwrap() else {
            panic!("an edited summary is corrupt")
        };
        // Quarantined: moved, with the user's file and the reason; nothing deleted.
        std::fs::write(dir.join("notes.txt"), b"mine").unwrap();
        let to = quarantine(&out, &dir, &reason).unwrap();
        assert!(!dir.exists());
        assert_eq!(std::fs::read(to.join("notes.txt")).unwrap(), b"mine");
        assert!(std::fs::read_to_string(to.join("REASON.txt"))
            .unwrap()
            .contains("summary.json"));
        assert!(to.starts_with(out.join(QUARANTINE_DIR)));
        std::fs::remove_dir_all(out).unwrap();
    }

    #[test]
    fn a_manifest_of_a_newer_format_is_foreign_and_a_path_in_it_cannot_leave_the_folder() {
        let out = scratch("newer");
        let code = CodeIdentity::current("t", "1");
        let dir = out.join("run");
        std::fs::create_dir_all(&dir).unwrap();
        let newer = serde_json::json!({
            "format": STORE_FORMAT + 1, "run_key": "k", "code": null, "files": {}, "new_field": 1
        });
        write_sealed(&dir.join(MANIFEST_FILE), &newer).unwrap();
        let found = inspect(&dir, &expect("k", &code)).unwrap();
        assert!(
            matches!(&found, Found::Foreign { reason } if reason.contains("newer")),
            "{found:?}"
        );
        let escaping = serde_json::json!({
            "format": STORE_FORMAT, "run_key": "k", "code": null, "files": {"../x": "00"}
        });
        write_sealed(&dir.join(MANIFEST_FILE), &escaping).unwrap();
        assert!(matches!(
            inspect(&dir, &expect("k", &code)).unwrap(),
            Found::Corrupt { .. }
        ));
        assert!(
            !safe_name("../x") && !safe_name("a/b") && !safe_name("..") && safe_name("days.csv")
        );
        std::fs::remove_dir_all(out).unwrap();
    }
}
