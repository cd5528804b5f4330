//! SAC hyperparameters.

use serde::{Deserialize, Serialize};

/// An invalid configuration value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid config field `{field}`: {reason}")]
pub struct ConfigError {
    /// Field name.
    pub field: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl ConfigError {
    pub(crate) fn new(field: &'static str, reason: impl Into<String>) -> Self {
        Self {
            field,
            reason: reason.into(),
        }
    }
}

/// Most hidden layers a network may have.
pub const MAX_LAYERS: usize = 16;
/// Widest hidden layer a network may have.
pub const MAX_WIDTH: usize = 16_384;

/// SAC hyperparameters.
///
/// [`SacConfig::default`] is standard SAC as stable-baselines3 and CleanRL set it up
/// (γ 0.99, twin critics, 256×256 networks, Adam 3e-4, τ 0.005, automatic α);
/// [`SacConfig::rdrl_paper`] is the RDRL authors' one-step setting.
///
/// ```
/// use rdrl::SacConfig;
/// let standard = SacConfig::default();
/// assert_eq!((standard.gamma, standard.twins()), (0.99, 2));
/// let paper = SacConfig::rdrl_paper();
/// assert_eq!((paper.gamma, paper.twins(), paper.actor_hidden.clone()), (0.0, 1, vec![512, 512]));
/// let wrong = SacConfig { gamma: 1.0, ..SacConfig::default() };
/// assert_eq!(wrong.validate().unwrap_err().field, "gamma");
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Actor hidden widths. Default `[256, 256]` (paper `[512, 512]`).
    pub actor_hidden: Vec<usize>,
    /// Critic hidden widths (every critic). Default `[256, 256]` (paper `[512, 512]`).
    pub critic_hidden: Vec<usize>,
    /// Actor Adam learning rate. Default `3e-4` (paper `1e-4`).
    pub lr_actor: f64,
    /// Critic Adam learning rate. Default `3e-4`.
    pub lr_critic: f64,
    /// Temperature Adam learning rate (on `log α`). Default `3e-4`.
    pub lr_alpha: f64,
    /// Discount `γ ∈ [0, 1)`. Default `0.99`. The paper's `0` makes critics regress the
    /// immediate reward components (no target networks); with an environment whose
    /// episodes continue the trainer then asks for
    /// [`Trainer::allow_myopic`](crate::Trainer::allow_myopic).
    pub gamma: f64,
    /// Polyak factor `τ ∈ (0, 1]` of the target networks (`γ > 0` only). Default `0.005`.
    pub tau: f64,
    /// Twin critics per component with the minimum (clipped double-Q). `None` (default)
    /// means twins exactly when `γ > 0`.
    pub twin_critics: Option<bool>,
    /// Initial temperature `α_0 > 0`. Default `1.0` (as SB3 and CleanRL).
    pub init_alpha: f64,
    /// Tune `α` automatically toward the target entropy. Default `true`.
    pub autotune_alpha: bool,
    /// Target entropy `H̄`; `None` (default) means `−dim(A)`.
    pub target_entropy: Option<f64>,
    /// Lower bound of `log σ` (`log σ = lo + (hi − lo)(tanh(z) + 1)/2`). Default `−5`.
    pub log_std_min: f32,
    /// Upper bound of `log σ`. Default `2`.
    pub log_std_max: f32,
    /// Bound `ε` of the actor's output layer init `U(−ε, ε)`. Default `1e-3`.
    pub actor_last_layer_init: f32,
    /// Seed of the initial weights and the update noise. Default `0`.
    pub seed: u64,
    /// Threads of an update: `1` (default, so parallel runs scale over cores) or `2` (the
    /// critic step beside the actor step and the two Adam steps side by side, each matmul
    /// on one thread; inference matmuls split their output columns; more are capped at
    /// two). The same operations run in the same order either way, so the results are the
    /// same bits for one or two threads (tested).
    pub threads: usize,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            lr_actor: 3e-4,
            lr_critic: 3e-4,
            lr_alpha: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            twin_critics: None,
            init_alpha: 1.0,
            autotune_alpha: true,
            target_entropy: None,
            log_std_min: -5.0,
            log_std_max: 2.0,
            actor_last_layer_init: 1e-3,
            seed: 0,
            threads: 1,
        }
    }
}

impl SacConfig {
    /// The RDRL authors' settings: one-step critics (`γ = 0`, one critic per reward
    /// component, no targets), hidden `[512, 512]`, actor Adam `1e-4`, critics and `α`
    /// `3e-4`, `α_0 = 1` tuned toward `H̄ = −m`.
    pub fn rdrl_paper() -> Self {
        Self {
            actor_hidden: vec![512, 512],
            critic_hidden: vec![512, 512],
            lr_actor: 1e-4,
            gamma: 0.0,
            ..Self::default()
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (field, h) in [
            ("actor_hidden", &self.actor_hidden),
            ("critic_hidden", &self.critic_hidden),
        ] {
            if h.is_empty() || h.contains(&0) {
                return Err(ConfigError::new(
                    field,
                    "needs at least one layer, all widths > 0",
                ));
            }
            if h.len() > MAX_LAYERS || h.iter().any(|&w| w > MAX_WIDTH) {
                return Err(ConfigError::new(
                    field,
                    format!("{h:?}: at most {MAX_LAYERS} layers of at most {MAX_WIDTH} units (memory follows from these numbers)"),
                ));
            }
        }
        for (field, lr) in [
            ("lr_actor", self.lr_actor),
            ("lr_critic", self.lr_critic),
            ("lr_alpha", self.lr_alpha),
        ] {
            if !(lr.is_finite() && lr > 0.0) {
                return Err(ConfigError::new(
                    field,
                    format!("{lr} is not a positive learning rate"),
                ));
            }
        }
        if !(0.0..1.0).contains(&self.gamma) {
            return Err(ConfigError::new(
                "gamma",
                format!("{} not in [0, 1)", self.gamma),
            ));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(ConfigError::new(
                "tau",
                format!("{} not in (0, 1]", self.tau),
            ));
        }
        if !(self.init_alpha.is_finite() && self.init_alpha > 0.0) {
            return Err(ConfigError::new("init_alpha", "must be finite and > 0"));
        }
        if let Some(h) = self.target_entropy {
            if !h.is_finite() {
                return Err(ConfigError::new("target_entropy", "must be finite"));
            }
        }
        if !(self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max)
        {
            return Err(ConfigError::new(
                "log_std_min",
                "need finite log_std_min < log_std_max",
            ));
        }
        if !(self.actor_last_layer_init.is_finite() && self.actor_last_layer_init > 0.0) {
            return Err(ConfigError::new(
                "actor_last_layer_init",
                "must be finite and > 0",
            ));
        }
        if self.threads == 0 {
            return Err(ConfigError::new("threads", "must be at least 1"));
        }
        Ok(())
    }

    /// Twins per component: `twin_critics`, or `γ > 0` when unset.
    pub fn twins(&self) -> usize {
        if self.twin_critics.unwrap_or(self.gamma > 0.0) {
            2
        } else {
            1
        }
    }
}
