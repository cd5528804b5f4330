//! Why a training run stopped: the step it stopped at and the cause.

use super::*;

/// A boxed error from an environment, base policy or callback.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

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
    /// The learner was built for observations of another length than the environment's.
    #[error("the environment's observations have length {env}, the learner was built for length {learner}; build it from this environment (Sac::for_env(&env, cfg))")]
    ObservationLength {
        /// The environment's observation length.
        env: usize,
        /// The learner's.
        learner: usize,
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
    /// A learner that does not bootstrap (`γ = 0`) met a step that is not terminal.
    #[error("step {step}: the environment's episodes continue (the step returned Running or Truncated) but the learner does not bootstrap (gamma = 0), so it would ignore every later reward; set gamma > 0 (e.g. SacConfig::default()), or call Trainer::allow_myopic() if one-step targets are what you want")]
    Myopic {
        /// Step.
        step: u64,
    },
    /// The residual map is on another box than the environment's action space (its
    /// `δ = λ (hi − lo)/2` must be measured on that space).
    #[error("the residual map's box is not the environment's action space; build it from env.action_space()")]
    MapSpace,
    /// The environment's action bounds are not inside its action space.
    #[error("step {step}: the environment's action bounds are not inside its action space")]
    Bounds {
        /// Step.
        step: u64,
    },
    /// A training callback failed.
    #[error("step {step}: callback: {source}")]
    Callback {
        /// Step.
        step: u64,
        /// Cause.
        source: BoxError,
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
