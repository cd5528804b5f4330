//! Model-based base policies for RL (MBO, AMBO) and the table that caches their actions.
//!
//! A model-based action depends only on the scenario, and a scenario only on
//! `(seed, step)`, so a sweep computes each action once: [`ActionTable::compute`] solves
//! the OPF for every step of a day range (and evaluates it by AC power flow on the
//! accurate network), and [`ModelBase`] looks actions up by the seed and step of the
//! scenario in its input's context (the environment's [`Current`](super::Current)),
//! solving the OPF itself only for a step the table lacks.

use std::sync::Arc;

use rdrl::{BaseInput, BasePolicy, ContextError};
use serde::{Deserialize, Serialize};

use super::Current;
use crate::opf::{ModelBasedPolicy, OpfError, SolutionPath};
use crate::profile::{draw_scenario, Profile, ScenarioConfig};

/// One step of a model-based policy: its action and that action's AC evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// Absolute profile step.
    pub step: usize,
    /// Device reactive powers, MVAr, device order.
    pub q_mvar: Vec<f64>,
    /// Active loss on the accurate network, kW.
    pub loss_kw: f64,
    /// Voltage violation on the accurate network, Σ p.u. outside the band.
    pub violation: f64,
    /// The OPF's fictitious loss, kW (0 when exact).
    pub fictitious_loss_kw: f64,
    /// How the OPF solution was obtained (`exact`, `repaired`, …).
    pub path: String,
}

/// The actions of a model-based policy for a contiguous range of steps and one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionTable {
    /// Scenario seed.
    pub seed: u64,
    /// First absolute step.
    pub first_step: usize,
    /// One row per step from `first_step`.
    pub rows: Vec<TableRow>,
    /// Wall time of computing the table (OPF solves and AC evaluations), seconds.
    pub compute_s: f64,
    /// The content key of everything the rows depend on (set by whoever caches the
    /// table; empty for a table that was never cached).
    #[serde(default)]
    pub key: String,
}

impl ActionTable {
    /// Solves and evaluates `policy` on every step `first_step..first_step + n_steps` of
    /// the profile; `progress` is called after each step.
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        policy: &mut ModelBasedPolicy,
        profile: &Profile,
        scenario_cfg: &ScenarioConfig,
        seed: u64,
        first_step: usize,
        n_steps: usize,
        mut progress: impl FnMut(usize),
    ) -> Result<ActionTable, OpfError> {
        let n_bus = policy.evaluator_mut().network().n_bus();
        let n_ib_er = policy.evaluator_mut().devices().n_ib_er();
        let started = std::time::Instant::now();
        let mut rows = Vec::with_capacity(n_steps);
        for t in first_step..first_step + n_steps {
            let scenario = draw_scenario(profile, scenario_cfg, seed, t, n_bus, n_ib_er);
            let out = policy
                .act_and_evaluate(&scenario)
                .map_err(|e| e.at_step(t))?;
            rows.push(TableRow {
                step: t,
                q_mvar: out.solution.q_mvar.clone(),
                loss_kw: out.ac.loss_kw,
                violation: out.ac.violation,
                fictitious_loss_kw: out.solution.fictitious_loss_kw,
                path: path_name(&out.solution.path).to_string(),
            });
            progress(t - first_step + 1);
        }
        Ok(ActionTable {
            seed,
            first_step,
            rows,
            compute_s: started.elapsed().as_secs_f64(),
            key: String::new(),
        })
    }

    /// The action of `(seed, step)`, if the table has it.
    pub fn lookup(&self, seed: u64, step: usize) -> Option<&[f64]> {
        if seed != self.seed || step < self.first_step {
            return None;
        }
        self.rows
            .get(step - self.first_step)
            .map(|r| r.q_mvar.as_slice())
    }
}

/// Short name of how an OPF solution was obtained.
fn path_name(path: &SolutionPath) -> &'static str {
    match path {
        SolutionPath::Exact => "exact",
        SolutionPath::Repaired { .. } => "repaired",
        SolutionPath::LinearFallback => "linear-fallback",
    }
}

/// A model-based base policy for RL: the OPF action of the scenario in its input's
/// context (a [`Current`], as [`VvcEnv`](super::VvcEnv) publishes): a function of that
/// scenario alone, so it gives the same action online, offline and on another
/// environment.
pub struct ModelBase {
    policy: ModelBasedPolicy,
    table: Option<Arc<ActionTable>>,
    dim: usize,
}

impl ModelBase {
    /// Plans with `policy`, reading precomputed actions from `table`.
    pub fn new(policy: ModelBasedPolicy, table: Option<Arc<ActionTable>>) -> ModelBase {
        let mut policy = policy;
        let dim = policy.evaluator_mut().devices().len();
        ModelBase { policy, table, dim }
    }
}

/// Errors of [`ModelBase`].
#[derive(Debug, thiserror::Error)]
pub enum ModelBaseError {
    /// The input carries no [`Current`] scenario.
    #[error(transparent)]
    Context(#[from] ContextError),
    /// The OPF failed.
    #[error(transparent)]
    Opf(#[from] OpfError),
}

impl BasePolicy for ModelBase {
    type Error = ModelBaseError;

    fn action_dim(&self) -> usize {
        self.dim
    }

    fn base_action(
        &mut self,
        input: &BaseInput<'_>,
        out: &mut [f32],
    ) -> Result<(), ModelBaseError> {
        let current: &Current = input.context()?;
        let cached = self
            .table
            .as_ref()
            .and_then(|t| t.lookup(current.seed, current.step));
        let q = match cached {
            Some(q) => q.to_vec(),
            None => {
                self.policy
                    .act(&current.scenario)
                    .map_err(|e| e.at_step(current.step))?
                    .q_mvar
            }
        };
        for (o, q) in out.iter_mut().zip(&q) {
            *o = *q as f32;
        }
        Ok(())
    }
}
