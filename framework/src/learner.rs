//! The learning half: an actor and a critic set updated from sampled batches.

use crate::buffer::Batch;
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::critic::CriticSet;
use crate::nn::NnError;
use crate::policy::{BasePolicy, ConstantBase};
use crate::residual::{Residual, ResidualActor, ResidualError, ResidualMap};
use crate::sac::ConfigError;
use crate::space::BoxSpace;

/// Errors of a learner update.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LearnError {
    /// A loss, gradient or target was NaN or infinite; no weights were changed.
    #[error("non-finite {0}; update refused, weights unchanged")]
    NonFinite(&'static str),
    /// The batch does not match the learner's dimensions.
    #[error("batch does not match the learner: {0}")]
    Batch(String),
    /// The learner's configuration is invalid.
    #[error(transparent)]
    Config(ConfigError),
    /// A network error.
    #[error(transparent)]
    Nn(#[from] NnError),
}

/// Diagnostics of one update: what every actor-critic learner has (critic and actor
/// losses) and what only some have (a temperature, a policy entropy).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpdateStats {
    /// Critic loss per reward component (mean over twins), `(1/B) Σ (Q − y)²`.
    pub critic_loss: Vec<f64>,
    /// Actor loss `(1/B) Σ [α log π − Σ_k w_k min_j Q_{k,j}]`.
    pub actor_loss: f64,
    /// Temperature `α` after the update (entropy-regularised learners such as SAC;
    /// `None` for a learner without one).
    pub alpha: Option<f64>,
    /// Entropy estimate `−(1/B) Σ log π(u|x)` (`None` for a deterministic actor).
    pub entropy: Option<f64>,
}

/// Something that learns a [`ResidualActor`] and a [`CriticSet`] from batches.
pub trait Learner {
    /// The actor type (acts during training and becomes the stage's actor).
    type Actor: ResidualActor;
    /// The critic set type.
    type Critics: CriticSet;

    /// The current actor.
    fn actor(&self) -> &Self::Actor;

    /// The current critics.
    fn critics(&self) -> &Self::Critics;

    /// The trained stage as a deterministic policy on `base`:
    /// `a_e = clip(π_b + δ ⊙ tanh(μ_θ(s, a_b)))` with the actor as it is now (a copy, so
    /// training can go on). [`Residual::into_stochastic`] gives the stochastic one.
    fn policy<B: BasePolicy>(
        &self,
        base: B,
        map: ResidualMap,
    ) -> Result<Residual<B, Self::Actor>, ResidualError>
    where
        Self: Sized,
        Self::Actor: Clone,
    {
        Residual::new(base, self.actor().clone(), map)
    }

    /// The deterministic policy of plain DRL trained with [`ConstantBase::center`] and
    /// [`ResidualMap::full`] on `space`: `a = centre + half width ⊙ tanh(μ_θ(s, centre))`.
    fn plain_policy(
        &self,
        space: &BoxSpace,
    ) -> Result<Residual<ConstantBase, Self::Actor>, ResidualError>
    where
        Self: Sized,
        Self::Actor: Clone,
    {
        self.policy(
            ConstantBase::center(space),
            ResidualMap::full(space.clone()),
        )
    }

    /// Whether targets bootstrap (`γ > 0`), so batches need `(s', a_b')`.
    fn bootstraps(&self) -> bool;

    /// One gradient update from `batch`. On error no weights are changed.
    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnError>;

    /// Writes everything needed to continue training bit-identically under `prefix`:
    /// every network's weights (targets included), every optimiser's moments and step
    /// count, the temperature and its optimiser, and the learner's RNG state.
    ///
    /// The default refuses: a learner that cannot be checkpointed cannot be resumed.
    fn save_state(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        let _ = ckpt;
        Err(CheckpointError::Unsupported(format!(
            "{prefix}: this learner does not implement save_state"
        )))
    }

    /// Restores a state written by [`Self::save_state`] into a learner built with the same
    /// configuration and sizes. On error nothing is changed.
    fn load_state(&mut self, prefix: &str, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        let _ = ckpt;
        Err(CheckpointError::Unsupported(format!(
            "{prefix}: this learner does not implement load_state"
        )))
    }
}
