//! One run, start to finish, in the run store of the `runs` crate:
//! `<out>/<name>/{config.json, days.csv, summary.json}` and, for a learning run,
//! `train.csv` (one row per training day: its saving and penalty and the mean of its SAC
//! updates' diagnostics), `curve.csv` (the deterministic policy on the validation days
//! every `eval_every_days`, and on the run's evaluation days at the end), `curve.svg` and
//! `stage.safetensors`; `manifest.json` is written last.
//!
//! The route: [`resolve`] the configuration into its key → the store says where the run
//! folder stands (finished: reuse; partial: resume; foreign: refuse; corrupt: quarantine)
//! → an executor computes the rows → the files are written and sealed. A run holds the
//! lock `<out>/.locks/<name>.lock` while it works; a learning run checkpoints at day
//! boundaries and resumes bit-identically.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use grid::network::Network;
use rdrl::residual::{BoundsFit, Residual, ResidualMap};
use rdrl::sac::{GaussianActor, Guards, Sac, SacConfig};
use rdrl::trainer::{TrainConfig, Trainer};
use rdrl::{BaseInput, BasePolicy, Checkpoint, ConstantBase, Environment, Learner};
use serde::{Deserialize, Serialize};

use runs::io::{read_file, stale_temporaries, write_csv, write_json};
use runs::plot::{line_chart, Chart, Series as Line};
use runs::store::{self, Expect, Found};
use runs::{CodeIdentity, FileLock, IoError};

use super::config::{EvalSet, Learning, Method, RunConfig};
use crate::data::{feeder, Series, SLOTS};
use crate::env::{DayOrder, EssEnv};
use crate::evaluate::{play_day_observed, play_days, DayResult, RolloutError};
use crate::fleet::Fleet;
use crate::policy::{dispatcher_with, oracle_plan, Drain, Mpc, PlanPolicy, PolicyError};
use crate::task::Task;

/// Version of the run files; part of every run key. 2: the task in every run, the reward's
/// penalty of € 2000 per p.u., violations beyond 1e-6 p.u., the MPC's voltage margin, and
/// learning runs with the normalised base action, the spanning residual map, their
/// updates' diagnostics and a validation curve.
pub const FORMAT: u32 = 2;
/// Files every finished run has.
const REQUIRED: [&str; 3] = ["config.json", "days.csv", "summary.json"];
/// The trained stage of a learning run.
pub const STAGE_FILE: &str = "stage.safetensors";

/// A run that could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The data or the setup failed.
    #[error("{run}: {message}")]
    Setup {
        /// Run name.
        run: String,
        /// What failed.
        message: String,
    },
    /// The folder holds another run, another code's checkpoint or a newer version's files.
    #[error(
        "{dir}: {reason}; it is left as it is: move it away or choose another output directory"
    )]
    Conflict {
        /// The folder.
        dir: String,
        /// What it holds.
        reason: String,
    },
    /// A run this one builds on is not finished.
    #[error("{run}: needs the finished run `{needs}` in the same output directory first")]
    Missing {
        /// Run name.
        run: String,
        /// The run it needs.
        needs: String,
    },
    /// Playing or training failed.
    #[error("{run}: {message}")]
    Failed {
        /// Run name.
        run: String,
        /// What failed.
        message: String,
    },
    /// A file could not be read or written.
    #[error(transparent)]
    Io(#[from] IoError),
}

/// The feeder, the series and the fleet every run uses, loaded once.
pub struct World {
    /// The 34-node feeder.
    pub net: Network,
    /// The 169 days.
    pub series: Arc<Series>,
    /// The five batteries.
    pub fleet: Fleet,
    /// SHA-256 of the network's numbers and of the series, for run keys.
    pub data_hash: String,
}

impl World {
    /// The embedded data and RL-ADN's fleet.
    pub fn embedded() -> Result<World, crate::data::DataError> {
        let net = feeder()?;
        let series = Arc::new(Series::embedded(&net)?);
        let days: Vec<DayData<'_>> = series
            .days
            .iter()
            .map(|d| (d.date.as_str(), &d.net_load_mw, &d.price))
            .collect();
        let data_hash = runs::hash::hash_json(&(net.content_hash(), days));
        Ok(World {
            net,
            series,
            fleet: Fleet::rl_adn(),
            data_hash,
        })
    }

    /// The days a run is evaluated on; an `eval_limit` beyond the set's size is an error
    /// (it would be the whole set under another run name).
    pub fn eval_days(&self, cfg: &RunConfig) -> Result<Vec<usize>, String> {
        let (set, all): (&str, Vec<usize>) = match cfg.raw().eval {
            EvalSet::Test => ("test", self.series.test.clone()),
            EvalSet::Validation => ("validation", self.validation_days()),
        };
        match cfg.raw().eval_limit {
            Some(k) if k > all.len() => Err(format!(
                "eval_limit = {k}: the {set} set has {} days; give at most {} or leave it out",
                all.len(),
                all.len()
            )),
            Some(k) => Ok(all[..k].to_vec()),
            None => Ok(all),
        }
    }

    /// The validation days: every tenth training day (13 days).
    pub fn validation_days(&self) -> Vec<usize> {
        self.series.train.iter().copied().step_by(10).collect()
    }

    /// An environment of `task` on the days of `pool`, drawn in `order`.
    pub fn env(&self, task: Task, pool: Vec<usize>, order: DayOrder) -> Result<EssEnv, String> {
        EssEnv::new(
            &self.net,
            Arc::clone(&self.series),
            self.fleet.clone(),
            pool,
            order,
        )
        .map(|e| e.with_task(task))
        .map_err(|e| e.to_string())
    }

    /// The MPC base of `task`.
    pub fn mpc(&self, task: Task) -> Result<Mpc, String> {
        Mpc::new(
            &self.net,
            &self.fleet,
            Arc::clone(&self.series),
            task.mpc_forecast(),
            task,
        )
        .map_err(|e| e.to_string())
    }
}

/// A day as the data hash covers it: date, net loads, prices.
type DayData<'a> = (&'a str, &'a Vec<Vec<f64>>, &'a Vec<f64>);

/// Where results go and what a caller is told.
pub struct RunContext<'a> {
    /// The output directory.
    pub out_dir: &'a Path,
    /// Told of progress: run name, training days done, of how many, steps per second.
    pub progress: &'a (dyn Fn(&str, u64, u64, f64) + Sync),
    /// Told what the store did or waits for.
    pub notice: &'a (dyn Fn(&str) + Sync),
    /// Minimum seconds between checkpoints (written at day boundaries; 0 = every day).
    pub checkpoint_every_s: f64,
    /// Resume checkpoints of other code (another commit, `Cargo.lock` or CPU).
    pub allow_other_code: bool,
}

impl<'a> RunContext<'a> {
    /// Results in `out_dir`, nothing reported, a checkpoint every day.
    pub fn quiet(out_dir: &'a Path) -> RunContext<'a> {
        RunContext {
            out_dir,
            progress: &|_, _, _, _| {},
            notice: &|_| {},
            checkpoint_every_s: 0.0,
            allow_other_code: false,
        }
    }
}

/// What `config.json` holds: the configuration, its key and what the key covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resolved {
    /// The run.
    pub config: RunConfig,
    /// [`FORMAT`].
    pub format: u32,
    /// Hash of the data (network and series).
    pub data_hash: String,
    /// SHA-256 of the three above: the run key.
    pub run_key: String,
}

/// The key of `cfg` on `world`.
pub fn resolve(cfg: &RunConfig, world: &World) -> Resolved {
    let run_key = runs::hash::hash_json(&(cfg, FORMAT, &world.data_hash));
    Resolved {
        config: cfg.clone(),
        format: FORMAT,
        data_hash: world.data_hash.clone(),
        run_key,
    }
}

/// One training day of a learning run: what its stochastic actions gave and the mean of
/// its SAC updates' statistics (`UpdateStats`; empty before learning starts). Critic
/// values and losses are per reward component (saving, voltage), in reward units.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainDay {
    /// Training day, from 1.
    pub day: u64,
    /// Σ saving of the (stochastic) training actions, €.
    pub saving_eur: f64,
    /// Σ voltage penalty.
    pub voltage_penalty: f64,
    /// SAC updates made during the day.
    pub updates: u64,
    /// Critic loss of the saving component.
    pub critic_loss_saving: Option<f64>,
    /// Critic loss of the voltage component.
    pub critic_loss_voltage: Option<f64>,
    /// Actor loss.
    pub actor_loss: Option<f64>,
    /// Temperature α after the day's last update.
    pub alpha: Option<f64>,
    /// Policy entropy estimate.
    pub entropy: Option<f64>,
    /// Mean critic value of the saving component.
    pub q_mean_saving: Option<f64>,
    /// Mean critic value of the voltage component.
    pub q_mean_voltage: Option<f64>,
    /// Largest |Q| of the day, saving component.
    pub q_abs_max_saving: Option<f64>,
    /// Largest |Q| of the day, voltage component.
    pub q_abs_max_voltage: Option<f64>,
    /// Critics' gradient norm before clipping.
    pub critic_grad_norm: Option<f64>,
    /// Actor's gradient norm before clipping.
    pub actor_grad_norm: Option<f64>,
}

/// The running means of one day's update statistics.
#[derive(Default)]
struct DayStats {
    steps: u64,
    updates: u64,
    sums: [f64; 8],
    last_alpha: Option<f64>,
    q_abs_max: [f64; 2],
}

impl DayStats {
    /// Adds one step's mean statistics of its `updates` updates.
    fn add(&mut self, s: &rdrl::UpdateStats, updates: u64) {
        let at = |v: &[f64], k: usize| v.get(k).copied().unwrap_or(f64::NAN);
        let x = [
            at(&s.critic_loss, 0),
            at(&s.critic_loss, 1),
            s.actor_loss,
            s.entropy.unwrap_or(f64::NAN),
            at(&s.q_mean, 0),
            at(&s.q_mean, 1),
            s.critic_grad_norm.unwrap_or(f64::NAN),
            s.actor_grad_norm.unwrap_or(f64::NAN),
        ];
        for (a, v) in self.sums.iter_mut().zip(x) {
            *a += v;
        }
        for (k, m) in self.q_abs_max.iter_mut().enumerate() {
            *m = m.max(at(&s.q_abs_max, k));
        }
        self.last_alpha = s.alpha;
        self.steps += 1;
        self.updates += updates;
    }

    /// The day's row, and the statistics cleared for the next day.
    fn take(&mut self, day: u64, saving_eur: f64, voltage_penalty: f64) -> TrainDay {
        let d = std::mem::take(self);
        let mean = |k: usize| (d.steps > 0).then(|| d.sums[k] / d.steps as f64);
        let some = |v: f64| (d.steps > 0).then_some(v);
        TrainDay {
            day,
            saving_eur,
            voltage_penalty,
            updates: d.updates,
            critic_loss_saving: mean(0),
            critic_loss_voltage: mean(1),
            actor_loss: mean(2),
            alpha: d.last_alpha,
            entropy: mean(3),
            q_mean_saving: mean(4),
            q_mean_voltage: mean(5),
            q_abs_max_saving: some(d.q_abs_max[0]),
            q_abs_max_voltage: some(d.q_abs_max[1]),
            critic_grad_norm: mean(6),
            actor_grad_norm: mean(7),
        }
    }
}

/// A learning-curve point: the deterministic policy on a set of days.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Training days done.
    pub days_trained: u64,
    /// Which days: `validation` (every `eval_every_days`), or the run's evaluation set
    /// (`test` or `validation`) for the last point.
    pub days: String,
    /// Mean day return over the evaluation days.
    pub mean_return: f64,
    /// Mean day saving, €.
    pub mean_saving_eur: f64,
    /// Steps with a voltage violation, summed over the evaluation days.
    pub violation_steps: usize,
}

/// A finished run's `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Run name.
    pub name: String,
    /// The run.
    pub config: RunConfig,
    /// Evaluation days.
    pub days: usize,
    /// Σ saving over the evaluation days, €.
    pub saving_eur: f64,
    /// Σ voltage penalty.
    pub voltage_penalty: f64,
    /// Steps with a violation, summed.
    pub violation_steps: usize,
    /// Days with at least one violation.
    pub violation_days: usize,
    /// Σ |p| Δt, MWh.
    pub energy_moved_mwh: f64,
    /// Oracle only: largest `w l − P² − Q²` of the SOCP (p.u.²) and largest gap between the
    /// SOCP's and the AC power flow's battery-bus voltages (p.u.) over the days.
    pub exactness: Option<(f64, f64)>,
    /// Wall seconds over every process that ran it.
    pub wall_s: f64,
    /// Environment steps per second of training (learning runs).
    pub train_steps_per_s: Option<f64>,
    /// The code that produced it.
    pub code: CodeIdentity,
}

/// The code identity of this build.
pub fn code_identity() -> CodeIdentity {
    CodeIdentity::current(env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION"))
}

/// Runs `cfg` (or returns its stored summary if it already finished).
pub fn run(cfg: &RunConfig, world: &World, ctx: &RunContext<'_>) -> Result<RunSummary, RunError> {
    let resolved = resolve(cfg, world);
    let name = cfg.name();
    let days = world.eval_days(cfg).map_err(|message| RunError::Failed {
        run: name.clone(),
        message,
    })?;
    let dir = ctx.out_dir.join(&name);
    let lock = ctx.out_dir.join(".locks").join(format!("{name}.lock"));
    let _lock = FileLock::acquire_telling(&lock, &|m| (ctx.notice)(&format!("{name}: {m}")))?;
    for stale in stale_temporaries(&dir)
        .into_iter()
        .chain(store::orphan_checkpoints(&dir, &resolved.run_key))
    {
        store::remove_if_present(&stale)?;
        (ctx.notice)(&format!(
            "{name}: removed `{}`, left by an interrupted write",
            stale.display()
        ));
    }
    let code = code_identity();
    let partial = match inspect(cfg, &resolved, &dir, &code, ctx.allow_other_code)? {
        Found::Finished { .. } => return read_summary(&dir, &name),
        Found::Partial(p) => Some(p),
        Found::Foreign { reason } => {
            return Err(RunError::Conflict {
                dir: dir.display().to_string(),
                reason,
            })
        }
        Found::Unsealed | Found::LegacyCheckpoint(_) => {
            return Err(RunError::Conflict {
                dir: dir.display().to_string(),
                reason: "it holds files no ess run store wrote".into(),
            })
        }
        Found::Corrupt { reason } => {
            let to = store::quarantine(ctx.out_dir, &dir, &reason)?;
            (ctx.notice)(&format!("{name}: {reason}; moved to `{}`", to.display()));
            None
        }
        Found::Empty => None,
    };
    std::fs::create_dir_all(&dir).map_err(runs::io::io_err("cannot create", &dir))?;
    write_json(&dir.join("config.json"), &resolved)?;
    let started = Instant::now();
    let fail = |message: String| RunError::Failed {
        run: name.clone(),
        message,
    };
    let task = cfg.raw().task;
    let mut env = world
        .env(task, days.clone(), DayOrder::InOrder)
        .map_err(fail)?;
    let mpc = || world.mpc(task).map_err(fail);
    let mut files: Vec<&str> = REQUIRED.to_vec();
    let (rows, exactness, earlier_wall, rate) = match cfg.raw().method {
        Method::Oracle | Method::OracleBand => {
            let penalty = match cfg.raw().method {
                Method::Oracle => crate::env::PENALTY,
                _ => crate::policy::BAND_PENALTY,
            };
            let (rows, gaps) = run_oracle(world, &mut env, &days, penalty, task)
                .map_err(|e| fail(e.to_string()))?;
            (rows, Some(gaps), 0.0, None)
        }
        Method::Mpc => {
            let rows = play_days(&mut env, &mut mpc()?, &days).map_err(|e| fail(e.to_string()))?;
            (rows, None, 0.0, None)
        }
        Method::Drain => {
            let rows = play_days(&mut env, &mut Drain::new(&world.fleet), &days)
                .map_err(|e| fail(e.to_string()))?;
            (rows, None, 0.0, None)
        }
        Method::Sac | Method::Rdrl | Method::Brdrl => {
            let base = match cfg.raw().method {
                Method::Sac => LearnBase::Center(ConstantBase::center(&world.fleet.action_space())),
                Method::Rdrl => LearnBase::Mpc(Box::new(mpc()?)),
                _ => LearnBase::Stage(Box::new(first_stage(cfg, world, ctx, mpc()?)?)),
            };
            let out = learn(
                cfg,
                &resolved,
                world,
                ctx,
                &dir,
                base,
                partial.map(|p| *p),
                &days,
            )?;
            files.extend(["train.csv", "curve.csv", STAGE_FILE, "curve.svg"]);
            (out.rows, None, out.earlier_wall_s, Some(out.steps_per_s))
        }
    };
    write_csv(&dir.join("days.csv"), &rows)?;
    let summary = RunSummary {
        name: name.clone(),
        config: cfg.clone(),
        days: rows.len(),
        saving_eur: rows.iter().map(|r| r.saving_eur).sum(),
        voltage_penalty: rows.iter().map(|r| r.voltage_penalty).sum(),
        violation_steps: rows.iter().map(|r| r.violation_steps).sum(),
        violation_days: rows.iter().filter(|r| r.violation_steps > 0).count(),
        energy_moved_mwh: rows.iter().map(|r| r.energy_moved_kwh).sum::<f64>() / 1000.0,
        exactness,
        wall_s: earlier_wall + started.elapsed().as_secs_f64(),
        train_steps_per_s: rate,
        code: code.clone(),
    };
    write_json(&dir.join("summary.json"), &summary)?;
    store::seal(&dir, &resolved.run_key, Some(&code), &files)?;
    store::remove_partial(&dir, &resolved.run_key)?;
    Ok(summary)
}

/// What the store finds of `cfg` in its folder `dir`.
fn inspect(
    cfg: &RunConfig,
    resolved: &Resolved,
    dir: &Path,
    code: &CodeIdentity,
    allow_other_code: bool,
) -> Result<Found, RunError> {
    let mut required: Vec<&str> = REQUIRED.to_vec();
    if cfg.raw().method.learns() {
        required.push(STAGE_FILE);
    }
    let expect = Expect {
        run_key: &resolved.run_key,
        code,
        allow_other_code,
        required: &required,
        legacy_checkpoint: "checkpoint.safetensors",
    };
    Ok(store::inspect(dir, &expect)?)
}

/// Where a run stands in an output directory, as [`run`] would find it.
#[derive(Debug, Clone)]
pub enum Standing {
    /// Finished, sealed and intact: reused as it is.
    Finished(Box<RunSummary>),
    /// A checkpoint of this run and code: resumed after this many environment steps.
    Resumable(u64),
    /// Another run's, another code's or unknown files: refused, left as they are.
    Conflict(String),
    /// Damaged or edited: moved to `.quarantine/` and redone.
    Damaged(String),
    /// Nothing yet.
    ToRun,
}

/// Where `cfg` stands in `out` (nothing is changed).
pub fn standing(
    cfg: &RunConfig,
    world: &World,
    out: &Path,
    allow_other_code: bool,
) -> Result<Standing, RunError> {
    let resolved = resolve(cfg, world);
    let dir = out.join(cfg.name());
    Ok(
        match inspect(cfg, &resolved, &dir, &code_identity(), allow_other_code)? {
            Found::Finished { .. } => {
                Standing::Finished(Box::new(read_summary(&dir, &cfg.name())?))
            }
            Found::Partial(p) => Standing::Resumable(p.record.steps),
            Found::Foreign { reason } => Standing::Conflict(reason),
            Found::Unsealed | Found::LegacyCheckpoint(_) => {
                Standing::Conflict("it holds files no ess run store wrote".into())
            }
            Found::Corrupt { reason } => Standing::Damaged(reason),
            Found::Empty => Standing::ToRun,
        },
    )
}

/// The stored summary of a finished run.
pub fn read_summary(dir: &Path, name: &str) -> Result<RunSummary, RunError> {
    let path = dir.join("summary.json");
    let bytes = read_file(&path)?;
    serde_json::from_slice(&bytes).map_err(|e| RunError::Conflict {
        dir: dir.display().to_string(),
        reason: format!("`{}` of run {name} does not parse: {e}", path.display()),
    })
}

/// The oracle on each day: the SOCP plan played through the AC environment, with the
/// relaxation's exactness (largest cone gap, largest SOCP-vs-AC voltage gap).
fn run_oracle(
    world: &World,
    env: &mut EssEnv,
    days: &[usize],
    penalty_per_pu: f64,
    task: Task,
) -> Result<(Vec<DayResult>, (f64, f64)), RunError> {
    let disp = dispatcher_with(&world.net, &world.fleet, penalty_per_pu, 0.0)
        .map_err(|e| setup_err("oracle", e))?;
    let (mut rows, mut cone, mut v_gap) = (Vec::new(), 0.0f64, 0.0f64);
    for &d in days {
        let plan = oracle_plan(&disp, &world.series, &world.fleet, d, task)
            .map_err(|e| setup_err("oracle", e))?;
        cone = cone.max(plan.cone_gap_pu);
        let buses = env.battery_buses().to_vec();
        let row = play_day_observed(env, &mut PlanPolicy::new(&plan), d, |t, ac| {
            for (w, &b) in buses.iter().enumerate() {
                v_gap = v_gap.max((ac.vm_pu[b] - plan.vm_pu[t][w]).abs());
            }
        })
        .map_err(|e| setup_err("oracle", e))?;
        rows.push(row);
    }
    Ok((rows, (cone, v_gap)))
}

fn setup_err(run: &str, e: impl std::fmt::Display) -> RunError {
    RunError::Setup {
        run: run.into(),
        message: e.to_string(),
    }
}

/// The base a learning stage is trained on.
#[derive(Clone)]
enum LearnBase {
    /// The centre of the box (SAC alone).
    Center(ConstantBase),
    /// The MPC (RDRL).
    Mpc(Box<Mpc>),
    /// A trained RDRL stage (BRDRL).
    Stage(Box<Residual<Mpc, GaussianActor>>),
}

#[derive(Debug, thiserror::Error)]
enum LearnBaseError {
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(transparent)]
    Stage(#[from] rdrl::residual::StageError),
    #[error(transparent)]
    Dim(#[from] rdrl::BaseDimError),
}

impl BasePolicy for LearnBase {
    type Error = LearnBaseError;
    fn action_dim(&self) -> usize {
        match self {
            LearnBase::Center(b) => b.action_dim(),
            LearnBase::Mpc(b) => b.action_dim(),
            LearnBase::Stage(b) => b.action_dim(),
        }
    }
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
        match self {
            LearnBase::Center(b) => Ok(b.base_action(input, out)?),
            LearnBase::Mpc(b) => Ok(b.base_action(input, out)?),
            LearnBase::Stage(b) => Ok(b.base_action(input, out)?),
        }
    }
}

/// The trained stage of the RDRL run a BRDRL run builds on (finished, checked by its
/// manifest).
fn first_stage(
    cfg: &RunConfig,
    world: &World,
    ctx: &RunContext<'_>,
    mpc: Mpc,
) -> Result<Residual<Mpc, GaussianActor>, RunError> {
    let first = cfg
        .first_stage()
        .ok_or_else(|| setup_err(&cfg.name(), "no first stage"))?;
    let key = resolve(&first, world).run_key;
    let dir = ctx.out_dir.join(first.name());
    let missing = || RunError::Missing {
        run: cfg.name(),
        needs: first.name(),
    };
    let code = code_identity();
    let expect = Expect {
        run_key: &key,
        code: &code,
        allow_other_code: true,
        required: &[REQUIRED[0], REQUIRED[1], REQUIRED[2], STAGE_FILE],
        legacy_checkpoint: "checkpoint.safetensors",
    };
    match store::inspect(&dir, &expect)? {
        Found::Finished { missing: m, .. } if m.is_empty() => {}
        _ => return Err(missing()),
    }
    Residual::load(mpc, dir.join(STAGE_FILE)).map_err(|e| setup_err(&cfg.name(), e))
}

/// What a learning run produced.
struct Learned {
    rows: Vec<DayResult>,
    earlier_wall_s: f64,
    steps_per_s: f64,
}

/// The rows a learning run carries in its checkpoints.
#[derive(Default, Serialize, Deserialize)]
struct LearnRows {
    train: Vec<TrainDay>,
    curve: Vec<CurvePoint>,
    wall_s: f64,
}

const WALL_META: &str = "run.wall_s";

#[allow(clippy::too_many_arguments)]
fn learn(
    cfg: &RunConfig,
    resolved: &Resolved,
    world: &World,
    ctx: &RunContext<'_>,
    dir: &Path,
    mut base: LearnBase,
    partial: Option<store::Partial>,
    days: &[usize],
) -> Result<Learned, RunError> {
    let name = cfg.name();
    let fail = |message: String| RunError::Failed {
        run: name.clone(),
        message,
    };
    let raw = cfg.raw();
    let learning: &Learning = raw
        .learning
        .as_ref()
        .ok_or_else(|| fail("no learning table".into()))?;
    let space = world.fleet.action_space();
    // The networks see the base action on the box's scale (the default view), and the
    // residual spans the step's bounds: from any base, λ = 1 reaches both ends.
    let map = match raw.lambda {
        None => ResidualMap::full(space.clone()),
        Some(l) => ResidualMap::new(space.clone(), l).map_err(|e| fail(e.to_string()))?,
    }
    .with_fit(BoundsFit::Span);
    let mut env = world
        .env(raw.task, world.series.train.clone(), DayOrder::Random)
        .map_err(fail)?;
    let mut eval_env = world
        .env(raw.task, days.to_vec(), DayOrder::InOrder)
        .map_err(fail)?;
    let validation = world.validation_days();
    let sac_cfg = SacConfig {
        actor_hidden: vec![learning.hidden; 2],
        critic_hidden: vec![learning.hidden; 2],
        gamma: 0.99,
        seed: raw.seed,
        init_alpha: learning.init_alpha,
        guards: Guards {
            reward_scale: learning.reward_scale,
            ..Guards::standard()
        },
        ..SacConfig::default()
    };
    let mut sac = Sac::new(
        sac_cfg,
        env.observation_dim(),
        space.dim(),
        env.reward_spec().clone(),
    )
    .map_err(|e| fail(e.to_string()))?;
    let total = learning.days * SLOTS as u64;
    let train_cfg = TrainConfig {
        total_steps: total,
        learning_starts: learning.learning_starts_days * SLOTS as u64,
        buffer_capacity: total.min(1_000_000) as usize,
        updates_per_step: learning.updates_per_step,
        seed: raw.seed,
        ..TrainConfig::default()
    };
    let mut rows = LearnRows::default();
    let mut eval_base = base.clone();
    let mut trainer = Trainer::new(&mut env, &mut base, &mut sac, &map, &train_cfg)
        .map_err(|e| fail(e.to_string()))?;
    if let Some(p) = partial {
        let ckpt = Checkpoint::from_bytes(&p.state).map_err(|e| fail(e.to_string()))?;
        trainer
            .load_state(&ckpt)
            .map_err(|e| fail(format!("resuming: {e}")))?;
        rows = serde_json::from_slice(&p.rows).map_err(|e| fail(format!("resuming: {e}")))?;
        (ctx.notice)(&format!(
            "{name}: resumed after {} training days",
            rows.train.len()
        ));
    }
    let started = Instant::now();
    let steps_before = trainer.steps_done();
    let mut last_ckpt = Instant::now();
    let evaluate = |trainer: &Trainer<'_, EssEnv, LearnBase, Sac>,
                    eval_env: &mut EssEnv,
                    eval_base: &LearnBase,
                    on: &[usize]|
     -> Result<Vec<DayResult>, RolloutError> {
        let mut policy = trainer
            .learner()
            .policy(eval_base.clone(), map.clone())
            .map_err(|e| RolloutError::Policy(Box::new(e)))?;
        play_days(eval_env, &mut policy, on)
    };
    let mut day_stats = DayStats::default();
    while !trainer.is_finished() {
        let rec = trainer.step().map_err(|e| fail(e.to_string()))?;
        if let Some(u) = &rec.update {
            day_stats.add(u, learning.updates_per_step as u64);
        }
        let Some(ep) = rec.episode_end else { continue };
        let day = rows.train.len() as u64 + 1;
        rows.train
            .push(day_stats.take(day, ep.returns[0], ep.returns[1]));
        if day.is_multiple_of(learning.eval_every_days) && day < learning.days {
            let r = evaluate(&trainer, &mut eval_env, &eval_base, &validation)
                .map_err(|e| fail(e.to_string()))?;
            rows.curve.push(curve_point(day, "validation", &r));
        }
        let rate = (trainer.steps_done() - steps_before) as f64
            / started.elapsed().as_secs_f64().max(1e-9);
        (ctx.progress)(&name, day, learning.days, rate);
        if !trainer.is_finished() && last_ckpt.elapsed().as_secs_f64() >= ctx.checkpoint_every_s {
            let mut ckpt = Checkpoint::default();
            trainer
                .save_state(&mut ckpt)
                .map_err(|e| fail(e.to_string()))?;
            let wall = rows.wall_s + started.elapsed().as_secs_f64();
            ckpt.set_meta(WALL_META, &wall)
                .map_err(|e| fail(e.to_string()))?;
            let state = ckpt.to_bytes().map_err(|e| fail(e.to_string()))?;
            let saved = LearnRows {
                train: rows.train.clone(),
                curve: rows.curve.clone(),
                wall_s: wall,
            };
            let bytes = serde_json::to_vec(&saved).map_err(|e| fail(e.to_string()))?;
            store::write_partial(
                dir,
                &resolved.run_key,
                &code_identity(),
                trainer.steps_done(),
                &state,
                &bytes,
            )?;
            last_ckpt = Instant::now();
        }
    }
    let steps_per_s =
        (trainer.steps_done() - steps_before) as f64 / started.elapsed().as_secs_f64().max(1e-9);
    let final_rows =
        evaluate(&trainer, &mut eval_env, &eval_base, days).map_err(|e| fail(e.to_string()))?;
    let set = match raw.eval {
        EvalSet::Test => "test",
        EvalSet::Validation => "validation",
    };
    rows.curve
        .push(curve_point(learning.days, set, &final_rows));
    let stage = trainer
        .learner()
        .policy(eval_base.clone(), map.clone())
        .map_err(|e| fail(e.to_string()))?;
    drop(trainer);
    let _ = &mut eval_base;
    stage
        .save(dir.join(STAGE_FILE))
        .map_err(|e| fail(e.to_string()))?;
    write_csv(&dir.join("train.csv"), &rows.train)?;
    write_csv(&dir.join("curve.csv"), &rows.curve)?;
    plot_curve(dir, &name, &rows).map_err(|e| fail(e.to_string()))?;
    Ok(Learned {
        rows: final_rows,
        earlier_wall_s: rows.wall_s,
        steps_per_s,
    })
}

fn curve_point(days_trained: u64, set: &str, rows: &[DayResult]) -> CurvePoint {
    let n = rows.len().max(1) as f64;
    CurvePoint {
        days_trained,
        days: set.into(),
        mean_return: rows.iter().map(|r| r.day_return).sum::<f64>() / n,
        mean_saving_eur: rows.iter().map(|r| r.saving_eur).sum::<f64>() / n,
        violation_steps: rows.iter().map(|r| r.violation_steps).sum(),
    }
}

/// `curve.svg`: the training days' returns (mean of 20) and the evaluation points.
fn plot_curve(dir: &Path, name: &str, rows: &LearnRows) -> Result<(), runs::plot::PlotError> {
    let k = 20usize;
    let smooth: Vec<(f64, f64)> = rows
        .train
        .chunks(k)
        .map(|c| {
            let n = c.len() as f64;
            (
                c.last().map_or(0.0, |d| d.day as f64),
                c.iter()
                    .map(|d| d.saving_eur + d.voltage_penalty)
                    .sum::<f64>()
                    / n,
            )
        })
        .collect();
    let eval: Vec<(f64, f64)> = rows
        .curve
        .iter()
        .map(|p| (p.days_trained as f64, p.mean_return))
        .collect();
    let title = format!("{name}: day return");
    line_chart(
        &dir.join("curve.svg"),
        &Chart {
            title: &title,
            x_label: "training days",
            y_label: "return per day (€ + penalty)",
            series: &[
                Line {
                    name: "training days (mean of 20, stochastic)".into(),
                    points: smooth,
                    color: Some(0),
                },
                Line {
                    name: "evaluation days (deterministic)".into(),
                    points: eval,
                    color: Some(1),
                },
            ],
        },
    )
}
