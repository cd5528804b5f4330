//! # rdrl — residual deep reinforcement learning
//!
//! A generic framework for learning a *residual* policy on top of a deterministic base
//! policy, free of any application (power-system) code.
//!
//! ## Which trait do I implement?
//!
//! | you have | implement / use |
//! |---|---|
//! | a task (simulator, one-step or episodic) | [`Environment`]: `observation_dim`, `action_space`, `reward_spec`, `reset`, `step`; optionally `evaluate` (test reward on the same state), `context` (what a base may know beyond the observation), `action_bounds` (per-state bounds), `save_state`/`load_state` (exact resume) |
//! | a controller, optimiser or rule to improve on | [`BasePolicy`] (`base_action(&BaseInput, out)`), or [`FnBase`] for a closure of the observation, [`ConstantBase`] for none (plain DRL), [`WithFallback`] to survive its failures |
//! | nothing else: you want to train | [`Sac::for_env`] + [`Trainer`] (or [`train`]); the defaults are standard SAC |
//! | a trained stage to deploy, evaluate or boost | [`Learner::policy`] / [`Learner::plain_policy`] (deterministic), [`Residual::into_stochastic`], [`evaluate_policy`] |
//! | your own learning algorithm | [`Learner`] (its actor a [`ResidualActor`], its critics a [`CriticSet`]) |
//! | your own logging | [`MetricsSink`] (`record` per step, `record_episode` per episode), or a callback in [`Trainer::run_with`] |
//!
//! ```
//! use rdrl::toy::Pendulum;
//! use rdrl::{evaluate_policy, ConstantBase, Environment, EvalConfig, Learner, NullMetrics};
//! use rdrl::{ResidualMap, Sac, SacConfig, TrainConfig, Trainer};
//!
//! let mut env = Pendulum::new();
//! let space = env.action_space().clone();
//! let mut sac = Sac::for_env(&env, SacConfig { actor_hidden: vec![32], critic_hidden: vec![32], ..SacConfig::default() })?;
//! let (mut base, map) = (ConstantBase::center(&space), ResidualMap::full(space.clone()));
//! let cfg = TrainConfig { total_steps: 400, learning_starts: 200, ..TrainConfig::default() };
//! Trainer::new(&mut env, &mut base, &mut sac, &map, &cfg)?.run(&mut NullMetrics)?;
//! let report = evaluate_policy(&mut Pendulum::new(), &mut sac.plain_policy(&space)?, &EvalConfig::new(2, 200, 0))?;
//! assert_eq!(report.lengths, vec![200, 200]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## The residual stage
//!
//! Given an [`Environment`] with action box `A = [lo, hi] ⊂ ℝ^m` and a [`BasePolicy`]
//! `π_b`, a stage with scale `λ ∈ (0, 1]` executes
//!
//! ```text
//! a_b = π_b(s),   u ~ π_θ(· | s, a_b) ∈ (−1, 1)^m,
//! a_e = clip(a_b + δ ⊙ u, lo, hi),   δ = λ (hi − lo) / 2.
//! ```
//!
//! The replay buffer stores `(s, a_b, u, r_1..r_K, s', a_b', terminated)` — `u`, never the
//! clipped action: clipping is part of the environment. With `π_b(s) = (lo + hi)/2` and
//! `λ = 1` the stage is plain DRL over the whole box ([`ConstantBase::center`]).
//!
//! ## Boosting
//!
//! A trained stage in deterministic mode, `a_e = clip(a_b + δ ⊙ tanh(μ_θ(s, a_b)))`, is
//! itself a [`BasePolicy`] ([`Residual`]); stage `k` learns on the executed action of
//! stage `k − 1`, to any depth.
//!
//! ## Critics and SAC
//!
//! Rewards have `K` named components with weights, `r = Σ_k w_k r_k` ([`RewardSpec`]).
//! The [`sac`] learner keeps one critic per component (optionally twins with the minimum,
//! as in clipped double-Q) and maximises `Σ_k w_k min_j Q_{k,j}(s, a_b, u) − α log π(u|s,a_b)`.
//! With `γ = 0` critics regress the immediate reward components (no target networks);
//! with `γ > 0` targets bootstrap through Polyak-averaged target networks.
//!
//! Networks are runtime-shaped MLP ensembles with a hand-written training pass, checked
//! against the same ensembles on dfdx 0.13's tape ([`nn`]); the training loop is
//! [`train`]; toy environments with known optima are in [`toy`].

pub mod agent;
pub mod buffer;
pub mod callbacks;
pub mod checkpoint;
pub mod config;
pub mod critic;
pub mod env;
pub mod eval;
pub mod learner;
pub mod metrics;
pub mod nn;
pub mod normalize;
pub mod policy;
pub mod residual;
pub mod rng;
pub mod sac;
pub mod space;
pub mod toy;
pub mod trainer;

pub use agent::{load_plain_policy, PlainPolicy, SacAgent};
pub use buffer::{Batch, BufferError, ReplayBuffer, Transition};
pub use callbacks::{
    AlarmAction, AlarmConfig, Divergence, DivergenceAlarm, EvalCallback, EvalPoint,
};
pub use checkpoint::{Checkpoint, CheckpointError};
pub use critic::CriticSet;
pub use env::{Environment, EpisodeStatus, RewardComponent, RewardSpec, RewardSpecError, Step};
pub use eval::{evaluate_policy, EvalConfig, EvalError, EvalReport, Starts};
pub use learner::{LearnError, Learner, Observed, UpdateStats};
pub use metrics::{
    CsvMetrics, EpisodeRecord, JsonlMetrics, MemoryMetrics, MetricsError, MetricsSink, NullMetrics,
    ProgressLog, StepRecord,
};
pub use nn::NnError;
pub use policy::{
    BaseDimError, BaseInput, BasePolicy, ConstantBase, ContextError, FnBase, WithFallback,
};
pub use residual::{
    BaseView, BoundsFit, PersistActor, Residual, ResidualActor, ResidualError, ResidualMap,
    StageError, Stochastic,
};
pub use rng::SeededRng;
pub use sac::{ConfigError, CriticLoss, GaussianActor, Guards, Sac, SacConfig, SacCritics};
pub use space::{BoxSpace, SpaceError};

pub use trainer::{train, BoxError, TrainConfig, TrainError, TrainSummary, Trainer};
