//! Where a run stands in its output folder: the run store's states (`runs::store`) read
//! for a `vvc` run — its summary, its checkpoint and rows, the files a finished run has.

use super::*;

/// The checkpoint file of the store before checkpoint records (its rows in the
/// safetensors metadata, no hash, no code identity): resumed only with
/// [`RunContext::allow_other_code`].
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// A trained residual stage (RDRL), which a boost of it loads.
pub const STAGE_FILE: &str = "stage.safetensors";
/// Every file a finished run writes, as its manifest lists them.
pub(super) const RUN_FILES: [&str; 8] = [
    "config.toml",
    "steps.csv",
    "days.csv",
    "summary.json",
    "reward.svg",
    "loss.svg",
    "violation.svg",
    STAGE_FILE,
];
/// The files a finished run must keep; the others may be left out when results are landed
/// (`results/land.sh` keeps no `steps.csv` and no stage).
pub(super) const REQUIRED_FILES: [&str; 3] = ["config.toml", "summary.json", "days.csv"];
/// Longest run name: it is a folder and a lock file name (255 bytes on most file
/// systems, with room for the lock's suffix).
pub const MAX_NAME_BYTES: usize = 200;

/// Where a run stands in an output directory: what [`run`] would do with it.
#[derive(Debug, Clone)]
pub enum RunState {
    /// Finished with this run key: [`run`] returns this summary.
    Finished(Box<RunSummary>),
    /// A finished first stage whose trained stage (`stage.safetensors`) was not kept
    /// (landed results): a boost of it recomputes the stage first, beside the stored run,
    /// and checks the recomputation against the stored `days.csv`.
    StageMissing(Box<RunSummary>),
    /// A checkpoint of this run key after `steps` environment steps: [`run`] resumes there.
    Resumable {
        /// Steps done.
        steps: u64,
    },
    /// A run of other inputs or settings, other code (a checkpoint) or a newer version
    /// under the same name: [`run`] refuses it and touches nothing.
    Conflict {
        /// Why.
        reason: String,
    },
    /// Damaged or edited: [`run`] moves the folder to `<out>/.quarantine/` and starts over.
    Corrupt {
        /// Why.
        reason: String,
    },
    /// Nothing usable: [`run`] starts it from step 0 (a first stage it needs may be done).
    ToDo,
}

/// What the store holds for a run, read and checked.
pub(super) enum Stored {
    Finished(Box<RunSummary>),
    /// A summary of this key from a store before manifests (sealed when next locked).
    Unsealed(Box<RunSummary>),
    Resume(Box<Resume>),
    Conflict(String),
    Corrupt(String),
    ToDo,
}

/// The state a learning run resumes from.
pub(super) struct Resume {
    pub(super) ckpt: Checkpoint,
    pub(super) rows: Vec<StepRow>,
    /// Wall seconds of the processes before (from the checkpoint; `None` if unrecorded).
    pub(super) earlier_wall_s: Option<f64>,
}

/// Where `cfg` stands in `out_dir`, without running, locking or writing anything.
pub fn run_state(cfg: &RunConfig, out_dir: &Path) -> Result<RunState, RunError> {
    run_state_with(cfg, out_dir, false)
}

/// [`run_state`], with checkpoints of other code resumable when `allow_other_code`.
pub fn run_state_with(
    cfg: &RunConfig,
    out_dir: &Path,
    allow_other_code: bool,
) -> Result<RunState, RunError> {
    let resolved = resolve(cfg)?;
    let dir = out_dir.join(&resolved.name);
    Ok(match inspect_run(&resolved, &dir, allow_other_code)? {
        Stored::Finished(s) | Stored::Unsealed(s) => RunState::Finished(s),
        Stored::Resume(r) => RunState::Resumable {
            steps: r.rows.len() as u64,
        },
        Stored::Conflict(reason) => RunState::Conflict { reason },
        Stored::Corrupt(reason) => RunState::Corrupt { reason },
        Stored::ToDo => RunState::ToDo,
    })
}

/// Where `first`, the first stage of a boost, stands for that boost: as [`run_state`],
/// but a finished stage without its `stage.safetensors` is [`RunState::StageMissing`].
pub fn stage_state(first: &RunConfig, out_dir: &Path) -> Result<RunState, RunError> {
    Ok(match run_state(first, out_dir)? {
        RunState::Finished(s) if !out_dir.join(first.name()).join(STAGE_FILE).is_file() => {
            RunState::StageMissing(s)
        }
        other => other,
    })
}

/// The code identity of this build.
pub fn code_identity() -> CodeIdentity {
    CodeIdentity::current(env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION"))
}

/// Reads and checks what `dir` holds for the run of `resolved`. Reads only; an I/O error
/// other than a missing file is an error, never a reason to start over.
pub(super) fn inspect_run(
    resolved: &ResolvedRun,
    dir: &Path,
    allow_other_code: bool,
) -> Result<Stored, RunError> {
    let name = resolved.name.clone();
    let setup_err = |message: String| RunError::Setup {
        run: name.clone(),
        message,
    };
    let code = code_identity();
    let expect = Expect {
        run_key: resolved.key(),
        code: &code,
        allow_other_code,
        required: &REQUIRED_FILES,
        legacy_checkpoint: CHECKPOINT_FILE,
    };
    let summary_path = dir.join("summary.json");
    Ok(match store::inspect(dir, &expect)? {
        Found::Empty => Stored::ToDo,
        Found::Foreign { reason } => Stored::Conflict(reason),
        Found::Corrupt { reason } => Stored::Corrupt(reason),
        Found::Finished { .. } => {
            let bytes = read_file(&summary_path)?;
            let summary: RunSummary = serde_json::from_slice(&bytes).map_err(|e| {
                setup_err(format!(
                    "{}: {e} (the file matches its manifest: was it written by another version?)",
                    summary_path.display()
                ))
            })?;
            Stored::Finished(Box::new(summary))
        }
        Found::Unsealed => {
            let bytes = read_file(&summary_path)?;
            match serde_json::from_slice::<RunSummary>(&bytes) {
                Ok(s) if s.provenance.run_key == resolved.key() => {
                    Stored::Unsealed(Box::new(s))
                }
                Ok(s) => Stored::Conflict(format!(
                    "`{}` holds a finished run of other inputs or settings (run key {}, this run {})",
                    dir.display(),
                    s.provenance.short_key(),
                    resolved.provenance.short_key()
                )),
                Err(e) => {
                    let format = serde_json::from_slice::<serde_json::Value>(&bytes)
                        .ok()
                        .and_then(|v| v.pointer("/provenance/format").and_then(|f| f.as_u64()));
                    match format {
                        Some(f) if f > FORMAT_VERSION as u64 => Stored::Conflict(format!(
                            "`{}` was written by a newer vvc (result format {f}; this one writes {FORMAT_VERSION}): read it with that version, or use another output directory",
                            summary_path.display()
                        )),
                        _ => Stored::Corrupt(format!("`{}`: {e}", summary_path.display())),
                    }
                }
            }
        }
        Found::Partial(partial) => {
            let ckpt = match Checkpoint::from_bytes(&partial.state) {
                Ok(c) => c,
                Err(e) => {
                    return Ok(Stored::Corrupt(format!(
                        "{}: {e}",
                        dir.join(&partial.record.state.0).display()
                    )))
                }
            };
            let rows = match read_rows(&partial.rows) {
                Ok(r) if r.len() as u64 == partial.record.steps => r,
                Ok(r) => {
                    return Ok(Stored::Corrupt(format!(
                        "{}: {} rows for a checkpoint of step {}",
                        dir.join(&partial.record.rows.0).display(),
                        r.len(),
                        partial.record.steps
                    )))
                }
                Err(e) => {
                    return Ok(Stored::Corrupt(format!(
                        "{}: {e}",
                        dir.join(&partial.record.rows.0).display()
                    )))
                }
            };
            let earlier_wall_s = ckpt.meta::<f64>(WALL_META).ok();
            Stored::Resume(Box::new(Resume {
                ckpt,
                rows,
                earlier_wall_s,
            }))
        }
        Found::LegacyCheckpoint(path) => {
            if !allow_other_code {
                return Ok(Stored::Conflict(format!(
                    "`{}` is a checkpoint of an earlier vvc (no code identity, no hash): resume it with --resume-other-code, or use another output directory",
                    path.display()
                )));
            }
            let bytes = read_file(&path)?;
            let legacy = Checkpoint::from_bytes(&bytes).and_then(|c| {
                let key: String = c.meta("run.key")?;
                let rows: Vec<StepRow> = c.meta("run.rows")?;
                Ok((c, key, rows))
            });
            match legacy {
                Err(e) => Stored::Corrupt(format!("{}: {e}", path.display())),
                Ok((_, key, _)) if key != resolved.key() => Stored::Conflict(format!(
                    "`{}` is a checkpoint of another run (run key {}, this run {})",
                    path.display(),
                    runs::hash::short(&key, 16),
                    resolved.provenance.short_key()
                )),
                Ok((ckpt, _, rows)) => {
                    let earlier_wall_s = ckpt.meta::<f64>(WALL_META).ok();
                    Stored::Resume(Box::new(Resume {
                        ckpt,
                        rows,
                        earlier_wall_s,
                    }))
                }
            }
        }
    })
}

/// The rows of a checkpoint (CSV, as `steps.csv`).
pub(super) fn read_rows(bytes: &[u8]) -> Result<Vec<StepRow>, String> {
    csv::Reader::from_reader(bytes)
        .deserialize()
        .collect::<Result<Vec<StepRow>, _>>()
        .map_err(|e| e.to_string())
}
