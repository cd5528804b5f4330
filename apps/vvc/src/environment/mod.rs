//! The Volt-Var control environment and the model-based base policies for RL.
//!
//! **State** `s_t = (P, Q, V, Q_G)`: the net active and reactive injection of every bus
//! (MW, MVAr; the slack's is the import from the grid), every bus voltage magnitude (p.u.)
//! and the reactive power of every device (MVAr), from an AC power flow of step `t`'s
//! scenario with the devices still at the previous action. **Action** `a = Q_G`, MVAr,
//! in the device box `[−q_max, q_max]`. **Reward** components `r_p = −loss` (MW) and
//! `r_v = −Σ_i [max(V_i − 1.05, 0) + max(0.95 − V_i, 0)]` (p.u.), weights `1` and
//! `c_v = 50`: `r = r_p + c_v r_v`, both computed by the AC power flow of the executed
//! action on the accurate network.
//!
//! One episode is the configured day range (96 steps a day), truncated at its end.

mod base;
mod droop;

use std::sync::Arc;

use rdrl::space::BoxSpace;
use rdrl::{Checkpoint, CheckpointError};
use rdrl::{EpisodeStatus, RewardSpec, Step};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use base::{ActionTable, ModelBase, ModelBaseError, TableRow};
pub use droop::{DroopBase, VoltVarCurve};

use crate::device::{DeviceSet, Scenario};
use crate::network::Network;
use crate::opf::{AcEvaluation, AcEvaluator, OpfConfig, OpfError};
use crate::profile::{draw_scenario, Profile, ScenarioConfig, STEPS_PER_DAY};

/// Which days of the profile an environment plays, and how scenarios are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// First day of the profile (0-based).
    pub first_day: usize,
    /// Number of days in one episode (the training period; paper: 300).
    pub days: usize,
    /// Scenario noise and IB-ER scale; `None` takes the paper's setting for the case.
    pub scenario: Option<ScenarioConfig>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            first_day: 0,
            days: 300,
            scenario: None,
        }
    }
}

/// An environment failure, with the step (0-based, within the episode) it happened at.
#[derive(Debug, Error)]
pub enum EnvError {
    /// The configuration does not fit the profile or network.
    #[error("invalid environment configuration: {0}")]
    Config(String),
    /// The action has the wrong length or a non-finite value.
    #[error("step {step}: invalid action: {message}")]
    Action {
        /// Step.
        step: usize,
        /// What is wrong.
        message: String,
    },
    /// The AC power flow (or the scenario it was given) failed.
    #[error("step {step}: power flow failed: {source}")]
    PowerFlow {
        /// Step.
        step: usize,
        /// Cause.
        #[source]
        source: OpfError,
    },
}

/// The reward components of an AC evaluation: `[r_p, r_v] = [−loss (MW), −violation (p.u.)]`.
pub fn reward_components(loss_kw: f64, violation: f64) -> [f64; 2] {
    [-loss_kw / 1e3, -violation]
}

/// The reward's components and weights: `r = 1 · r_p + c_v · r_v`.
pub fn reward_spec(c_v: f64) -> Result<RewardSpec, rdrl::env::RewardSpecError> {
    RewardSpec::new([("loss", 1.0), ("violation", c_v)])
}

/// `r = r_p + c_v r_v` of an AC evaluation, computed exactly as the environment's reward
/// (the one definition of the reward every table and report uses).
pub fn reward_total(loss_kw: f64, violation: f64, c_v: f64) -> f64 {
    reward_spec(c_v)
        .and_then(|spec| spec.weighted(&reward_components(loss_kw, violation)))
        .unwrap_or(f64::NAN)
}

/// What the environment is showing now: the seed and absolute profile step of the current
/// state and its scenario (the loads and generation the operator measures). It is the
/// environment's [context](rdrl::Environment::context), from which [`ModelBase`] plans.
#[derive(Debug, Clone, PartialEq)]
pub struct Current {
    /// Scenario seed.
    pub seed: u64,
    /// Absolute step in the profile (`day · 96 + slot`).
    pub step: usize,
    /// The scenario of that step.
    pub scenario: Scenario,
}

/// The VVC environment; implements [`rdrl::Environment`].
pub struct VvcEnv {
    evaluator: AcEvaluator,
    profile: Arc<Profile>,
    scenario_cfg: ScenarioConfig,
    n_bus: usize,
    n_ib_er: usize,
    first_step: usize,
    n_steps: usize,
    seed: u64,
    t: usize,
    q_prev: Vec<f64>,
    q_buf: Vec<f64>,
    obs: Vec<f32>,
    space: BoxSpace,
    spec: RewardSpec,
    current: Current,
    last: Option<AcEvaluation>,
    /// Bus voltage magnitudes of the last executed (or evaluated) action, p.u.
    last_vm: Vec<f64>,
}

impl VvcEnv {
    /// An environment on the accurate network `net` with `devices`; `opf` supplies the
    /// voltage band, `c_v` and the power-flow options; `seed` is the default scenario seed.
    pub fn new(
        net: &Network,
        devices: &DeviceSet,
        opf: &OpfConfig,
        profile: Arc<Profile>,
        cfg: &EnvConfig,
        seed: u64,
    ) -> Result<VvcEnv, EnvError> {
        let scenario_cfg = cfg.scenario.unwrap_or_else(|| {
            net.embedded_match()
                .map_or_else(ScenarioConfig::default, ScenarioConfig::paper)
        });
        // A ScenarioConfig is in range by construction (ScenarioConfig::new).
        if cfg.days == 0
            || cfg
                .first_day
                .checked_add(cfg.days)
                .is_none_or(|end| end > profile.n_days())
        {
            return Err(EnvError::Config(format!(
                "days {}..{} are outside the profile's {} days",
                cfg.first_day,
                cfg.first_day + cfg.days,
                profile.n_days()
            )));
        }
        let evaluator = AcEvaluator::new(net, devices, opf)
            .map_err(|source| EnvError::PowerFlow { step: 0, source })?;
        if let Some((k, d)) = devices
            .devices()
            .iter()
            .enumerate()
            .find(|(_, d)| d.q_max_mvar <= 0.0)
        {
            return Err(EnvError::Config(format!(
                "device {k} ({:?} at bus {}) has q_max_mvar = {}: its action range would be empty; give it a positive rating or leave it out",
                d.kind, d.bus_number, d.q_max_mvar
            )));
        }
        let (lo, hi): (Vec<f32>, Vec<f32>) = devices
            .q_bounds_mvar()
            .iter()
            .map(|&(l, h)| (l as f32, h as f32))
            .unzip();
        let space = BoxSpace::new(lo, hi).map_err(|e| EnvError::Config(e.to_string()))?;
        let spec = reward_spec(opf.c_v).map_err(|e| EnvError::Config(e.to_string()))?;
        let n_bus = net.n_bus();
        let m = devices.len();
        let first_step = cfg.first_day * STEPS_PER_DAY;
        let scenario = draw_scenario(
            &profile,
            &scenario_cfg,
            seed,
            first_step,
            n_bus,
            devices.n_ib_er(),
        );
        Ok(VvcEnv {
            evaluator,
            scenario_cfg,
            n_bus,
            n_ib_er: devices.n_ib_er(),
            first_step,
            n_steps: cfg.days * STEPS_PER_DAY,
            seed,
            t: 0,
            q_prev: vec![0.0; m],
            q_buf: vec![0.0; m],
            obs: vec![0.0; 3 * n_bus + m],
            space,
            spec,
            current: Current {
                seed,
                step: first_step,
                scenario,
            },
            profile,
            last: None,
            last_vm: Vec::with_capacity(n_bus),
        })
    }

    /// Steps in one episode.
    pub fn episode_steps(&self) -> usize {
        self.n_steps
    }

    /// The AC evaluation of the last executed (or evaluated) action.
    pub fn last_evaluation(&self) -> Option<&AcEvaluation> {
        self.last.as_ref()
    }

    /// The bus voltage magnitudes (p.u., bus-row order) of the power flow of the last
    /// executed (or evaluated) action, the one its reward was computed from; empty before
    /// the first action.
    pub fn last_voltages(&self) -> &[f64] {
        &self.last_vm
    }

    /// The scenario of the current state.
    pub fn current(&self) -> &Current {
        &self.current
    }

    /// Makes the next power flow start flat, as in a new environment. Newton's result
    /// depends on where it starts to the last bits, so an environment reset with a seed
    /// after this gives the same observations, bit for bit, whatever it played before
    /// (what a gymnasium user expects of `reset(seed=…)`).
    pub fn forget_warm_start(&mut self) {
        self.evaluator.power_flow_mut().reset();
    }

    fn publish(&mut self) {
        let step = self.first_step + self.t;
        let scenario = draw_scenario(
            &self.profile,
            &self.scenario_cfg,
            self.seed,
            step,
            self.n_bus,
            self.n_ib_er,
        );
        self.current = Current {
            seed: self.seed,
            step,
            scenario,
        };
    }

    /// Power flow of the current scenario with the devices at `q_prev`; fills `obs`.
    fn observe(&mut self) -> Result<Vec<f32>, EnvError> {
        let step = self.t;
        self.evaluator
            .evaluate(&self.current.scenario, &self.q_prev)
            .map_err(|source| EnvError::PowerFlow { step, source })?;
        let sol = self
            .evaluator
            .last_solution()
            .expect("evaluate just succeeded");
        let base = self.evaluator.network().base_mva;
        let n = self.n_bus;
        for i in 0..n {
            self.obs[i] = (sol.p_inj_pu[i] * base) as f32;
            self.obs[n + i] = (sol.q_inj_pu[i] * base) as f32;
            self.obs[2 * n + i] = sol.vm_pu[i] as f32;
        }
        for (o, q) in self.obs[3 * n..].iter_mut().zip(&self.q_prev) {
            *o = *q as f32;
        }
        Ok(self.obs.clone())
    }

    /// Checks and clips an action into `q_buf` (MVAr).
    fn take_action(&mut self, action: &[f32]) -> Result<(), EnvError> {
        let step = self.t;
        if action.len() != self.q_buf.len() {
            return Err(EnvError::Action {
                step,
                message: format!("{} values for {} devices", action.len(), self.q_buf.len()),
            });
        }
        if let Some(k) = action.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::Action {
                step,
                message: format!("device {k} has Q = {}", action[k]),
            });
        }
        for (k, (q, &a)) in self.q_buf.iter_mut().zip(action).enumerate() {
            *q = (a.clamp(self.space.lo()[k], self.space.hi()[k])) as f64;
        }
        Ok(())
    }

    /// Reward components `[−loss MW, −violation p.u.]` of `q_buf` on the current scenario.
    fn reward_of_action(&mut self) -> Result<Vec<f64>, EnvError> {
        let step = self.t;
        let ev = self
            .evaluator
            .evaluate(&self.current.scenario, &self.q_buf)
            .map_err(|source| EnvError::PowerFlow { step, source })?;
        self.last = Some(ev);
        self.last_vm.clear();
        if let Some(sol) = self.evaluator.last_solution() {
            self.last_vm.extend_from_slice(&sol.vm_pu);
        }
        Ok(reward_components(ev.loss_kw, ev.violation).to_vec())
    }
}

impl rdrl::Environment for VvcEnv {
    type Error = EnvError;

    fn observation_dim(&self) -> usize {
        self.obs.len()
    }

    fn action_space(&self) -> &BoxSpace {
        &self.space
    }

    fn reward_spec(&self) -> &RewardSpec {
        &self.spec
    }

    /// The [`Current`] scenario, which [`ModelBase`] plans on.
    fn context(&self) -> &dyn std::any::Any {
        &self.current
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EnvError> {
        if let Some(s) = seed {
            self.seed = s;
        }
        self.t = 0;
        self.q_prev.fill(0.0);
        self.publish();
        self.observe()
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        self.take_action(action)?;
        let reward = self.reward_of_action()?;
        self.q_prev.copy_from_slice(&self.q_buf);
        self.t += 1;
        let status = if self.t >= self.n_steps {
            EpisodeStatus::Truncated
        } else {
            EpisodeStatus::Running
        };
        self.publish();
        let obs = self.observe()?;
        Ok(Step {
            obs,
            reward,
            status,
        })
    }

    fn evaluate(&mut self, action: &[f32]) -> Result<Option<Vec<f64>>, EnvError> {
        self.take_action(action)?;
        self.reward_of_action().map(Some)
    }

    /// Seed, step, previous device powers, observation and the power flow's warm start
    /// (the NR result depends on where it starts to the last bits, so a resumed run keeps it).
    fn save_state(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        let (vm, va) = self.evaluator.power_flow().warm_start();
        let state = EnvState {
            seed: self.seed,
            t: self.t,
            first_step: self.first_step,
            n_steps: self.n_steps,
            q_prev: self.q_prev.clone(),
            vm: vm.to_vec(),
            va: va.to_vec(),
        };
        ckpt.set_meta(&format!("{prefix}.state"), &state)?;
        ckpt.push(
            format!("{prefix}.obs"),
            vec![self.obs.len()],
            self.obs.clone(),
        );
        Ok(())
    }

    fn load_state(&mut self, prefix: &str, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        let name = format!("{prefix}.state");
        let state: EnvState = ckpt.meta(&name)?;
        let invalid = |reason: String| CheckpointError::Invalid {
            name: name.clone(),
            reason,
        };
        if (state.first_step, state.n_steps) != (self.first_step, self.n_steps) {
            return Err(invalid(format!(
                "steps {}..+{} in the checkpoint, this environment plays {}..+{}",
                state.first_step, state.n_steps, self.first_step, self.n_steps
            )));
        }
        if state.t > self.n_steps || state.q_prev.len() != self.q_prev.len() {
            return Err(invalid(format!(
                "step {} with {} device values",
                state.t,
                state.q_prev.len()
            )));
        }
        let obs = ckpt.tensor(&format!("{prefix}.obs"), self.obs.len())?;
        self.evaluator
            .power_flow_mut()
            .set_warm_start(&state.vm, &state.va)
            .map_err(|e| invalid(e.to_string()))?;
        self.obs.copy_from_slice(&obs.data);
        self.seed = state.seed;
        self.t = state.t;
        self.q_prev = state.q_prev;
        self.last = None;
        self.last_vm.clear();
        self.publish();
        Ok(())
    }
}

/// What [`VvcEnv`] checkpoints.
#[derive(Serialize, Deserialize)]
struct EnvState {
    seed: u64,
    t: usize,
    first_step: usize,
    n_steps: usize,
    q_prev: Vec<f64>,
    vm: Vec<f64>,
    va: Vec<f64>,
}
