//! The training loop of one residual stage, generic over environment, base policy and
//! learner.
//!
//! Per step `t = 1..T`: `a_b = π_b(s)` (once), `u ~ π_θ(·|s, a_b)`,
//! `a = clip(a_b + δ ⊙ u)`; optionally the deterministic test action is evaluated on the
//! same state without advancing the environment; the environment steps; the buffer
//! stores `(s, a_b, u, r, s', a_b', terminated)`; when `t > learning_starts`,
//! `updates_per_step` batches are sampled and the learner updates; one
//! [`StepRecord`] goes to the metrics sink.

use crate::buffer::{Batch, BufferError, ReplayBuffer, Transition};
use crate::critic::CriticSet;
use crate::env::{Environment, EpisodeStatus};
use crate::learner::{LearnError, Learner, UpdateStats};
use crate::metrics::{MetricsError, MetricsSink, StepRecord};
use crate::nn::NnError;
use crate::policy::BasePolicy;
use crate::residual::{ResidualActor, ResidualError, ResidualMap};
use crate::sac::ConfigError;
use crate::SeededRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Training-loop settings. Defaults follow the RDRL authors' code.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Environment steps `T`. Default `10_000`.
    pub total_steps: u64,
    /// Learning starts once `t > learning_starts` (`t_1`). Default `960`.
    pub learning_starts: u64,
    /// Gradient updates per environment step. Default `4`.
    pub updates_per_step: usize,
    /// Mini-batch size. Default `128`.
    pub batch_size: usize,
    /// Replay capacity (uniform replay, oldest overwritten). Default `30_000`.
    pub buffer_capacity: usize,
    /// Test the deterministic action on the training state every this many steps
    /// (`0` = never; needs [`Environment::evaluate`]). Default `1` (every step, as the paper).
    pub test_every: u64,
    /// Seed of the first reset, exploration noise and batch sampling. Default `0`.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            total_steps: 10_000,
            learning_starts: 960,
            updates_per_step: 4,
            batch_size: 128,
            buffer_capacity: 30_000,
            test_every: 1,
            seed: 0,
        }
    }
}

impl TrainConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.batch_size == 0 {
            return Err(ConfigError::new("batch_size", "must be > 0"));
        }
        if self.buffer_capacity == 0 {
            return Err(ConfigError::new("buffer_capacity", "must be > 0"));
        }
        Ok(())
    }
}

/// Errors of [`train`]; every runtime error carries the step it happened at.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Environment, policy, actor and learner disagree on a dimension.
    #[error("dimension mismatch: {what} is {got}, expected {expected}")]
    Dimension {
        /// What.
        what: &'static str,
        /// Expected.
        expected: usize,
        /// Got.
        got: usize,
    },
    /// The environment failed.
    #[error("step {step}: environment: {source}")]
    Env {
        /// Step.
        step: u64,
        /// Cause.
        source: BoxError,
    },
    /// The base policy failed.
    #[error("step {step}: base policy: {source}")]
    Base {
        /// Step.
        step: u64,
        /// Cause.
        source: BoxError,
    },
    /// The actor failed while acting.
    #[error("step {step}: actor: {source}")]
    Actor {
        /// Step.
        step: u64,
        /// Cause.
        source: NnError,
    },
    /// The residual map rejected an action.
    #[error("step {step}: residual map: {source}")]
    Residual {
        /// Step.
        step: u64,
        /// Cause.
        source: ResidualError,
    },
    /// A NaN or infinity in an observation, base action or reward.
    #[error("step {step}: non-finite {what}")]
    NonFinite {
        /// Step.
        step: u64,
        /// Which value.
        what: &'static str,
    },
    /// The learner failed (e.g. a non-finite loss); its weights were not updated with it.
    #[error("step {step}: learner: {source}")]
    Learner {
        /// Step.
        step: u64,
        /// Cause.
        source: LearnError,
    },
    /// The replay buffer failed.
    #[error("step {step}: replay buffer: {source}")]
    Buffer {
        /// Step.
        step: u64,
        /// Cause.
        source: BufferError,
    },
    /// The metrics sink failed.
    #[error("step {step}: metrics: {source}")]
    Metrics {
        /// Step.
        step: u64,
        /// Cause.
        source: MetricsError,
    },
}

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
    obs: &[f32],
    out: &mut [f32],
    step: u64,
) -> Result<(), TrainError> {
    base.base_action(obs, out).map_err(|e| TrainError::Base {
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
        ..Default::default()
    };
    for s in v {
        for (o, c) in out.critic_loss.iter_mut().zip(&s.critic_loss) {
            *o += c / n;
        }
        out.actor_loss += s.actor_loss / n;
        out.entropy += s.entropy / n;
    }
    out.alpha = v.last().map_or(0.0, |s| s.alpha);
    Some(out)
}

/// Trains one residual stage `a_e = clip(π_b(s) + δ ⊙ u)` with `learner` on `env`.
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
    cfg.validate()?;
    let n = env.observation_dim();
    let m = env.action_space().dim();
    let spec = env.reward_spec().clone();
    let k = spec.len();
    for (what, expected, got) in [
        ("residual map dimension", m, map.space().dim()),
        ("base action dimension", m, base.action_dim()),
        ("actor action dimension", m, learner.actor().action_dim()),
        ("actor input dimension", n + m, learner.actor().input_dim()),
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
    let keep_next = learner.bootstraps();
    let mut buffer = ReplayBuffer::new(cfg.buffer_capacity, n, m, k, keep_next)
        .map_err(|source| TrainError::Buffer { step: 0, source })?;
    let mut rng = SeededRng::seed_from_u64(cfg.seed);
    let mut batch = Batch::default();
    let env_err = |step: u64| {
        move |e: E::Error| TrainError::Env {
            step,
            source: Box::new(e),
        }
    };

    let mut obs = env.reset(Some(cfg.seed)).map_err(env_err(0))?;
    check_obs(&obs, n, 0)?;
    let mut a_base = vec![0.0f32; m];
    call_base(base, &obs, &mut a_base, 0)?;
    let mut next_base = vec![0.0f32; m];
    let (mut u, mut u_test) = (vec![0.0f32; m], vec![0.0f32; m]);
    let (mut a_train, mut a_test) = (vec![0.0f32; m], vec![0.0f32; m]);
    let mut input = Vec::with_capacity(n + m);
    let mut reward32 = vec![0.0f32; k];
    let mut episode = 0u64;
    let mut updates = 0u64;
    let mut last_update = None;
    let mut step_stats = Vec::with_capacity(cfg.updates_per_step);

    for step in 1..=cfg.total_steps {
        input.clear();
        input.extend_from_slice(&obs);
        input.extend_from_slice(&a_base);
        let actor = learner.actor();
        actor
            .sample(&input, &mut rng, &mut u)
            .map_err(|source| TrainError::Actor { step, source })?;
        map.apply(&a_base, &u, &mut a_train)
            .map_err(|source| TrainError::Residual { step, source })?;

        let mut test_reward = None;
        if cfg.test_every > 0 && step % cfg.test_every == 0 {
            actor
                .mode(&input, &mut u_test)
                .map_err(|source| TrainError::Actor { step, source })?;
            map.apply(&a_base, &u_test, &mut a_test)
                .map_err(|source| TrainError::Residual { step, source })?;
            test_reward = env.evaluate(&a_test).map_err(env_err(step))?;
            if let Some(r) = &test_reward {
                if r.len() != k {
                    return Err(TrainError::Dimension {
                        what: "test reward components",
                        expected: k,
                        got: r.len(),
                    });
                }
                if !r.iter().all(|x| x.is_finite()) {
                    return Err(TrainError::NonFinite {
                        step,
                        what: "test reward",
                    });
                }
            }
        }

        let st = env.step(&a_train).map_err(env_err(step))?;
        check_obs(&st.obs, n, step)?;
        if st.reward.len() != k {
            return Err(TrainError::Dimension {
                what: "reward components",
                expected: k,
                got: st.reward.len(),
            });
        }
        if !st.reward.iter().all(|x| x.is_finite()) {
            return Err(TrainError::NonFinite {
                step,
                what: "reward",
            });
        }
        for (d, r) in reward32.iter_mut().zip(&st.reward) {
            *d = *r as f32;
        }
        match st.status {
            EpisodeStatus::Running => call_base(base, &st.obs, &mut next_base, step)?,
            EpisodeStatus::Truncated if keep_next => {
                call_base(base, &st.obs, &mut next_base, step)?
            }
            _ => next_base.copy_from_slice(&a_base),
        }
        buffer
            .push(Transition {
                obs: &obs,
                base: &a_base,
                u: &u,
                reward: &reward32,
                next_obs: &st.obs,
                next_base: &next_base,
                terminated: st.status == EpisodeStatus::Terminated,
            })
            .map_err(|source| TrainError::Buffer { step, source })?;

        let train_total = spec.weighted(&st.reward).unwrap_or(f64::NAN);
        let rec_episode = episode;
        if st.status.is_done() {
            episode += 1;
            obs = env.reset(None).map_err(env_err(step))?;
            check_obs(&obs, n, step)?;
            call_base(base, &obs, &mut a_base, step)?;
        } else {
            obs = st.obs;
            std::mem::swap(&mut a_base, &mut next_base);
        }

        step_stats.clear();
        if step > cfg.learning_starts {
            for _ in 0..cfg.updates_per_step {
                buffer
                    .sample_into(cfg.batch_size, &mut rng, &mut batch)
                    .map_err(|source| TrainError::Buffer { step, source })?;
                let s = learner
                    .update(&batch)
                    .map_err(|source| TrainError::Learner { step, source })?;
                updates += 1;
                step_stats.push(s);
            }
        }
        let update = mean_stats(&step_stats);
        if update.is_some() {
            last_update.clone_from(&update);
        }
        let test_total = test_reward
            .as_ref()
            .map(|r| spec.weighted(r).unwrap_or(f64::NAN));
        metrics
            .record(&StepRecord {
                step,
                episode: rec_episode,
                train_reward: st.reward,
                train_total,
                test_reward,
                test_total,
                update,
            })
            .map_err(|source| TrainError::Metrics { step, source })?;
    }
    metrics.flush().map_err(|source| TrainError::Metrics {
        step: cfg.total_steps,
        source,
    })?;
    Ok(TrainSummary {
        steps: cfg.total_steps,
        episodes: episode,
        updates,
        last_update,
    })
}
