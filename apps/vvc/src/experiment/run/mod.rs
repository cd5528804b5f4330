//! One run, start to finish: `runs/<name>/{config.toml, steps.csv, days.csv,
//! summary.json, *.svg}` (and `stage.safetensors` for a trained stage).
//!
//! A run is identified by its [`Provenance::run_key`], a hash of the resolved
//! configuration and of the numbers of its network, devices and profile. `summary.json`
//! is written last and marks the run finished: a finished run with the same key is not
//! redone, one with another key is a conflict. A learning run writes
//! `checkpoint.safetensors` at day boundaries (see [`RunContext::checkpoint_every_s`]); a
//! rerun continues from it and ends bit-identical to an uninterrupted run. Every run
//! holds an exclusive lock (`<out>/.locks/<name>.lock`) while it works, so any number of
//! processes may share one output folder.
//!
//! The route of a run: [`prepare`] resolves the configuration and its key, the store
//! says where it stands ([`stored`]), an executor computes its rows ([`baseline`],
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
mod learn;
mod record;
mod stored;

use baseline::*;
use learn::*;
pub use learn::{buffer_bytes, check_buffer_fits, machine_memory_bytes};
use record::*;
pub use record::{day_rows, DayRow, RunSummary, StepRow, Wall, FINAL_DAYS};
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

/// The loaded pieces every method needs, and the configuration they resolve.
struct Setup {
    net: Network,
    devices: DeviceSet,
    profile: Arc<Profile>,
    /// The configuration as it runs: every default filled in, derived fields set.
    resolved: RunConfig,
    provenance: Provenance,
}

/// Validates `cfg` and loads what it runs on.
fn prepare(cfg: &RunConfig) -> Result<Setup, RunError> {
    let name = cfg.name();
    if name.len() > MAX_NAME_BYTES {
        return Err(RunError::Config {
            run: format!("{}…", runs::hash::short(&name, 40)),
            message: format!(
                "the run name is {} bytes, more than the {MAX_NAME_BYTES} a folder and lock file name may hold: write λ with fewer digits",
                name.len()
            ),
        });
    }
    cfg.validate().map_err(|message| RunError::Config {
        run: name.clone(),
        message,
    })?;
    load_setup(cfg).map_err(|message| RunError::Setup { run: name, message })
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
        let setup = prepare(cfg)?;
        Ok(RunInputs {
            net: setup.net,
            devices: setup.devices,
            profile: setup.profile,
            resolved: setup.resolved,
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
        let model = policy_model(cfg, method)?;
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

/// The network model of a model-based `method`: MBO's accurate network, or AMBO's with r
/// and x scaled by `cfg.opf.rx_scale` (which must be resolved).
fn policy_model(cfg: &RunConfig, method: Method) -> Result<PolicyModel, RunError> {
    match method {
        Method::Mbo => Ok(PolicyModel::Accurate),
        Method::Ambo => Ok(PolicyModel::Approximate {
            rx_scale: cfg.opf.rx_scale.ok_or_else(|| RunError::Config {
                run: cfg.name(),
                message: "AMBO needs opf.rx_scale (the embedded feeders have the paper's; give it for any other case)".into(),
            })?,
        }),
        other => Err(RunError::Config {
            run: cfg.name(),
            message: format!("{} is not a model-based method (mbo or ambo)", other.label()),
        }),
    }
}

/// Runs `cfg` (or returns its stored summary if it already finished).
pub fn run(cfg: &RunConfig, ctx: &RunContext<'_>) -> Result<RunSummary, RunError> {
    let setup = prepare(cfg)?;
    let name = cfg.name();
    let dir = ctx.out_dir.join(&name);
    let lock = ctx.out_dir.join(".locks").join(format!("{name}.lock"));
    run_in(&setup, ctx, &dir, &lock)
}

/// Runs `setup` in the run folder `dir` under the lock `lock`.
fn run_in(
    setup: &Setup,
    ctx: &RunContext<'_>,
    dir: &Path,
    lock: &Path,
) -> Result<RunSummary, RunError> {
    let cfg = &setup.resolved;
    let name = cfg.name();
    let config_err = |message: String| RunError::Config {
        run: name.clone(),
        message,
    };
    let _lock = FileLock::acquire_telling(lock, &|m| (ctx.notice)(&format!("{name}: {m}")))?;
    // Under the lock no write of this run is in flight: what an interrupted one left is
    // garbage of the store's own (a temporary file, a checkpoint its record never named).
    for stale in stale_temporaries(dir)
        .into_iter()
        .chain(store::orphan_checkpoints(dir))
    {
        store::remove_if_present(&stale)?;
        (ctx.notice)(&format!(
            "{name}: removed `{}`, left by an interrupted write",
            stale.display()
        ));
    }
    let resume = match inspect_run(setup, dir, ctx.allow_other_code)? {
        Stored::Finished(done) => {
            // A finished boost skips its first stage: its steps are done too.
            (ctx.progress)(Steps::Earlier(cfg.steps()));
            return Ok(*done);
        }
        Stored::Unsealed(done) => {
            store::seal(dir, &setup.provenance.run_key, None, &RUN_FILES)?;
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
    if let Some(first) = cfg.first_stage() {
        ensure_stage(&first, ctx)?;
    }
    let config_text = toml::to_string_pretty(&cfg).map_err(|e| config_err(e.to_string()))?;
    write_atomic(&dir.join("config.toml"), config_text.as_bytes())?;

    let started = Instant::now();
    let (rows, rates) = match cfg.method {
        Method::Mbo | Method::Ambo => model_based_rows(setup, ctx)?,
        Method::Droop => droop_rows(setup, ctx)?,
        _ => learning_rows(setup, ctx, dir, resume)?,
    };
    let wall_s = started.elapsed().as_secs_f64();
    let days = day_rows(&rows);
    write_csv(&dir.join("steps.csv"), &rows)?;
    write_csv(&dir.join("days.csv"), &days)?;
    plot_run(dir, &name, &days)?;
    let summary = summarise(setup, &rows, &days, wall_s, &rates);
    write_json(&dir.join("summary.json"), &summary)?;
    let code = code_identity();
    store::seal(dir, &setup.provenance.run_key, Some(&code), &RUN_FILES)?;
    // The finished result supersedes the run's checkpoint (the store's own files).
    store::remove_partial(dir, &setup.provenance.run_key)?;
    store::remove_if_present(&dir.join(CHECKPOINT_FILE))?;
    (ctx.notice)(&format!(
        "computed {name}: {} steps in {:.1} s, results in `{}`",
        summary.steps,
        summary.wall_s,
        dir.display()
    ));
    Ok(summary)
}

/// Seals the finished run of `cfg` in `out_dir` if it comes from a store before manifests
/// (a `summary.json` of today's run key and no `manifest.json`): writes its manifest over
/// the files present, under the run's lock, recomputing and changing nothing. Returns
/// whether it sealed; a run that is not finished with today's key is left alone and its
/// state returned as the error's message.
pub fn seal_finished(cfg: &RunConfig, out_dir: &Path) -> Result<bool, RunError> {
    let setup = prepare(cfg)?;
    let name = cfg.name();
    let dir = out_dir.join(&name);
    let _lock = FileLock::acquire(&out_dir.join(".locks").join(format!("{name}.lock")))?;
    match inspect_run(&setup, &dir, false)? {
        Stored::Finished(_) => Ok(false),
        Stored::Unsealed(_) => {
            store::seal(&dir, &setup.provenance.run_key, None, &RUN_FILES)?;
            Ok(true)
        }
        Stored::Conflict(reason) | Stored::Corrupt(reason) => Err(RunError::Conflict {
            dir: dir.display().to_string(),
            reason,
        }),
        Stored::Resume(_) | Stored::ToDo => Err(RunError::Setup {
            run: name,
            message: "not finished: nothing to seal".into(),
        }),
    }
}

/// Makes sure the first stage `first` of a boost is finished *with* its trained stage.
/// Landed results keep no `stage.safetensors`: the stage is then recomputed in
/// `<out>/.stages/<name>/` (resumable there), its `days.csv` checked byte for byte against
/// the stored run's, and the stage file added to the stored run (nothing of it replaced).
fn ensure_stage(first: &RunConfig, ctx: &RunContext<'_>) -> Result<(), RunError> {
    let summary = run(first, ctx)?;
    let name = first.name();
    let dir = ctx.out_dir.join(&name);
    if dir.join(STAGE_FILE).is_file() {
        return Ok(());
    }
    let setup = prepare(first)?;
    let rebuild = ctx.out_dir.join(".stages").join(&name);
    (ctx.notice)(&format!(
        "{name}: finished, but its {STAGE_FILE} was not kept (landed results keep only summaries): recomputing the stage ({} steps) in `{}`",
        summary.steps,
        rebuild.display()
    ));
    let lock = ctx
        .out_dir
        .join(".locks")
        .join(format!("{name}.stage.lock"));
    run_in(&setup, ctx, &rebuild, &lock)?;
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
            run_key: &setup.provenance.run_key,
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
            store::seal(&dir, &setup.provenance.run_key, None, &RUN_FILES)?;
        }
    }
    (ctx.notice)(&format!(
        "{name}: the recomputed stage reproduces the stored days.csv byte for byte; added {STAGE_FILE} to `{}`",
        dir.display()
    ));
    Ok(())
}

/// Loads the case, devices and profile and resolves every default of `cfg` from them:
/// the paper's devices, IB-ER scale and AMBO `rx_scale` only for a network whose numbers
/// are one of the embedded feeders'.
fn load_setup(cfg: &RunConfig) -> Result<Setup, String> {
    let case = load_case(&cfg.case).map_err(|e| e.to_string())?;
    let net = Network::from_case(&case).map_err(|e| e.to_string())?;
    let paper = net.embedded_match();
    let specs = match (&cfg.devices, paper) {
        (Some(d), _) => d.clone(),
        (None, Some(name)) => paper_default_devices(name)
            .ok_or_else(|| format!("no default devices for {name}"))?,
        (None, None) => {
            return Err(format!(
                "`{}` is not one of the embedded feeders, so it has no default devices: give them with --devices FILE (TOML or JSON) or `devices` in the run configuration",
                cfg.case
            ))
        }
    };
    let devices = DeviceSet::for_network(&net, &specs).map_err(|e| e.to_string())?;
    let profile = match &cfg.profile {
        Some(p) => Profile::from_path(Path::new(p)),
        None => Profile::embedded(),
    }
    .map_err(|e| e.to_string())?;
    let mut resolved = cfg.clone();
    resolved.provenance = None;
    let days = cfg.env.days;
    let in_profile = cfg
        .env
        .first_day
        .checked_add(days)
        .is_some_and(|end| end <= profile.n_days());
    if !in_profile {
        return Err(format!(
            "days {}..{}+{days} are outside the profile's {} days",
            cfg.env.first_day,
            cfg.env.first_day,
            profile.n_days()
        ));
    }
    resolved.train.total_steps = (days * STEPS_PER_DAY) as u64;
    resolved.train.seed = cfg.seed;
    resolved.sac.seed = cfg.seed;
    resolved.env.scenario = Some(cfg.env.scenario.unwrap_or_else(|| match paper {
        Some(name) => ScenarioConfig::paper(name),
        None => ScenarioConfig::default(),
    }));
    if resolved.opf.rx_scale.is_none() {
        resolved.opf.rx_scale = paper.and_then(paper_rx_scale);
    }
    resolved.devices = Some(specs.clone());
    if cfg.uses_droop() {
        resolved.droop = Some(cfg.droop.unwrap_or_default());
    }
    // The key sees contents, not paths: the case and profile enter through their hashes;
    // a model-based run's key leaves out the learner and training settings it never uses.
    let key_json = if cfg.method.learns() {
        // The matmul thread count changes no bit of a result (tested), so it is keyed as 1:
        // a run may be resumed with another.
        serde_json::to_string(&RunConfig {
            case: String::new(),
            profile: None,
            sac: rdrl::SacConfig {
                threads: 1,
                ..resolved.sac.clone()
            },
            ..resolved.clone()
        })
    } else if cfg.method == Method::Droop {
        serde_json::to_string(&(
            &resolved.method,
            resolved.seed,
            &resolved.env,
            &resolved.opf,
            &resolved.devices,
            &resolved.droop,
        ))
    } else {
        serde_json::to_string(&(
            &resolved.method,
            resolved.seed,
            &resolved.env,
            &resolved.opf,
            &resolved.devices,
        ))
    }
    .map_err(|e| e.to_string())?;
    let provenance = Provenance::new(&net, &specs, &profile, &key_json);
    resolved.provenance = Some(provenance.clone());
    Ok(Setup {
        net,
        devices,
        profile: Arc::new(profile),
        resolved,
        provenance,
    })
}

/// The cached action table of a model-based policy over the run's days (computed once
/// per content key; shared by every method and process of a sweep).
fn action_table(
    setup: &Setup,
    model: Method,
    ctx: &RunContext<'_>,
) -> Result<Arc<ActionTable>, RunError> {
    let cfg = &setup.resolved;
    let model = policy_model(cfg, model)?;
    let spec = TableSpec {
        net: &setup.net,
        devices: &setup.devices,
        profile: &setup.profile,
        input_hashes: (&setup.provenance.network, &setup.provenance.profile),
        scenario: cfg.env.scenario.as_ref().expect("resolved"),
        opf: &cfg.opf,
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
            CacheError::Opf(e) => RunError::Setup {
                run: cfg.name(),
                message: e.to_string(),
            },
        })
}
