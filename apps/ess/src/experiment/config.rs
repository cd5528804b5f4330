//! What a run is: a method, its settings and a seed, parsed into a checked value.

use serde::{Deserialize, Serialize};

pub use crate::task::Task;

/// The methods compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Perfect-foresight branch-flow SOCP, played through the AC environment.
    Oracle,
    /// The same oracle holding the voltage band (its penalty a hundred times the reward's):
    /// what a dispatch without violations can save.
    OracleBand,
    /// The LinDistFlow MPC on the task's forecast.
    Mpc,
    /// Discharge as fast as the bounds allow (RL-ADN's task: empty to the floor and stop).
    Drain,
    /// SAC alone over the whole action box.
    Sac,
    /// A residual SAC stage on the MPC.
    Rdrl,
    /// A second residual stage on a trained RDRL stage (boosting).
    Brdrl,
}

impl Method {
    /// Short lower-case name, as in run names.
    pub fn name(self) -> &'static str {
        match self {
            Method::Oracle => "oracle",
            Method::OracleBand => "oracle-band",
            Method::Mpc => "mpc",
            Method::Drain => "drain",
            Method::Sac => "sac",
            Method::Rdrl => "rdrl",
            Method::Brdrl => "brdrl",
        }
    }

    /// Whether the method trains.
    pub fn learns(self) -> bool {
        matches!(self, Method::Sac | Method::Rdrl | Method::Brdrl)
    }
}

/// Which days a run is evaluated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvalSet {
    /// RL-ADN's 45 test days.
    Test,
    /// Every tenth training day (13 days), to choose λ without touching the test days.
    Validation,
}

/// How a learning method trains: SAC with the framework's standard guards, `γ = 0.99`,
/// and the settings below. The networks see the base action normalised to the action box
/// and the residual spans the step's bounds (`BaseView::Normalized`, `BoundsFit::Span`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Learning {
    /// Training days (96 steps each), drawn with replacement from the training days.
    pub days: u64,
    /// Width of the two hidden layers of the actor and the critics.
    pub hidden: usize,
    /// Days of the initial actor before the first update.
    pub learning_starts_days: u64,
    /// A learning-curve point on the validation days every this many training days.
    pub eval_every_days: u64,
    /// SAC updates per environment step.
    pub updates_per_step: usize,
    /// Factor on the rewards the critics regress (€ per step are ±10–30; 0.1 puts them
    /// at order one, where the Huber loss of δ = 1 and the entropy bonus are meant to work).
    pub reward_scale: f64,
    /// Initial temperature `α_0`.
    pub init_alpha: f64,
}

/// A run, as written in its `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRun {
    /// The task.
    pub task: Task,
    /// Method.
    pub method: Method,
    /// Seed of the learner, exploration and day draws (0 for the model-based methods).
    #[serde(default)]
    pub seed: u64,
    /// RDRL: the stage's λ; BRDRL: the second stage's.
    #[serde(default)]
    pub lambda: Option<f32>,
    /// BRDRL: the first (RDRL) stage's λ.
    #[serde(default)]
    pub first_lambda: Option<f32>,
    /// BRDRL: the first stage's training days, when they differ from the second's
    /// (`learning.days`). Not written when absent, so other runs' keys do not change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_days: Option<u64>,
    /// Learning settings (learning methods only).
    #[serde(default)]
    pub learning: Option<Learning>,
    /// Evaluation days.
    pub eval: EvalSet,
    /// Only the first this many evaluation days (a short run).
    #[serde(default)]
    pub eval_limit: Option<usize>,
}

/// A checked run (see [`RunConfig::new`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawRun", into = "RawRun")]
pub struct RunConfig(RawRun);

impl TryFrom<RawRun> for RunConfig {
    type Error = String;
    fn try_from(raw: RawRun) -> Result<Self, String> {
        RunConfig::new(raw)
    }
}

impl From<RunConfig> for RawRun {
    fn from(c: RunConfig) -> Self {
        c.0
    }
}

/// Whether λ is in `(0, 1]` with at most 3 decimals (what a run name can carry).
fn lambda_ok(l: f32) -> bool {
    let k = (l * 1000.0).round();
    l > 0.0 && l <= 1.0 && k >= 1.0 && (k - l * 1000.0).abs() < 1e-3
}

impl RunConfig {
    /// Checks that each field the method needs is there and no other: a setting a method
    /// would ignore is refused, never dropped.
    pub fn new(raw: RawRun) -> Result<RunConfig, String> {
        let m = raw.method.name();
        let learns = raw.method.learns();
        if learns != raw.learning.is_some() {
            return Err(if learns {
                format!("method `{m}` trains: it needs a `learning` table")
            } else {
                format!("method `{m}` does not train: `learning` would be ignored")
            });
        }
        if !learns && raw.seed != 0 {
            return Err(format!(
                "method `{m}` is deterministic: seed = {} would be ignored",
                raw.seed
            ));
        }
        let wants_lambda = matches!(raw.method, Method::Rdrl | Method::Brdrl);
        if wants_lambda != raw.lambda.is_some() {
            return Err(format!(
                "method `{m}` {} `lambda`",
                if wants_lambda { "needs" } else { "takes no" }
            ));
        }
        if (raw.method == Method::Brdrl) != raw.first_lambda.is_some() {
            return Err(format!(
                "`first_lambda` is for brdrl only (the λ of its first stage); method `{m}` {}",
                if raw.method == Method::Brdrl {
                    "needs it"
                } else {
                    "takes none"
                }
            ));
        }
        if raw.first_days.is_some() && raw.method != Method::Brdrl {
            return Err(format!(
                "`first_days` is for brdrl only; method `{m}` takes none"
            ));
        }
        if raw.first_days.is_some_and(|d| !(1..=100_000).contains(&d)) {
            return Err("first_days must lie in 1..=100000".into());
        }
        for (field, l) in [("lambda", raw.lambda), ("first_lambda", raw.first_lambda)] {
            if let Some(l) = l.filter(|l| !lambda_ok(*l)) {
                return Err(format!(
                    "{field} = {l} must lie in (0, 1] with at most 3 decimals"
                ));
            }
        }
        if let Some(l) = &raw.learning {
            if !(1..=100_000).contains(&l.days) {
                return Err(format!("learning.days = {} must lie in 1..=100000", l.days));
            }
            if !(1..=1024).contains(&l.hidden) {
                return Err(format!(
                    "learning.hidden = {} must lie in 1..=1024",
                    l.hidden
                ));
            }
            if l.learning_starts_days >= l.days {
                return Err(format!(
                    "learning.learning_starts_days = {} must be below learning.days = {}",
                    l.learning_starts_days, l.days
                ));
            }
            if l.eval_every_days == 0 {
                return Err("learning.eval_every_days must be positive".into());
            }
            if !(1..=64).contains(&l.updates_per_step) {
                return Err(format!(
                    "learning.updates_per_step = {} must lie in 1..=64",
                    l.updates_per_step
                ));
            }
            for (field, v) in [
                ("learning.reward_scale", l.reward_scale),
                ("learning.init_alpha", l.init_alpha),
            ] {
                if !(v.is_finite() && v > 0.0 && v <= 1e6) {
                    return Err(format!("{field} = {v} must be a positive number up to 1e6"));
                }
            }
        }
        if raw.eval_limit == Some(0) {
            return Err("eval_limit = 0 evaluates nothing".into());
        }
        let days = raw.learning.as_ref().map(|l| l.days);
        if raw.first_days.is_some() && raw.first_days == days {
            return Err(format!(
                "first_days = {} is the second stage's own length: leave it out",
                raw.first_days.unwrap_or_default()
            ));
        }
        let cfg = RunConfig(raw);
        // A BRDRL run needs its first stage: a configuration that stage could not have
        // is refused here, not found missing later.
        if let Some(first) = cfg.first_stage() {
            RunConfig::new(first.0).map_err(|e| format!("its first stage (RDRL): {e}"))?;
        }
        Ok(cfg)
    }

    /// The fields.
    pub fn raw(&self) -> &RawRun {
        &self.0
    }

    /// The run's folder name: task, method, λ, training days, evaluation set and seed,
    /// e.g. `day-ahead-rdrl-l0.3-d1000-s0` or `rl-adn-mpc-val`.
    pub fn name(&self) -> String {
        let r = &self.0;
        let mut name = format!("{}-{}", r.task.name(), r.method.name());
        if let Some(first) = r.first_lambda {
            name += &format!("-l{first}");
        }
        if let Some(l) = r.lambda {
            name += &format!("{}{l}", if r.first_lambda.is_some() { "+" } else { "-l" });
        }
        if let Some(l) = &r.learning {
            match r.first_days {
                Some(first) => name += &format!("-d{first}+{}", l.days),
                None => name += &format!("-d{}", l.days),
            }
        }
        if r.eval == EvalSet::Validation {
            name += "-val";
        }
        if let Some(k) = r.eval_limit {
            name += &format!("-e{k}");
        }
        if r.method.learns() {
            name += &format!("-s{}", r.seed);
        }
        name
    }

    /// The RDRL run whose trained stage a BRDRL run builds on.
    pub fn first_stage(&self) -> Option<RunConfig> {
        let r = &self.0;
        let first = r.first_lambda?;
        let mut learning = r.learning.clone()?;
        learning.days = r.first_days.unwrap_or(learning.days);
        Some(RunConfig(RawRun {
            method: Method::Rdrl,
            lambda: Some(first),
            first_lambda: None,
            first_days: None,
            learning: Some(learning),
            ..r.clone()
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn learning() -> Learning {
        Learning {
            days: 10,
            hidden: 8,
            learning_starts_days: 1,
            eval_every_days: 5,
            updates_per_step: 1,
            reward_scale: 0.1,
            init_alpha: 0.1,
        }
    }

    fn raw(method: Method) -> RawRun {
        RawRun {
            task: Task::RlAdn,
            method,
            seed: 0,
            lambda: None,
            first_lambda: None,
            first_days: None,
            learning: None,
            eval: EvalSet::Test,
            eval_limit: None,
        }
    }

    #[test]
    fn settings_a_method_would_ignore_are_refused() {
        let mut r = raw(Method::Mpc);
        r.lambda = Some(0.5);
        assert!(RunConfig::new(r).unwrap_err().contains("takes no `lambda`"));
        let mut r = raw(Method::Oracle);
        r.seed = 3;
        assert!(RunConfig::new(r).unwrap_err().contains("seed = 3"));
        let mut r = raw(Method::Rdrl);
        r.learning = Some(learning());
        assert!(RunConfig::new(r.clone())
            .unwrap_err()
            .contains("needs `lambda`"));
        r.lambda = Some(1e-30);
        assert!(RunConfig::new(r).unwrap_err().contains("3 decimals"));
        let json = r#"{"task":"rl-adn","method":"sac","eval":"test","learning":{"days":5,"hidden":8,"learning_starts_days":9,"eval_every_days":1,"updates_per_step":1,"reward_scale":0.1,"init_alpha":0.1}}"#;
        let e = serde_json::from_str::<RunConfig>(json)
            .unwrap_err()
            .to_string();
        assert!(e.contains("learning_starts_days = 9"), "{e}");
    }

    #[test]
    fn names_say_what_differs_and_brdrl_names_its_first_stage() {
        let mut r = raw(Method::Brdrl);
        r.lambda = Some(0.1);
        r.first_lambda = Some(0.3);
        r.learning = Some(learning());
        r.seed = 2;
        let c = RunConfig::new(r).unwrap();
        assert_eq!(c.name(), "rl-adn-brdrl-l0.3+0.1-d10-s2");
        assert_eq!(c.first_stage().unwrap().name(), "rl-adn-rdrl-l0.3-d10-s2");
        let mut r = c.raw().clone();
        r.first_days = Some(40);
        let c = RunConfig::new(r).unwrap();
        assert_eq!(c.name(), "rl-adn-brdrl-l0.3+0.1-d40+10-s2");
        assert_eq!(c.first_stage().unwrap().name(), "rl-adn-rdrl-l0.3-d40-s2");
        // Absent, the field is not written: the keys of other runs do not move.
        let json = serde_json::to_string(&c.first_stage().unwrap()).unwrap();
        assert!(!json.contains("first_days"), "{json}");
        let mut v = raw(Method::Mpc);
        v.eval = EvalSet::Validation;
        v.task = Task::DayAhead;
        assert_eq!(RunConfig::new(v).unwrap().name(), "day-ahead-mpc-val");
    }
}
