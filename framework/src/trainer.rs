//! The training loop of one residual stage, generic over environment, base policy and
//! learner.
//!
//! Per step `t = 1..T`: `a_b = π_b(s)` (once), `u ~ π_θ(·|s, a_b)`,
//! `a = clip(a_b + δ ⊙ u)`; optionally the deterministic test action is evaluated on the
//! same state without advancing the environment; the environment steps; the buffer
//! stores `(s, v(a_b), u, r, s', v(a_b'), terminated)` (`v` the map's
//! [`BaseView`](crate::residual::BaseView): what the networks see of the base action;
//! `u` reads `(s, v(a_b))` too); when `t > learning_starts`,
//! `updates_per_step` batches are sampled and the learner updates; one
//! [`StepRecord`] goes to the metrics sink.

use crate::buffer::{Batch, BufferError, ReplayBuffer, Transition};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::config::ConfigError;
use crate::critic::CriticSet;
use crate::env::{Environment, EpisodeStatus};
use crate::learner::{LearnError, Learner, Observed, UpdateStats};
use crate::metrics::{EpisodeRecord, MetricsError, MetricsSink, StepRecord};
use crate::nn::NnError;
use crate::policy::{BaseInput, BasePolicy};
use crate::residual::{ResidualActor, ResidualError, ResidualMap};
use crate::rng::SeededRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;

mod config;
mod error;

pub use config::TrainConfig;
pub use error::{BoxError, TrainError};

/// What a finished run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// Environment steps.
    pub steps: u64,
    /// Completed episodes.
    pub episodes: u64,
    /// Learner updates.
    pub updates: u64,
    /// Statistics of the last update.
    pub last_update: Option<UpdateStats>,
}

fn check_obs(obs: &[f32], n: usize, step: u64) -> Result<(), TrainError> {
    if obs.len() != n {
        return Err(TrainError::Dimension {
            what: "observation length",
            expected: n,
            got: obs.len(),
        });
    }
    if !obs.iter().all(|x| x.is_finite()) {
        return Err(TrainError::NonFinite {
            step,
            what: "observation",
        });
    }
    Ok(())
}

fn call_base<B: BasePolicy>(
    base: &mut B,
    input: &BaseInput<'_>,
    out: &mut [f32],
    step: u64,
) -> Result<(), TrainError> {
    base.base_action(input, out).map_err(|e| TrainError::Base {
        step,
        source: Box::new(e),
    })?;
    if !out.iter().all(|x| x.is_finite()) {
        return Err(TrainError::NonFinite {
            step,
            what: "base action",
        });
    }
    Ok(())
}

fn mean_stats(v: &[UpdateStats]) -> Option<UpdateStats> {
    let first = v.first()?;
    let n = v.len() as f64;
    let mut out = UpdateStats {
        critic_loss: vec![0.0; first.critic_loss.len()],
        entropy: first.entropy.map(|_| 0.0),
        q_mean: vec![0.0; first.q_mean.len()],
        q_abs_max: vec![0.0; first.q_abs_max.len()],
        critic_grad_norm: first.critic_grad_norm.map(|_| 0.0),
        actor_grad_norm: first.actor_grad_norm.map(|_| 0.0),
        ..Default::default()
    };
    let add_mean = |o: &mut Option<f64>, x: Option<f64>| {
        if let (Some(o), Some(x)) = (o.as_mut(), x) {
            *o += x / n;
        }
    };
    for s in v {
        for (o, c) in out.critic_loss.iter_mut().zip(&s.critic_loss) {
            *o += c / n;
        }
        out.actor_loss += s.actor_loss / n;
        add_mean(&mut out.entropy, s.entropy);
        for (o, q) in out.q_mean.iter_mut().zip(&s.q_mean) {
            *o += q / n;
        }
        for (o, q) in out.q_abs_max.iter_mut().zip(&s.q_abs_max) {
            *o = o.max(*q);
        }
        add_mean(&mut out.critic_grad_norm, s.critic_grad_norm);
        add_mean(&mut out.actor_grad_norm, s.actor_grad_norm);
    }
    out.alpha = v.last().and_then(|s| s.alpha);
    out.reward_scale = v.last().and_then(|s| s.reward_scale);
    Some(out)
}

/// The training loop of one residual stage as a value: it owns the replay buffer, the
/// generator and the current state, borrows the environment, base policy and learner,
/// and advances one environment step at a time, so a caller can interleave its own work
/// (metrics, evaluation, checkpoints) and continue training without losing the buffer.
///
/// [`Trainer::save_state`] and [`Trainer::load_state`] capture everything the loop's
/// future depends on (environment, learner, buffer, generator, counters): a trainer
/// restored from a checkpoint taken after step `t` produces exactly the steps `t + 1..`
/// of an uninterrupted run. The base policy must be a function of its input (it is not
/// checkpointed).
pub struct Trainer<'a, E, B, L> {
    env: &'a mut E,
    base: &'a mut B,
    learner: &'a mut L,
    map: &'a ResidualMap,
    cfg: TrainConfig,
    spec: crate::env::RewardSpec,
    buffer: ReplayBuffer,
    rng: SeededRng,
    batch: Batch,
    obs: Vec<f32>,
    a_base: Vec<f32>,
    next_base: Vec<f32>,
    u: Vec<f32>,
    u_test: Vec<f32>,
    a_train: Vec<f32>,
    a_test: Vec<f32>,
    input: Vec<f32>,
    /// `v(a_b)` and `v(a_b')`, the networks' view of the two base actions.
    base_view: Vec<f32>,
    next_view: Vec<f32>,
    reward32: Vec<f32>,
    step: u64,
    episode: u64,
    updates: u64,
    last_update: Option<UpdateStats>,
    step_stats: Vec<UpdateStats>,
    episode_return: Vec<f64>,
    episode_len: u64,
    allow_myopic: bool,
}

impl<'a, E, B, L> Trainer<'a, E, B, L>
where
    E: Environment,
    B: BasePolicy,
    L: Learner,
{
    /// Checks that environment, base, map and learner agree, allocates the buffer, resets
    /// the environment with `cfg.seed` and computes the first base action.
    pub fn new(
        env: &'a mut E,
        base: &'a mut B,
        learner: &'a mut L,
        map: &'a ResidualMap,
        cfg: &TrainConfig,
    ) -> Result<Self, TrainError> {
        cfg.validate()?;
        let n = env.observation_dim();
        let m = env.action_space().dim();
        let spec = env.reward_spec().clone();
        let k = spec.len();
        let learner_obs = learner.actor().input_dim().saturating_sub(m);
        if learner_obs != n {
            return Err(TrainError::ObservationLength {
                env: n,
                learner: learner_obs,
            });
        }
        for (what, expected, got) in [
            ("residual map dimension", m, map.space().dim()),
            ("base action dimension", m, base.action_dim()),
            ("actor action dimension", m, learner.actor().action_dim()),
            (
                "critic reward components",
                k,
                learner.critics().reward_spec().len(),
            ),
        ] {
            if expected != got {
                return Err(TrainError::Dimension {
                    what,
                    expected,
                    got,
                });
            }
        }
        if map.space() != env.action_space() {
            return Err(TrainError::MapSpace);
        }
        let keep_next = learner.bootstraps();
        let buffer = ReplayBuffer::new(cfg.buffer_capacity, n, m, k, keep_next)
            .map_err(|source| TrainError::Buffer { step: 0, source })?;
        let obs = env.reset(Some(cfg.seed)).map_err(env_err::<E>(0))?;
        check_obs(&obs, n, 0)?;
        check_bounds(&*env, 0)?;
        let mut a_base = vec![0.0f32; m];
        call_base(base, &BaseInput::from_env(&*env, &obs), &mut a_base, 0)?;
        learner.observe(Observed {
            obs: &obs,
            reward: None,
            episode_done: false,
        });
        Ok(Self {
            env,
            base,
            learner,
            map,
            spec,
            buffer,
            rng: SeededRng::seed_from_u64(cfg.seed),
            batch: Batch::default(),
            obs,
            a_base,
            next_base: vec![0.0; m],
            u: vec![0.0; m],
            u_test: vec![0.0; m],
            a_train: vec![0.0; m],
            a_test: vec![0.0; m],
            input: Vec::with_capacity(n + m),
            base_view: Vec::with_capacity(m),
            next_view: Vec::with_capacity(m),
            reward32: vec![0.0; k],
            step: 0,
            episode: 0,
            updates: 0,
            last_update: None,
            step_stats: Vec::with_capacity(cfg.updates_per_step),
            episode_return: vec![0.0; k],
            episode_len: 0,
            allow_myopic: false,
            cfg: cfg.clone(),
        })
    }

    /// Accepts a learner that does not bootstrap (`γ = 0`) on an environment whose steps
    /// return `Running` or `Truncated`: every critic then regresses the immediate reward
    /// and the policy ignores what its action does to later steps, on purpose (the
    /// paper's VVC setting, where an action does not change the next scenario). Without
    /// this call such a step is refused with [`TrainError::Myopic`].
    pub fn allow_myopic(mut self) -> Self {
        self.allow_myopic = true;
        self
    }

    /// Sets the total number of environment steps, to continue training past the first
    /// `cfg.total_steps` with the same buffer, generator and learner.
    pub fn set_total_steps(&mut self, total_steps: u64) {
        self.cfg.total_steps = total_steps;
    }

    /// The environment being trained on.
    pub fn env(&self) -> &E {
        self.env
    }

    /// Environment steps done so far.
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    /// Whether `cfg.total_steps` steps have been done.
    pub fn is_finished(&self) -> bool {
        self.step >= self.cfg.total_steps
    }

    /// The learner being trained.
    pub fn learner(&self) -> &L {
        self.learner
    }

    /// What the loop has done so far.
    pub fn summary(&self) -> TrainSummary {
        TrainSummary {
            steps: self.step,
            episodes: self.episode,
            updates: self.updates,
            last_update: self.last_update.clone(),
        }
    }

    /// One environment step `t = steps_done() + 1`: act, test, step, store, update.
    ///
    /// An error from the environment, base, actor, map, buffer or learner (and
    /// [`TrainError::Myopic`] / [`TrainError::Bounds`], found after the environment
    /// stepped) leaves the loop out of step with its environment: rebuild the trainer (or
    /// restore a checkpoint). Only callback and metrics errors of
    /// [`run_with`](Self::run_with) leave it usable.
    pub fn step(&mut self) -> Result<StepRecord, TrainError> {
        let step = self.step + 1;
        let (n, k) = (self.obs.len(), self.spec.len());
        self.base_view.clear();
        self.map.view_base_into(&self.a_base, &mut self.base_view);
        self.input.clear();
        self.input.extend_from_slice(&self.obs);
        self.input.extend_from_slice(&self.base_view);
        let bounds = self.env.action_bounds();
        let actor = self.learner.actor();
        actor
            .sample(&self.input, &mut self.rng, &mut self.u)
            .map_err(|source| TrainError::Actor { step, source })?;
        self.map
            .apply_within(bounds, &self.a_base, &self.u, &mut self.a_train)
            .map_err(|source| TrainError::Residual { step, source })?;

        let mut test_reward = None;
        if self.cfg.test_every > 0 && step.is_multiple_of(self.cfg.test_every) {
            actor
                .mode(&self.input, &mut self.u_test)
                .map_err(|source| TrainError::Actor { step, source })?;
            self.map
                .apply_within(bounds, &self.a_base, &self.u_test, &mut self.a_test)
                .map_err(|source| TrainError::Residual { step, source })?;
            test_reward = self
                .env
                .evaluate(&self.a_test)
                .map_err(env_err::<E>(step))?;
            if let Some(r) = &test_reward {
                check_reward(r, k, step, "test reward")?;
            }
        }

        let st = self.env.step(&self.a_train).map_err(env_err::<E>(step))?;
        check_obs(&st.obs, n, step)?;
        check_reward(&st.reward, k, step, "reward")?;
        if st.status != EpisodeStatus::Terminated
            && !self.allow_myopic
            && !self.learner.bootstraps()
        {
            return Err(TrainError::Myopic { step });
        }
        check_bounds(&*self.env, step)?;
        for (d, r) in self.reward32.iter_mut().zip(&st.reward) {
            *d = *r as f32;
        }
        let keep_next = self.buffer.keeps_next();
        let bootstrap_base = match st.status {
            EpisodeStatus::Running => true,
            EpisodeStatus::Truncated => keep_next,
            EpisodeStatus::Terminated => false,
        };
        if bootstrap_base {
            let input = BaseInput::from_env(&*self.env, &st.obs);
            call_base(self.base, &input, &mut self.next_base, step)?;
        } else {
            self.next_base.copy_from_slice(&self.a_base);
        }
        self.next_view.clear();
        self.map
            .view_base_into(&self.next_base, &mut self.next_view);
        self.buffer
            .push(Transition {
                obs: &self.obs,
                base: &self.base_view,
                u: &self.u,
                reward: &self.reward32,
                next_obs: &st.obs,
                next_base: &self.next_view,
                terminated: st.status == EpisodeStatus::Terminated,
            })
            .map_err(|source| TrainError::Buffer { step, source })?;

        let train_total = self.spec.weighted(&st.reward).unwrap_or(f64::NAN);
        for (acc, r) in self.episode_return.iter_mut().zip(&st.reward) {
            *acc += r;
        }
        self.episode_len += 1;
        let rec_episode = self.episode;
        let mut episode_end = None;
        if st.status.is_done() {
            episode_end = Some(EpisodeRecord {
                episode: self.episode,
                end_step: step,
                length: self.episode_len,
                total: self.spec.weighted(&self.episode_return).unwrap_or(f64::NAN),
                returns: std::mem::replace(&mut self.episode_return, vec![0.0; k]),
                terminated: st.status == EpisodeStatus::Terminated,
            });
            self.episode_len = 0;
            self.episode += 1;
            self.obs = self.env.reset(None).map_err(env_err::<E>(step))?;
            check_obs(&self.obs, n, step)?;
            check_bounds(&*self.env, step)?;
            let input = BaseInput::from_env(&*self.env, &self.obs);
            call_base(self.base, &input, &mut self.a_base, step)?;
        } else {
            self.obs = st.obs;
            std::mem::swap(&mut self.a_base, &mut self.next_base);
        }
        self.learner.observe(Observed {
            obs: &self.obs,
            reward: Some(&st.reward),
            episode_done: st.status.is_done(),
        });

        self.step_stats.clear();
        if step > self.cfg.learning_starts {
            for _ in 0..self.cfg.updates_per_step {
                self.buffer
                    .sample_into(self.cfg.batch_size, &mut self.rng, &mut self.batch)
                    .map_err(|source| TrainError::Buffer { step, source })?;
                let s = self
                    .learner
                    .update(&self.batch)
                    .map_err(|source| TrainError::Learner { step, source })?;
                self.updates += 1;
                self.step_stats.push(s);
            }
        }
        let update = mean_stats(&self.step_stats);
        if update.is_some() {
            self.last_update.clone_from(&update);
        }
        let test_total = test_reward
            .as_ref()
            .map(|r| self.spec.weighted(r).unwrap_or(f64::NAN));
        self.step = step;
        Ok(StepRecord {
            step,
            episode: rec_episode,
            train_reward: st.reward,
            train_total,
            test_reward,
            test_total,
            update,
            episode_end,
        })
    }

    /// Runs the remaining steps up to `cfg.total_steps`, recording each in `metrics`.
    pub fn run<M: MetricsSink>(&mut self, metrics: &mut M) -> Result<TrainSummary, TrainError> {
        self.run_with(metrics, |_, _| Ok(ControlFlow::Continue(())))
    }

    /// Runs the remaining steps up to `cfg.total_steps`, recording each step (and each
    /// finished episode) in `metrics`, then calling `callback(trainer, record)`, which may
    /// evaluate, log or checkpoint through the trainer and stops training early by
    /// returning `ControlFlow::Break(())`. "Every `N` steps" is `rec.step % N == 0`, "each
    /// episode" is `rec.episode_end.is_some()`. A callback error ends the run with
    /// [`TrainError::Callback`] after the sink is flushed; the trainer stays usable (call
    /// `run_with` again to go on).
    ///
    /// ```
    /// use std::ops::ControlFlow;
    /// use rdrl::toy::QuadraticBandit;
    /// use rdrl::{ConstantBase, NullMetrics, ResidualMap, Sac, SacConfig, TrainConfig, Trainer};
    /// let mut env = QuadraticBandit::standard();
    /// let cfg = SacConfig { actor_hidden: vec![16], critic_hidden: vec![16], ..SacConfig::rdrl_paper() };
    /// let mut sac = Sac::for_env(&env, cfg)?;
    /// let space = rdrl::Environment::action_space(&env).clone();
    /// let mut base = ConstantBase::center(&space);
    /// let map = ResidualMap::full(space);
    /// let train = TrainConfig { total_steps: 1_000, learning_starts: 50, batch_size: 32, ..TrainConfig::default() };
    /// let mut trainer = Trainer::new(&mut env, &mut base, &mut sac, &map, &train)?;
    /// let mut seen = 0;
    /// trainer.run_with(&mut NullMetrics, |t, rec| {
    ///     seen += 1;
    ///     Ok(if rec.step == 100 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) })
    /// })?;
    /// assert_eq!((seen, trainer.steps_done()), (100, 100));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn run_with<M, C>(
        &mut self,
        metrics: &mut M,
        mut callback: C,
    ) -> Result<TrainSummary, TrainError>
    where
        M: MetricsSink,
        C: FnMut(&Self, &StepRecord) -> Result<ControlFlow<()>, BoxError>,
    {
        while !self.is_finished() {
            match self.step_recorded(metrics, &mut callback) {
                Ok(ControlFlow::Continue(())) => {}
                Ok(ControlFlow::Break(())) => break,
                Err(e) => {
                    // Keep what the sink has buffered; the step's error is the one to report.
                    let _ = metrics.flush();
                    return Err(e);
                }
            }
        }
        metrics.flush().map_err(|source| TrainError::Metrics {
            step: self.step,
            source,
        })?;
        Ok(self.summary())
    }

    /// One step, recorded in `metrics` and shown to `callback`.
    fn step_recorded<M, C>(
        &mut self,
        metrics: &mut M,
        callback: &mut C,
    ) -> Result<ControlFlow<()>, TrainError>
    where
        M: MetricsSink,
        C: FnMut(&Self, &StepRecord) -> Result<ControlFlow<()>, BoxError>,
    {
        let rec = self.step()?;
        let step = rec.step;
        let metrics_err = |source| TrainError::Metrics { step, source };
        metrics.record(&rec).map_err(metrics_err)?;
        if let Some(ep) = &rec.episode_end {
            metrics.record_episode(ep).map_err(metrics_err)?;
        }
        callback(self, &rec).map_err(|source| TrainError::Callback { step, source })
    }

    /// Writes the loop's whole state: counters, generator, current observation and base
    /// action, the buffer, the environment's and the learner's state (under `trainer.*`,
    /// `buffer.*`, `env.*`, `learner.*`).
    pub fn save_state(&self, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        ckpt.set_meta("trainer.config", &self.cfg)?;
        ckpt.set_meta("trainer.counters", &(self.step, self.episode, self.updates))?;
        ckpt.set_meta("trainer.rng", &self.rng)?;
        ckpt.set_meta("trainer.last_update", &self.last_update)?;
        ckpt.set_meta(
            "trainer.episode_so_far",
            &(self.episode_len, &self.episode_return),
        )?;
        ckpt.push("trainer.obs", vec![self.obs.len()], self.obs.clone());
        ckpt.push("trainer.base", vec![self.a_base.len()], self.a_base.clone());
        self.buffer.save_state("buffer", ckpt)?;
        self.env.save_state("env", ckpt)?;
        self.learner.save_state("learner", ckpt)
    }

    /// Restores a state written by [`Self::save_state`] by a trainer with the same
    /// configuration and sizes.
    ///
    /// Everything is checked before anything of the loop itself changes; the learner
    /// and the environment are restored last, each refusing a mismatch unchanged, and a
    /// learner already restored is put back as it was when the environment then refuses:
    /// on error nothing has changed.
    pub fn load_state(&mut self, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        let mut cfg: TrainConfig = ckpt.meta("trainer.config")?;
        // A run may be continued past the steps it was started for.
        cfg.total_steps = self.cfg.total_steps;
        if cfg != self.cfg {
            return Err(CheckpointError::Invalid {
                name: "trainer.config".into(),
                reason: "the checkpoint was written with another training configuration".into(),
            });
        }
        let (step, episode, updates): (u64, u64, u64) = ckpt.meta("trainer.counters")?;
        let rng: SeededRng = ckpt.meta("trainer.rng")?;
        let last_update: Option<UpdateStats> = ckpt.meta("trainer.last_update")?;
        // Checkpoints written before episode records existed lack the running episode's
        // sums: the loop resumes exactly, only that episode's record counts from here.
        let (episode_len, episode_return): (u64, Vec<f64>) =
            match ckpt.meta("trainer.episode_so_far") {
                Err(CheckpointError::Missing(_)) => (0, vec![0.0; self.episode_return.len()]),
                other => other?,
            };
        if episode_return.len() != self.episode_return.len() {
            return Err(CheckpointError::Invalid {
                name: "trainer.episode_so_far".into(),
                reason: format!(
                    "{} reward components, the environment has {}",
                    episode_return.len(),
                    self.episode_return.len()
                ),
            });
        }
        let obs = ckpt.tensor("trainer.obs", self.obs.len())?.data.clone();
        let a_base = ckpt.tensor("trainer.base", self.a_base.len())?.data.clone();
        let mut buffer = self.buffer.clone();
        buffer.load_state("buffer", ckpt)?;
        let mut before = Checkpoint::default();
        self.learner.save_state("learner", &mut before)?;
        self.learner.load_state("learner", ckpt)?;
        if let Err(e) = self.env.load_state("env", ckpt) {
            self.learner.load_state("learner", &before)?;
            return Err(e);
        }
        (self.step, self.episode, self.updates) = (step, episode, updates);
        self.rng = rng;
        self.last_update = last_update;
        (self.episode_len, self.episode_return) = (episode_len, episode_return);
        self.obs = obs;
        self.a_base = a_base;
        self.buffer = buffer;
        Ok(())
    }
}

fn check_bounds<E: Environment + ?Sized>(env: &E, step: u64) -> Result<(), TrainError> {
    if env.action_bounds().is_within(env.action_space()) {
        Ok(())
    } else {
        Err(TrainError::Bounds { step })
    }
}

fn env_err<E: Environment>(step: u64) -> impl FnOnce(E::Error) -> TrainError {
    move |e| TrainError::Env {
        step,
        source: Box::new(e),
    }
}

/// Checks a reward vector's length and finiteness.
fn check_reward(r: &[f64], k: usize, step: u64, what: &'static str) -> Result<(), TrainError> {
    if r.len() != k {
        return Err(TrainError::Dimension {
            what: if what == "reward" {
                "reward components"
            } else {
                "test reward components"
            },
            expected: k,
            got: r.len(),
        });
    }
    if !r.iter().all(|x| x.is_finite()) {
        return Err(TrainError::NonFinite { step, what });
    }
    Ok(())
}

/// Trains one residual stage `a_e = clip(π_b(s) + δ ⊙ u)` with `learner` on `env` for
/// `cfg.total_steps` steps (a [`Trainer`] run to the end).
///
/// The stage's actor afterwards is `learner.actor()`; compose it with
/// [`Residual::new`](crate::Residual::new) to act or to boost.
pub fn train<E, B, L, M>(
    env: &mut E,
    base: &mut B,
    learner: &mut L,
    map: &ResidualMap,
    cfg: &TrainConfig,
    metrics: &mut M,
) -> Result<TrainSummary, TrainError>
where
    E: Environment,
    B: BasePolicy,
    L: Learner,
    M: MetricsSink,
{
    Trainer::new(env, base, learner, map, cfg)?.run(metrics)
}
