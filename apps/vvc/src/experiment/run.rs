//! One run, start to finish: `runs/<name>/{config.toml, steps.csv, days.csv,
//! summary.json, *.svg}` (and `stage.safetensors` for a trained stage).
//!
//! `summary.json` is written last and marks the run finished: a finished run with the
//! same configuration is not redone; an unfinished directory is cleared and the run
//! restarts from the beginning (runs are deterministic, so the result is the same).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use indicatif::ProgressBar;
use rdrl::metrics::{MetricsError, MetricsSink, StepRecord};
use rdrl::residual::{Residual, ResidualMap};
use rdrl::sac::{GaussianActor, Sac};
use rdrl::trainer::{train, TrainError};
use rdrl::{BasePolicy, ConstantBase, Environment, Learner};
use serde::{Deserialize, Serialize};

use super::config::{Method, RunConfig};
use super::io::{write_atomic, write_csv, write_json, IoError};
use super::plot::{line_chart, Chart, Series};
use crate::case::load_case;
use crate::device::{paper_default_devices, DeviceSet};
use crate::environment::{ActionTable, ModelBase, VvcEnv};
use crate::network::Network;
use crate::opf::{ModelBasedPolicy, PolicyModel};
use crate::profile::{Profile, ScenarioConfig, STEPS_PER_DAY};

/// Days averaged for the final-performance figures (the paper's "final 50 episodes").
pub const FINAL_DAYS: usize = 50;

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
    /// The run directory holds a finished run with another configuration.
    #[error("{dir} holds a finished run with a different configuration; remove it or choose another output directory")]
    Conflict {
        /// The directory.
        dir: String,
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

/// One step of a run: training and test reward components, learner statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// Step, from 1.
    pub step: u64,
    /// Day, from 0 (relative to the run's first day).
    pub day: usize,
    /// Loss of the training (exploring) action, kW.
    pub train_loss_kw: f64,
    /// Voltage violation of the training action, Σ p.u.
    pub train_violation: f64,
    /// `r_p + c_v r_v` of the training action.
    pub train_reward: f64,
    /// Loss of the deterministic test action on the same state, kW.
    pub test_loss_kw: f64,
    /// Voltage violation of the test action.
    pub test_violation: f64,
    /// `r_p + c_v r_v` of the test action.
    pub test_reward: f64,
    /// Mean critic loss of the loss critic over this step's updates.
    pub critic_loss_p: Option<f64>,
    /// Mean critic loss of the violation critic.
    pub critic_loss_v: Option<f64>,
    /// Entropy temperature after this step's updates.
    pub alpha: Option<f64>,
    /// Mean policy entropy estimate over this step's updates.
    pub entropy: Option<f64>,
}

/// One day of a run: sums of rewards over its 96 steps, means of losses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DayRow {
    /// Day, from 0.
    pub day: usize,
    /// Σ training reward over the day.
    pub train_reward: f64,
    /// Σ test reward over the day.
    pub test_reward: f64,
    /// Mean test loss, kW.
    pub test_loss_kw: f64,
    /// Σ test voltage violation over the day, p.u.
    pub test_violation: f64,
    /// Mean loss-critic loss (empty before learning starts).
    pub critic_loss_p: Option<f64>,
    /// Mean violation-critic loss.
    pub critic_loss_v: Option<f64>,
}

/// What a finished run reports (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Run name.
    pub name: String,
    /// Case name.
    pub case: String,
    /// The method.
    pub method: Method,
    /// Seed.
    pub seed: u64,
    /// Days played.
    pub days: usize,
    /// Environment steps.
    pub steps: u64,
    /// Wall time, seconds (of this run alone, excluding any first stage it needed).
    pub wall_s: f64,
    /// Environment steps per second (model-based methods: the rate at which their action
    /// table was computed, one OPF solve and one AC evaluation per step).
    pub steps_per_s: f64,
    /// Steps per second before learning starts (environment, base policy, tests).
    pub steps_per_s_before_learning: Option<f64>,
    /// Steps per second once learning has started (with `updates_per_step` updates each).
    pub steps_per_s_learning: Option<f64>,
    /// Test reward of day 0 (Σ over its steps).
    pub first_day_test_reward: f64,
    /// Mean daily test reward over the final days.
    pub final_test_reward: f64,
    /// Mean test loss over the final days, kW.
    pub final_test_loss_kw: f64,
    /// Mean daily test violation over the final days.
    pub final_test_violation: f64,
    /// Mean loss-critic loss over the final days (learning methods).
    pub final_critic_loss_p: Option<f64>,
    /// Mean violation-critic loss over the final days.
    pub final_critic_loss_v: Option<f64>,
    /// How many final days those means cover.
    pub final_days: usize,
}

/// Where results go and how progress is shown.
pub struct RunContext<'a> {
    /// The output directory (`runs/`); each run writes `<out>/<name>/`, caches go to
    /// `<out>/cache/`.
    pub out_dir: &'a Path,
    /// Advanced by one per environment step.
    pub progress: &'a ProgressBar,
}

/// The loaded pieces every method needs.
struct Setup {
    net: Network,
    devices: DeviceSet,
    profile: Arc<Profile>,
    scenario: ScenarioConfig,
}

/// Runs `cfg` (or returns its stored summary if it already finished).
pub fn run(cfg: &RunConfig, ctx: &RunContext<'_>) -> Result<RunSummary, RunError> {
    let name = cfg.name();
    cfg.validate().map_err(|message| RunError::Config {
        run: name.clone(),
        message,
    })?;
    let dir = ctx.out_dir.join(&name);
    if let Some(done) = finished(&dir, cfg)? {
        ctx.progress.inc(cfg.env.days as u64 * STEPS_PER_DAY as u64);
        return Ok(done);
    }
    // A first stage is a run of its own, resumable and reusable by other boosts.
    if let Some(first) = cfg.first_stage() {
        run(&first, ctx)?;
    }
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|source| IoError {
            action: "cannot clear unfinished run",
            path: dir.clone(),
            source,
        })?;
    }
    let config_text = toml::to_string_pretty(cfg).map_err(|e| RunError::Config {
        run: name.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&dir.join("config.toml"), config_text.as_bytes())?;

    let setup = load_setup(cfg).map_err(|message| RunError::Setup {
        run: name.clone(),
        message,
    })?;
    let started = Instant::now();
    let (rows, rates) = match cfg.method {
        Method::Mbo | Method::Ambo => model_based_rows(cfg, &setup, ctx)?,
        _ => learning_rows(cfg, &setup, ctx, &dir)?,
    };
    let wall_s = started.elapsed().as_secs_f64();
    let days = day_rows(&rows);
    write_csv(&dir.join("steps.csv"), &rows)?;
    write_csv(&dir.join("days.csv"), &days)?;
    plot_run(&dir, &name, &days)?;
    let mut summary = summarise(cfg, &setup.net.name, &rows, &days, wall_s);
    (
        summary.steps_per_s_before_learning,
        summary.steps_per_s_learning,
    ) = rates;
    write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// The stored summary of a finished run with this configuration, if any.
fn finished(dir: &Path, cfg: &RunConfig) -> Result<Option<RunSummary>, RunError> {
    let (summary, config) = (dir.join("summary.json"), dir.join("config.toml"));
    let Ok(text) = std::fs::read_to_string(&summary) else {
        return Ok(None);
    };
    let stored: Option<RunConfig> = std::fs::read_to_string(&config)
        .ok()
        .and_then(|t| toml::from_str(&t).ok());
    match (serde_json::from_str::<RunSummary>(&text), stored) {
        (Ok(s), Some(c)) if &c == cfg => Ok(Some(s)),
        (Ok(_), Some(_)) => Err(RunError::Conflict {
            dir: dir.display().to_string(),
        }),
        _ => Ok(None),
    }
}

fn load_setup(cfg: &RunConfig) -> Result<Setup, String> {
    let case = load_case(&cfg.case).map_err(|e| e.to_string())?;
    let net = Network::from_case(&case).map_err(|e| e.to_string())?;
    let specs = match &cfg.devices {
        Some(d) => d.clone(),
        None => paper_default_devices(&net.name).ok_or_else(|| {
            format!(
                "case `{}` has no default devices; give `devices` in the configuration",
                net.name
            )
        })?,
    };
    let devices = DeviceSet::for_network(&net, &specs).map_err(|e| e.to_string())?;
    let profile = match &cfg.profile {
        Some(p) => Profile::from_path(Path::new(p)),
        None => Profile::embedded(),
    }
    .map_err(|e| e.to_string())?;
    let scenario = cfg
        .env
        .scenario
        .unwrap_or_else(|| ScenarioConfig::paper(&net.name));
    Ok(Setup {
        net,
        devices,
        profile: Arc::new(profile),
        scenario,
    })
}

/// The cached action table of a model-based policy over the run's days (computed once
/// per case, model, seed, days and settings; shared by every method of a sweep).
fn action_table(
    cfg: &RunConfig,
    setup: &Setup,
    model: Method,
    ctx: &RunContext<'_>,
) -> Result<Arc<ActionTable>, RunError> {
    let first = cfg.env.first_day * STEPS_PER_DAY;
    let n = cfg.env.days * STEPS_PER_DAY;
    let fingerprint = serde_json::json!({
        "case": setup.net.name, "devices": setup.devices.devices(), "opf": cfg.opf,
        "scenario": setup.scenario, "profile": cfg.profile, "model": model,
    })
    .to_string();
    let path: PathBuf = ctx.out_dir.join("cache").join(format!(
        "{}-{}-s{}-t{first}-{n}-{:016x}.json",
        setup.net.name,
        model.label(),
        cfg.seed,
        fnv1a(fingerprint.as_bytes())
    ));
    if let Some(t) = ActionTable::load(&path) {
        return Ok(Arc::new(t));
    }
    let setup_err = |e: crate::opf::OpfError| RunError::Setup {
        run: cfg.name(),
        message: e.to_string(),
    };
    let mut policy = match model {
        Method::Mbo => {
            ModelBasedPolicy::new(&setup.net, &setup.devices, PolicyModel::Accurate, &cfg.opf)
        }
        _ => ModelBasedPolicy::ambo(&setup.net, &setup.devices, &cfg.opf),
    }
    .map_err(setup_err)?;
    let table = ActionTable::compute(
        &mut policy,
        &setup.profile,
        &setup.scenario,
        cfg.seed,
        first,
        n,
        |_| {},
    )
    .map_err(setup_err)?;
    table.save(&path)?;
    Ok(Arc::new(table))
}

/// 64-bit FNV-1a, to name cache files after their settings.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The steps of a model-based method, read from its action table, and the table's own
/// rate (OPF solve plus AC evaluation per step), which a cached table does not show in
/// the run's wall time.
fn model_based_rows(
    cfg: &RunConfig,
    setup: &Setup,
    ctx: &RunContext<'_>,
) -> Result<(Vec<StepRow>, Rates), RunError> {
    let table = action_table(cfg, setup, cfg.method, ctx)?;
    ctx.progress.inc(table.rows.len() as u64);
    let c_v = cfg.opf.c_v;
    let rate = (table.compute_s > 0.0).then(|| table.rows.len() as f64 / table.compute_s);
    let rows = table
        .rows
        .iter()
        .enumerate()
        .map(|(k, r)| {
            let reward = -r.loss_kw / 1e3 - c_v * r.violation;
            StepRow {
                step: k as u64 + 1,
                day: k / STEPS_PER_DAY,
                train_loss_kw: r.loss_kw,
                train_violation: r.violation,
                train_reward: reward,
                test_loss_kw: r.loss_kw,
                test_violation: r.violation,
                test_reward: reward,
                critic_loss_p: None,
                critic_loss_v: None,
                alpha: None,
                entropy: None,
            }
        })
        .collect();
    Ok((rows, (rate, None)))
}

/// Collects the trainer's per-step records as [`StepRow`]s, times the steps before and
/// after learning starts, and advances the progress bar.
struct Recorder<'a> {
    rows: Vec<StepRow>,
    progress: &'a ProgressBar,
    started: Instant,
    /// Time and step count when the first update was recorded.
    learning_from: Option<(Instant, usize)>,
}

impl Recorder<'_> {
    /// `(steps/s before learning, steps/s while learning)`.
    fn rates(&self) -> (Option<f64>, Option<f64>) {
        let now = Instant::now();
        let rate = |n: usize, from: Instant, to: Instant| {
            let s = to.duration_since(from).as_secs_f64();
            (n > 0 && s > 0.0).then(|| n as f64 / s)
        };
        match self.learning_from {
            Some((t, k)) => (rate(k, self.started, t), rate(self.rows.len() - k, t, now)),
            None => (rate(self.rows.len(), self.started, now), None),
        }
    }
}

impl MetricsSink for Recorder<'_> {
    fn record(&mut self, rec: &StepRecord) -> Result<(), MetricsError> {
        let test = rec
            .test_reward
            .clone()
            .unwrap_or_else(|| rec.train_reward.clone());
        let (cl, stats) = match &rec.update {
            Some(u) => (u.critic_loss.clone(), Some(u)),
            None => (Vec::new(), None),
        };
        self.rows.push(StepRow {
            step: rec.step,
            day: (rec.step as usize - 1) / STEPS_PER_DAY,
            train_loss_kw: -rec.train_reward[0] * 1e3,
            train_violation: -rec.train_reward[1],
            train_reward: rec.train_total,
            test_loss_kw: -test[0] * 1e3,
            test_violation: -test[1],
            test_reward: rec.test_total.unwrap_or(rec.train_total),
            critic_loss_p: cl.first().copied(),
            critic_loss_v: cl.get(1).copied(),
            alpha: stats.map(|u| u.alpha),
            entropy: stats.map(|u| u.entropy),
        });
        if rec.update.is_some() && self.learning_from.is_none() {
            self.learning_from = Some((Instant::now(), self.rows.len() - 1));
        }
        self.progress.inc(1);
        Ok(())
    }
}

/// Steps per second before and during learning.
type Rates = (Option<f64>, Option<f64>);

fn learning_rows(
    cfg: &RunConfig,
    setup: &Setup,
    ctx: &RunContext<'_>,
    dir: &Path,
) -> Result<(Vec<StepRow>, Rates), RunError> {
    let name = cfg.name();
    let setup_err = |message: String| RunError::Setup {
        run: name.clone(),
        message,
    };
    let mut env = VvcEnv::new(
        &setup.net,
        &setup.devices,
        &cfg.opf,
        Arc::clone(&setup.profile),
        &cfg.env,
        cfg.seed,
    )
    .map_err(|e| setup_err(e.to_string()))?;
    let space = env.action_space().clone();
    let mut train_cfg = cfg.train.clone();
    train_cfg.total_steps = (cfg.env.days * STEPS_PER_DAY) as u64;
    train_cfg.seed = cfg.seed;
    let mut sac_cfg = cfg.sac.clone();
    sac_cfg.seed = cfg.seed;
    let mut recorder = Recorder {
        rows: Vec::with_capacity(train_cfg.total_steps as usize),
        progress: ctx.progress,
        started: Instant::now(),
        learning_from: None,
    };
    let ambo_base = |env: &VvcEnv| -> Result<ModelBase, RunError> {
        let table = action_table(cfg, setup, Method::Ambo, ctx)?;
        let policy = ModelBasedPolicy::ambo(&setup.net, &setup.devices, &cfg.opf)
            .map_err(|e| setup_err(e.to_string()))?;
        Ok(ModelBase::new(policy, env.feed(), Some(table)))
    };
    let lambda =
        |l: f64| ResidualMap::new(space.clone(), l as f32).map_err(|e| setup_err(e.to_string()));
    match cfg.method {
        Method::Drl => {
            let mut base = ConstantBase::center(&space);
            train_stage(
                &mut env,
                &mut base,
                lambda(1.0)?,
                &sac_cfg,
                &train_cfg,
                &mut recorder,
                &name,
            )?;
        }
        Method::Rdrl { lambda: l } => {
            let mut base = ambo_base(&env)?;
            let map = lambda(l)?;
            let actor = train_stage(
                &mut env,
                &mut base,
                map.clone(),
                &sac_cfg,
                &train_cfg,
                &mut recorder,
                &name,
            )?;
            let stage = Residual::new(base, actor, map).map_err(|e| setup_err(e.to_string()))?;
            stage
                .save(dir.join("stage.safetensors"))
                .map_err(|e| setup_err(e.to_string()))?;
        }
        Method::Brdrl { lambda2, .. } => {
            let first = cfg.first_stage().expect("a boost has a first stage");
            let path = ctx.out_dir.join(first.name()).join("stage.safetensors");
            let mut base: Residual<ModelBase, GaussianActor> =
                Residual::load(ambo_base(&env)?, &path)
                    .map_err(|e| setup_err(format!("{}: {e}", path.display())))?;
            train_stage(
                &mut env,
                &mut base,
                lambda(lambda2)?,
                &sac_cfg,
                &train_cfg,
                &mut recorder,
                &name,
            )?;
        }
        Method::Mbo | Method::Ambo => unreachable!("model-based methods do not train"),
    }
    let rates = recorder.rates();
    Ok((recorder.rows, rates))
}

/// Trains one residual stage with a fresh two-critic SAC and returns its actor.
fn train_stage<B: BasePolicy>(
    env: &mut VvcEnv,
    base: &mut B,
    map: ResidualMap,
    sac: &rdrl::sac::SacConfig,
    train_cfg: &rdrl::trainer::TrainConfig,
    recorder: &mut Recorder<'_>,
    name: &str,
) -> Result<GaussianActor, RunError> {
    let train_err = |source: TrainError| RunError::Train {
        run: name.to_string(),
        source,
    };
    let spec = env.reward_spec().clone();
    let mut learner = Sac::new(
        sac.clone(),
        env.observation_dim(),
        env.action_space().dim(),
        spec,
    )
    .map_err(|e| RunError::Setup {
        run: name.to_string(),
        message: format!("cannot build the learner: {e}"),
    })?;
    train(env, base, &mut learner, &map, train_cfg, recorder).map_err(train_err)?;
    Ok(learner.actor().clone())
}

/// Mean of the values that are present; `None` if none is.
fn mean_of_some(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = values
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Per-day sums and means of the step rows.
pub fn day_rows(rows: &[StepRow]) -> Vec<DayRow> {
    rows.chunk_by(|a, b| a.day == b.day)
        .map(|day| {
            let n = day.len() as f64;
            DayRow {
                day: day[0].day,
                train_reward: day.iter().map(|r| r.train_reward).sum(),
                test_reward: day.iter().map(|r| r.test_reward).sum(),
                test_loss_kw: day.iter().map(|r| r.test_loss_kw).sum::<f64>() / n,
                test_violation: day.iter().map(|r| r.test_violation).sum(),
                critic_loss_p: mean_of_some(day.iter().map(|r| r.critic_loss_p)),
                critic_loss_v: mean_of_some(day.iter().map(|r| r.critic_loss_v)),
            }
        })
        .collect()
}

fn summarise(
    cfg: &RunConfig,
    case: &str,
    rows: &[StepRow],
    days: &[DayRow],
    wall_s: f64,
) -> RunSummary {
    let k = FINAL_DAYS.min(days.len());
    let tail = &days[days.len() - k..];
    let mean = |f: fn(&DayRow) -> f64| tail.iter().map(f).sum::<f64>() / k as f64;
    RunSummary {
        name: cfg.name(),
        case: case.to_string(),
        method: cfg.method,
        seed: cfg.seed,
        days: days.len(),
        steps: rows.len() as u64,
        wall_s,
        steps_per_s: rows.len() as f64 / wall_s.max(1e-9),
        steps_per_s_before_learning: None,
        steps_per_s_learning: None,
        first_day_test_reward: days.first().map_or(0.0, |d| d.test_reward),
        final_test_reward: mean(|d| d.test_reward),
        final_test_loss_kw: mean(|d| d.test_loss_kw),
        final_test_violation: mean(|d| d.test_violation),
        final_critic_loss_p: mean_of_some(tail.iter().map(|d| d.critic_loss_p)),
        final_critic_loss_v: mean_of_some(tail.iter().map(|d| d.critic_loss_v)),
        final_days: k,
    }
}

/// The run's own learning curves.
fn plot_run(dir: &Path, name: &str, days: &[DayRow]) -> Result<(), RunError> {
    let series = |label: &str, f: fn(&DayRow) -> f64| Series {
        name: label.to_string(),
        points: days.iter().map(|d| (d.day as f64, f(d))).collect(),
        color: None,
    };
    let charts = [
        (
            "reward.svg",
            "reward per day",
            vec![
                series("test", |d| d.test_reward),
                series("train", |d| d.train_reward),
            ],
        ),
        (
            "loss.svg",
            "mean active loss (kW)",
            vec![series("test", |d| d.test_loss_kw)],
        ),
        (
            "violation.svg",
            "voltage violation per day (p.u.)",
            vec![series("test", |d| d.test_violation)],
        ),
    ];
    for (file, y, s) in charts {
        let title = format!("{name}: {y}");
        line_chart(
            &dir.join(file),
            &Chart {
                title: &title,
                x_label: "day",
                y_label: y,
                series: &s,
            },
        )
        .map_err(|e| RunError::Setup {
            run: name.to_string(),
            message: e.to_string(),
        })?;
    }
    Ok(())
}
