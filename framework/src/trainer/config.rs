//! The training loop's settings, checked before a run starts.

use super::*;

/// Training-loop settings.
///
/// [`TrainConfig::default`] is the usual off-policy setting (stable-baselines3's SAC sizes
/// with rl-baselines3-zoo's warm-up length): one update of batch 256 per step after 1000
/// steps, a 10⁶-transition buffer; [`TrainConfig::rdrl_paper`] is the RDRL authors'.
/// Unlike stable-baselines3, which acts uniformly at random before learning starts, the
/// initial actor acts: a residual stage must start at its base (the actor's output layer
/// is initialised near zero), so warm-up actions are the base plus the initial policy's
/// noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Environment steps `T`. Default `10_000`.
    pub total_steps: u64,
    /// Learning starts once `t > learning_starts` (`t_1`); before, the initial actor acts.
    /// Default `1000` (paper `960`).
    pub learning_starts: u64,
    /// Gradient updates per environment step. Default `1` (paper `4`).
    pub updates_per_step: usize,
    /// Mini-batch size. Default `256` (paper `128`).
    pub batch_size: usize,
    /// Replay capacity (uniform replay, oldest overwritten; memory is touched only as it
    /// fills). Default `1_000_000` (paper `30_000`).
    pub buffer_capacity: usize,
    /// Test the deterministic action on the training state every this many steps
    /// (`0` = never; needs [`Environment::evaluate`]). Default `0` (paper `1`, every step).
    pub test_every: u64,
    /// Seed of the first reset, exploration noise and batch sampling. Default `0`.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            total_steps: 10_000,
            learning_starts: 1000,
            updates_per_step: 1,
            batch_size: 256,
            buffer_capacity: 1_000_000,
            test_every: 0,
            seed: 0,
        }
    }
}

impl TrainConfig {
    /// The RDRL authors' loop: learning from step 960 (day 10 of 96-step days), 4
    /// updates of batch 128 per step, a 30 000-transition buffer, the deterministic
    /// action tested on every step.
    pub fn rdrl_paper() -> Self {
        Self {
            learning_starts: 960,
            updates_per_step: 4,
            batch_size: 128,
            buffer_capacity: 30_000,
            test_every: 1,
            ..Self::default()
        }
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.batch_size == 0 {
            return Err(ConfigError::new("batch_size", "must be > 0"));
        }
        if self.buffer_capacity == 0 || self.buffer_capacity > 100_000_000 {
            return Err(ConfigError::new(
                "buffer_capacity",
                format!("{} not in 1..=100000000", self.buffer_capacity),
            ));
        }
        if self.batch_size > 1 << 20 {
            return Err(ConfigError::new(
                "batch_size",
                format!("{} is more than 1048576", self.batch_size),
            ));
        }
        if self.updates_per_step > 1000 {
            return Err(ConfigError::new(
                "updates_per_step",
                format!("{} is more than 1000", self.updates_per_step),
            ));
        }
        Ok(())
    }
}
