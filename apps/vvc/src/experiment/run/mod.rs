//! One run, start to finish: `runs/<name>/{config.toml, steps.csv, days.csv,
//! summary.json, *.svg}` (and `stage.safetensors` for a trained stage).
//!
//! A run is identified by its [`Provenance::run_key`], a hash of the numbers of its
//! network and profile and of the resolved settings its method reads ([`key`]).
//! `manifest.json` is written last and marks the run finished: a finished run with the
//! same key is not redone, one with another key is a conflict. A learning run writes a
//! checkpoint at day boundaries (see [`RunContext::checkpoint_every_s`]); a rerun
//! continues from it and ends bit-identical to an uninterrupted run. Every run
//! holds an exclusive lock (`<out>/.locks/<name>.lock`) while it works, so any number of
//! processes may share one output folder.
//!
//! The route of a run: [`resolve`] resolves the configuration once into one value
//! (name, key — made in [`key`] —, first stage, table, loaded inputs), the store says
//! where it stands ([`stored`]), an executor computes its rows ([`baseline`],
//! [`learn`]), and [`record`] writes what it recorded.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use rdrl::metrics::StepRecord;
use rdrl::residual::{Residual, ResidualMap};
use rdrl::sac::{GaussianActor, Sac};
use rdrl::trainer::{TrainError, Trainer};
use rdrl::{BasePolicy, Checkpoint, ConstantBase, Environment, Learner};
use serde::{Deserialize, Serialize};

use runs::io::{csv_bytes, read_file, stale_temporaries, write_atomic, write_csv, write_json};
use runs::plot::{line_chart, Chart, Series};
use runs::progress::{StepCount, StepKind, Steps};
use runs::store::{self, Expect, Found};
use runs::{CodeIdentity, FileLock, IoError};

use super::cache::{cached_table, CacheError, TableSpec};
use super::config::{BaseKind, Method, RunConfig};
use super::provenance::{Provenance, FORMAT_VERSION};
use crate::case::load_case;
use crate::device::{paper_default_devices, DeviceSet};
use crate::environment::{reward_total, ActionTable, DroopBase, ModelBase, VoltVarCurve, VvcEnv};
use crate::network::Network;
use crate::opf::{paper_rx_scale, ModelBasedPolicy, PolicyModel};
use crate::profile::{Profile, ScenarioConfig, STEPS_PER_DAY};

mod baseline;
mod key;
mod learn;
mod record;
mod resolve;
mod stored;

use baseline::*;
use learn::*;
pub use learn::{buffer_bytes, check_buffer_fits, machine_memory_bytes};
use record::*;
pub use record::{day_rows, DayRow, RunSummary, StepRow, Wall, FINAL_DAYS};
use resolve::*;
use stored::*;
pub use stored::{
    code_identity, run_state, run_state_with, stage_state, RunState, CHECKPOINT_FILE,
    MAX_NAME_BYTES, STAGE_FILE,
};

/// A run that could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Invalid configuration.
    #[error("{run}: invalid configuration: {message}")]
    Config {
        /// Run name.
        run: String,
        /// What is wrong.
        message: String,
    },
    /// The run directory holds another run (other inputs or settings), a checkpoint of
    /// other code, or results of a newer version: left as it is.
    #[error("{reason}; it is left as it is: move it away or choose another output directory")]
    Conflict {
        /// The directory.
        dir: String,
        /// What it holds.
        reason: String,
    },
    /// Loading the case, profile, devices or OPF failed.
    #[error("{run}: {message}")]
    Setup {
        /// Run name.
        run: String,
        /// What failed.
        message: String,
    },
    /// Training failed (carries the step).
    #[error("{run}: training failed: {source}")]
    Train {
        /// Run name.
        run: String,
        /// Cause.
        #[source]
        source: TrainError,
    },
    /// A result file could not be written.
    #[error(transparent)]
    Io(#[from] IoError),
}

/// Where results go, how progress is reported and how often a learning run checkpoints.
pub struct RunContext<'a> {
    /// The output directory (`runs/`); each run writes `<out>/<name>/`, caches go to
    /// `<out>/cache/`, locks to `<out>/.locks/`.
    pub out_dir: &'a Path,
    /// Told of environment steps as they are done (for a progress display).
    pub progress: &'a (dyn Fn(Steps) + Sync),
    /// Minimum wall time between two checkpoints of a learning run, seconds; checkpoints
    /// are written at day boundaries, so `0` writes one every simulated day.
    pub checkpoint_every_s: f64,
    /// Told what the run store did or waits for: a corrupt folder moved to quarantine, a
    /// lock held by another process, a stage recomputed, a leftover temporary removed.
    pub notice: &'a (dyn Fn(&str) + Sync),
    /// Resume checkpoints written by other code (another commit, `Cargo.lock` or CPU):
    /// the resumed run then does not continue the exact bits of the one interrupted.
    pub allow_other_code: bool,
}

impl<'a> RunContext<'a> {
    /// Results in `out_dir`, nothing reported, a checkpoint every simulated day, only
    /// checkpoints of this code resumed.
    pub fn quiet(out_dir: &'a Path) -> RunContext<'a> {
        RunContext {
            out_dir,
            progress: &|_| {},
            checkpoint_every_s: 0.0,
            notice: &|_| {},
            allow_other_code: false,
        }
    }
}

/// The run key of `cfg` (see [`key`]: the hash of what its numbers depend on).
pub fn run_key(cfg: &RunConfig) -> Result<String, RunError> {
    Ok(resolve(cfg)?.provenance.run_key)
}

/// The inputs of a configuration, loaded and resolved exactly as [`run`] resolves them
/// (validation, the paper's devices, scenario settings and AMBO factor for an embedded
/// feeder), for code that plays the environment outside the runner, such as the Python
/// package. Nothing is read from or written to a run folder.
pub struct RunInputs {
    /// The accurate network.
    pub net: Network,
    /// The devices on it.
    pub devices: DeviceSet,
    /// The load/generation profile.
    pub profile: Arc<Profile>,
    /// The configuration with every default filled in.
    pub resolved: RunConfig,
}

impl RunInputs {
    /// Loads and resolves the inputs of `cfg` (its method only decides which defaults
    /// are filled in, as for a run).
    pub fn load(cfg: &RunConfig) -> Result<RunInputs, RunError> {
        let r = resolve(cfg)?;
        Ok(RunInputs {
            net: r.net,
            devices: r.devices,
            profile: r.profile,
            resolved: r.cfg,
        })
    }

    /// The environment of a run of this configuration (its seed, days and scenarios).
    pub fn env(&self) -> Result<VvcEnv, crate::environment::EnvError> {
        let cfg = &self.resolved;
        VvcEnv::new(
            &self.net,
            &self.devices,
            &cfg.opf,
            Arc::clone(&self.profile),
            &cfg.env,
            cfg.seed,
        )
    }

    /// The model-based policy of `method` (`Mbo` or `Ambo`) as a run's action table
    /// computes it: the OPF on the accurate network, or on the one with r and x scaled
    /// by the resolved `opf.rx_scale`.
    pub fn model_based_policy(&self, method: Method) -> Result<ModelBasedPolicy, RunError> {
        let cfg = &self.resolved;
        let config_err = |message: String| RunError::Config {
            run: cfg.name(),
            message,
        };
        let model = match method {
            Method::Mbo => PolicyModel::Accurate,
            Method::Ambo => PolicyModel::Approximate {
                rx_scale: cfg.opf.rx_scale.ok_or_else(|| {
                    config_err("AMBO needs opf.rx_scale (the embedded feeders have the paper's; give it for any other case)".into())
                })?,
            },
            other => {
                return Err(config_err(format!(
                    "{} is not a model-based method (mbo or ambo)",
                    other.label()
                )))
            }
        };
        ModelBasedPolicy::new(&self.net, &self.devices, model, &cfg.opf).map_err(|e| {
            RunError::Setup {
                run: cfg.name(),
                message: e.to_string(),
            }
        })
    }

    /// The droop base with `curve` (IEEE 1547 Category B for `None`).
    pub fn droop_base(&self, curve: Option<VoltVarCurve>) -> Result<DroopBase, RunError> {
        DroopBase::new(curve.unwrap_or_default(), self.net.n_bus(), &self.devices).map_err(
            |message| RunError::Config {
                run: self.resolved.name(),
                message,
            },
        )
    }
}

/// Runs `cfg` (or returns its stored summary if it already finished): resolve (its key
/// with it) → store → execute → record.
pub fn run(cfg: &RunConfig, ctx: &RunContext<'_>) -> Result<RunSummary, RunError> {
    let resolved = resolve(cfg)?;
    let dir = ctx.out_dir.join(&resolved.name);
    let lock = ctx
        .out_dir
        .join(".locks")
        .join(format!("{}.lock", resolved.name));
    run_in(&resolved, ctx, &dir, &lock)
}

/// Runs `resolved` in the run folder `dir` under the lock `lock`.
fn run_in(
    resolved: &ResolvedRun,
    ctx: &RunContext<'_>,
    dir: &Path,
    lock: &Path,
) -> Result<RunSummary, RunError> {
    let cfg = &resolved.cfg;
    let name = &resolved.name;
    let _lock = FileLock::acquire_telling(lock, &|m| (ctx.notice)(&format!("{name}: {m}")))?;
    // Under the lock no write of this run is in flight: what an interrupted one left is
    // garbage of the store's own (a temporary file, a checkpoint its record never named).
    for stale in stale_temporaries(dir)
        .into_iter()
        .chain(store::orphan_checkpoints(dir, resolved.key()))
    {
        store::remove_if_present(&stale)?;
        (ctx.notice)(&format!(
            "{name}: removed `{}`, left by an interrupted write",
            stale.display()
        ));
    }
    // Store: where the run stands.
    let resume = match inspect_run(resolved, dir, ctx.allow_other_code)? {
        Stored::Finished(done) => {
            // A finished boost skips its first stage: its steps are done too.
            (ctx.progress)(Steps::Earlier(cfg.steps()));
            return Ok(*done);
        }
        Stored::Unsealed(done) => {
            store::seal(dir, resolved.key(), None, &RUN_FILES)?;
            (ctx.notice)(&format!(
                "{name}: sealed the finished run of an earlier vvc (wrote its manifest.json)"
            ));
            (ctx.progress)(Steps::Earlier(cfg.steps()));
            return Ok(*done);
        }
        Stored::Conflict(reason) => {
            return Err(RunError::Conflict {
                dir: dir.display().to_string(),
                reason,
            })
        }
        Stored::Corrupt(reason) => {
            let to = store::quarantine(ctx.out_dir, dir, &reason)?;
            (ctx.notice)(&format!(
                "{name}: {reason}; moved the folder to `{}` and starting over",
                to.display()
            ));
            None
        }
        Stored::Resume(r) => Some(*r),
        Stored::ToDo => None,
    };
    // A first stage is a run of its own, resumable and reusable by other boosts.
    if let Some(first) = &resolved.first_stage {
        ensure_stage(first, ctx)?;
    }
    let config_text = toml::to_string_pretty(&cfg).map_err(|e| RunError::Config {
        run: name.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&dir.join("config.toml"), config_text.as_bytes())?;
    // Execute.
    let started = Instant::now();
    let (rows, rates) = match cfg.method {
        Method::Mbo | Method::Ambo => model_based_rows(resolved, ctx)?,
        Method::Droop => droop_rows(resolved, ctx)?,
        Method::Drl | Method::Rdrl { .. } | Method::Brdrl { .. } => {
            learning_rows(resolved, ctx, dir, resume)?
        }
    };
    // Record.
    let summary = record_finished(
        resolved,
        dir,
        &rows,
        started.elapsed().as_secs_f64(),
        &rates,
    )?;
    (ctx.notice)(&format!(
        "computed {name}: {} steps in {:.1} s, results in `{}`",
        summary.steps,
        summary.wall_s,
        dir.display()
    ));
    Ok(summary)
}

/// What `vvc seal` did with a finished run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sealed {
    /// Sealed and keyed as today's code keys it: nothing to do.
    Current,
    /// From a store before manifests: its manifest written.
    Sealed,
    /// Stored under the run key of the keying before today's (which keyed settings the
    /// run does not read): moved to today's key, its numbers untouched.
    Rekeyed,
}

/// Brings the finished run of `cfg` in `out_dir` up to today's store, recomputing and
/// changing no number, under the run's lock: a run from a store before manifests is
/// sealed (its manifest written over the files present); a run stored under the key of
/// the previous keying ([`key`]) — checked to be exactly that key of this configuration
/// and inputs, its files checked against its manifest — gets today's key, the key's hex
/// string replaced in `summary.json` and `config.toml` (each holds it once, nothing else
/// of them changes) and its manifest rewritten. A run that is neither is left alone and
/// its state returned as the error's message.
pub fn seal_finished(cfg: &RunConfig, out_dir: &Path) -> Result<Sealed, RunError> {
    let resolved = resolve(cfg)?;
    let name = &resolved.name;
    let dir = out_dir.join(name);
    let _lock = FileLock::acquire(&out_dir.join(".locks").join(format!("{name}.lock")))?;
    let conflict = |reason: String| RunError::Conflict {
        dir: dir.display().to_string(),
        reason,
    };
    match inspect_run(&resolved, &dir, false)? {
        Stored::Finished(_) => Ok(Sealed::Current),
        Stored::Unsealed(_) => {
            store::seal(&dir, resolved.key(), None, &RUN_FILES)?;
            Ok(Sealed::Sealed)
        }
        // Perhaps the same run under the previous keying's key.
        Stored::Conflict(reason) => match rekey_finished(&resolved, &dir) {
            Ok(true) => Ok(Sealed::Rekeyed),
            Ok(false) => Err(conflict(reason)),
            Err(RekeyError::Io(e)) => Err(RunError::Io(e)),
            Err(RekeyError::Refused(why)) => Err(conflict(format!("{reason} ({why})"))),
        },
        Stored::Corrupt(reason) => Err(conflict(reason)),
        Stored::Resume(_) | Stored::ToDo => Err(RunError::Setup {
            run: name.clone(),
            message: "not finished: nothing to seal".into(),
        }),
    }
}

/// Why a finished run was not moved to today's key.
enum RekeyError {
    Io(IoError),
    Refused(String),
}

impl From<IoError> for RekeyError {
    fn from(e: IoError) -> Self {
        RekeyError::Io(e)
    }
}

/// Moves the finished run in `dir` from the previous keying's run key to `resolved`'s:
/// `Ok(false)` when `dir` does not hold that key (another run: left alone).
fn rekey_finished(resolved: &ResolvedRun, dir: &Path) -> Result<bool, RekeyError> {
    let legacy = key::legacy_run_key(&resolved.cfg, &resolved.provenance)
        .map_err(|e| RekeyError::Refused(e.to_string()))?;
    let code = code_identity();
    let expect = Expect {
        run_key: &legacy,
        code: &code,
        allow_other_code: false,
        required: &REQUIRED_FILES,
        legacy_checkpoint: CHECKPOINT_FILE,
    };
    let manifest = match store::inspect(dir, &expect)? {
        Found::Finished { manifest, .. } => Some(manifest),
        Found::Unsealed => None,
        _ => return Ok(false),
    };
    let summary_path = dir.join("summary.json");
    let summary: RunSummary = serde_json::from_slice(&read_file(&summary_path)?)
        .map_err(|e| RekeyError::Refused(format!("{}: {e}", summary_path.display())))?;
    if summary.provenance.run_key != legacy {
        return Ok(false);
    }
    // Every byte but the key's stays: the key is 64 hex digits, found exactly once.
    let mut rewritten = Vec::new();
    for file in ["summary.json", "config.toml"] {
        let path = dir.join(file);
        let text = String::from_utf8(read_file(&path)?)
            .map_err(|e| RekeyError::Refused(format!("{}: {e}", path.display())))?;
        if text.matches(legacy.as_str()).count() != 1 {
            return Err(RekeyError::Refused(format!(
                "`{}` does not hold its run key exactly once",
                path.display()
            )));
        }
        rewritten.push((path, text.replace(legacy.as_str(), resolved.key())));
    }
    for (path, text) in rewritten {
        write_atomic(&path, text.as_bytes())?;
    }
    let code = manifest.and_then(|m| m.code);
    store::seal(dir, resolved.key(), code.as_ref(), &RUN_FILES)?;
    Ok(true)
}

/// Makes sure the first stage `first` of a boost is finished *with* its trained stage.
/// Landed results keep no `stage.safetensors`: the stage is then recomputed in
/// `<out>/.stages/<name>/` (resumable there), its `days.csv` checked byte for byte against
/// the stored run's, and the stage file added to the stored run (nothing of it replaced).
fn ensure_stage(first: &Stage, ctx: &RunContext<'_>) -> Result<(), RunError> {
    let summary = run(&first.cfg, ctx)?;
    let name = first.name.clone();
    let dir = ctx.out_dir.join(&name);
    if dir.join(STAGE_FILE).is_file() {
        return Ok(());
    }
    let resolved = resolve(&first.cfg)?;
    let stages = ctx.out_dir.join(".stages");
    let rebuild = stages.join(&name);
    // The rebuild writes a whole run: never through a link out of `--out`.
    runs::io::refuse_symlink(&stages)?;
    runs::io::refuse_symlink(&rebuild)?;
    (ctx.notice)(&format!(
        "{name}: finished, but its {STAGE_FILE} was not kept (landed results keep only summaries): recomputing the stage ({} steps) in `{}`",
        summary.steps,
        rebuild.display()
    ));
    let lock = ctx
        .out_dir
        .join(".locks")
        .join(format!("{name}.stage.lock"));
    run_in(&resolved, ctx, &rebuild, &lock)?;
    let setup_err = |message: String| RunError::Setup {
        run: name.clone(),
        message,
    };
    let _lock = FileLock::acquire_telling(
        &ctx.out_dir.join(".locks").join(format!("{name}.lock")),
        &|m| (ctx.notice)(&format!("{name}: {m}")),
    )?;
    if dir.join(STAGE_FILE).is_file() {
        return Ok(()); // another process added it meanwhile
    }
    let (stored, again) = (
        read_file(&dir.join("days.csv"))?,
        read_file(&rebuild.join("days.csv"))?,
    );
    if stored != again {
        return Err(setup_err(format!(
            "the recomputed first stage in `{}` differs from the stored run's days.csv in `{}` (other code, or other inputs under the same run key): the stored run is left as it is",
            rebuild.display(),
            dir.display()
        )));
    }
    let stage = read_file(&rebuild.join(STAGE_FILE))?;
    write_atomic(&dir.join(STAGE_FILE), &stage)?;
    match store::inspect(
        &dir,
        &Expect {
            run_key: resolved.key(),
            code: &code_identity(),
            allow_other_code: false,
            required: &REQUIRED_FILES,
            legacy_checkpoint: CHECKPOINT_FILE,
        },
    )? {
        Found::Finished { manifest, .. } => {
            store::add_to_manifest(&dir, &manifest, STAGE_FILE)?;
        }
        _ => {
            store::seal(&dir, resolved.key(), None, &RUN_FILES)?;
        }
    }
    (ctx.notice)(&format!(
        "{name}: the recomputed stage reproduces the stored days.csv byte for byte; added {STAGE_FILE} to `{}`",
        dir.display()
    ));
    Ok(())
}

/// The cached action table the run reads ([`ResolvedRun::table`]), over the run's days
/// (computed once per content key; shared by every method and process of a sweep).
fn action_table(
    resolved: &ResolvedRun,
    ctx: &RunContext<'_>,
) -> Result<Arc<ActionTable>, RunError> {
    let cfg = &resolved.cfg;
    let setup_err = |message: String| RunError::Setup {
        run: resolved.name.clone(),
        message,
    };
    let model = resolved
        .table
        .ok_or_else(|| setup_err("the run reads no model-based table".into()))?;
    let scenario = cfg
        .env
        .scenario
        .as_ref()
        .ok_or_else(|| setup_err("the scenario is not resolved".into()))?;
    let spec = TableSpec {
        net: &resolved.net,
        devices: &resolved.devices,
        profile: &resolved.profile,
        input_hashes: (&resolved.provenance.network, &resolved.provenance.profile),
        scenario,
        opf: &key::keyed_opf(cfg),
        model,
        seed: cfg.seed,
        steps: (
            cfg.env.first_day * STEPS_PER_DAY,
            cfg.env.days * STEPS_PER_DAY,
        ),
    };
    cached_table(&ctx.out_dir.join("cache"), &spec, &|m| (ctx.notice)(m))
        .map(Arc::new)
        .map_err(|e| match e {
            CacheError::Io(e) => RunError::Io(e),
            CacheError::Opf(e) => setup_err(e.to_string()),
        })
}
