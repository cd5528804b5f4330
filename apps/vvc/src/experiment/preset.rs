//! Named sets of settings: `paper` (the authors' full setup) and `quick` (a short but
//! real run on which learning visibly starts, for the README's main command and CI smoke
//! tests).

use serde::{Deserialize, Serialize};

use super::config::{Method, RunConfig};

/// A named set of run settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The paper: 300 training days, hidden [512, 512], batch 128, 4 updates per step,
    /// learning from step 960 (day 10).
    Paper,
    /// Minutes on 2 cores: 16 days, hidden [256, 256], 2 updates per step, learning from
    /// step 960 as in the paper, so six days of learning show.
    Quick,
}

impl Preset {
    /// Training days of the preset.
    pub fn days(self) -> usize {
        match self {
            Preset::Paper => 300,
            Preset::Quick => 16,
        }
    }

    /// The run configuration of `method` on `case` under this preset (`days` overrides
    /// the preset's length).
    pub fn run_config(
        self,
        case: &str,
        method: Method,
        seed: u64,
        days: Option<usize>,
    ) -> RunConfig {
        let mut cfg = RunConfig::paper(case, method, seed, days.unwrap_or(self.days()));
        if self == Preset::Quick {
            cfg.sac.actor_hidden = vec![256, 256];
            cfg.sac.critic_hidden = vec![256, 256];
            cfg.train.updates_per_step = 2;
        }
        cfg
    }
}
