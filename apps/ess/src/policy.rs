//! The model-based policies: the operator's MPC (the base of the residual agents) and the
//! perfect-foresight oracle (the yardstick).
//!
//! * **MPC** ([`Mpc`]): at every step, the rest of the day as one LinDistFlow linear
//!   program (lossless, linear voltage; [`grid::dispatch`]) from the batteries' present
//!   energies; the first period's powers are applied. The present slot's load and price
//!   are measured (they are in the observation); every later slot comes from a
//!   [`Forecast`] — by default each slot's mean over the training days, which knows
//!   nothing of the day. Its errors are the two a residual should learn to correct: the
//!   forecast's, and the lossless linear model's.
//! * **Oracle** ([`oracle_plan`]): the whole day as one branch-flow SOCP (losses, exact
//!   voltage where the relaxation is tight) with the day's true load, PV and price; its
//!   powers are then played open loop through the AC environment ([`PlanPolicy`]).

use std::sync::Arc;

use grid::dispatch::{DispatchError, DispatchSpec, Dispatcher, FlowModel, Horizon, Plan};
use grid::network::Network;
use rdrl::{BaseInput, BasePolicy, ContextError};
use serde::{Deserialize, Serialize};

use crate::data::{Day, Series, DT_H, SLOTS};
use crate::env::{EssContext, BAND, PENALTY};
use crate::fleet::Fleet;

/// What the MPC assumes about the slots after the present one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Forecast {
    /// Each slot's mean over the training days (load per bus and price).
    TrainingMean,
    /// The day's true values (perfect foresight; for checks, not a deployable base).
    Perfect,
}

/// A model-based policy failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The environment's context is not an [`EssContext`].
    #[error(transparent)]
    Context(#[from] ContextError),
    /// The program could not be solved.
    #[error("{date} slot {slot}: {source}")]
    Dispatch {
        /// Day.
        date: String,
        /// Slot.
        slot: usize,
        /// Cause.
        source: DispatchError,
    },
    /// The setup is inconsistent.
    #[error("{0}")]
    Setup(String),
}

/// The dispatch problem of the task on `net`: the fleet's sites, the band penalised at
/// the battery buses with RL-ADN's weight.
pub fn dispatcher(net: &Network, fleet: &Fleet) -> Result<Dispatcher, PolicyError> {
    dispatcher_with_penalty(net, fleet, PENALTY)
}

/// Penalty of [`Method::OracleBand`](crate::experiment::Method::OracleBand), per p.u. outside
/// the band per battery bus per step: a hundred times RL-ADN's, so that no saving pays for
/// a violation the batteries can avoid.
pub const BAND_PENALTY: f64 = 100.0 * PENALTY;

/// [`dispatcher`] with another band penalty `c_v`.
pub fn dispatcher_with_penalty(
    net: &Network,
    fleet: &Fleet,
    penalty_per_pu: f64,
) -> Result<Dispatcher, PolicyError> {
    let sites = fleet.sites(net).map_err(PolicyError::Setup)?;
    let watched = sites.iter().map(|s| s.bus).collect();
    let spec = DispatchSpec {
        sites,
        dt_h: DT_H,
        v_min_pu: 1.0 - BAND,
        v_max_pu: 1.0 + BAND,
        watched,
        penalty_per_pu,
    };
    Dispatcher::new(net, spec).map_err(|e| PolicyError::Setup(e.to_string()))
}

/// The MPC base (see the module documentation): actions in kW.
#[derive(Debug, Clone)]
pub struct Mpc {
    dispatcher: Dispatcher,
    series: Arc<Series>,
    forecast: Forecast,
    mean: Day,
    zeros: Vec<Vec<f64>>,
}

impl Mpc {
    /// The MPC of `fleet` on `net`, reading the present slot from `series`.
    pub fn new(
        net: &Network,
        fleet: &Fleet,
        series: Arc<Series>,
        forecast: Forecast,
    ) -> Result<Mpc, PolicyError> {
        Ok(Mpc {
            dispatcher: dispatcher(net, fleet)?,
            mean: series.training_mean(),
            zeros: vec![vec![0.0; net.n_bus()]; SLOTS],
            series,
            forecast,
        })
    }

    /// The plan from `slot` to the end of day `day` from energies `energy_kwh`.
    pub fn plan(&self, day: usize, slot: usize, energy_kwh: &[f64]) -> Result<Plan, PolicyError> {
        let today = &self.series.days[day];
        let rest = |t: usize| match (t == slot, self.forecast) {
            (true, _) | (_, Forecast::Perfect) => today,
            _ => &self.mean,
        };
        let load: Vec<Vec<f64>> = (slot..SLOTS)
            .map(|t| rest(t).net_load_mw[t].clone())
            .collect();
        let price: Vec<f64> = (slot..SLOTS).map(|t| rest(t).price[t]).collect();
        let energy: Vec<f64> = energy_kwh.iter().map(|e| e / 1000.0).collect();
        let horizon = Horizon {
            load_p_mw: &load,
            load_q_mvar: &self.zeros[slot..],
            price_per_mwh: &price,
            energy0_mwh: &energy,
        };
        self.dispatcher
            .plan(FlowModel::LinDistFlow, &horizon)
            .map_err(|source| PolicyError::Dispatch {
                date: today.date.clone(),
                slot,
                source,
            })
    }
}

impl BasePolicy for Mpc {
    type Error = PolicyError;

    fn action_dim(&self) -> usize {
        self.dispatcher.spec().sites.len()
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), PolicyError> {
        let ctx: &EssContext = input.context()?;
        if ctx.slot >= SLOTS {
            // The final observation of a day: no action is taken on it.
            out.fill(0.0);
            return Ok(());
        }
        let plan = self.plan(ctx.day, ctx.slot, &ctx.energy_kwh)?;
        for (o, p) in out.iter_mut().zip(&plan.power_mw[0]) {
            *o = (p * 1000.0) as f32;
        }
        Ok(())
    }
}

/// The oracle's plan of day `day`: the branch-flow SOCP with the day's true data.
pub fn oracle_plan(
    dispatcher: &Dispatcher,
    series: &Series,
    fleet: &Fleet,
    day: usize,
) -> Result<Plan, PolicyError> {
    let d = &series.days[day];
    let n = d.net_load_mw[0].len();
    let zeros = vec![vec![0.0; n]; SLOTS];
    let energy: Vec<f64> = fleet
        .start_energy_kwh()
        .iter()
        .map(|e| e / 1000.0)
        .collect();
    let horizon = Horizon {
        load_p_mw: &d.net_load_mw,
        load_q_mvar: &zeros,
        price_per_mwh: &d.price,
        energy0_mwh: &energy,
    };
    dispatcher
        .plan(FlowModel::BranchFlowSocp, &horizon)
        .map_err(|source| PolicyError::Dispatch {
            date: d.date.clone(),
            slot: 0,
            source,
        })
}

/// A plan played open loop: the action of slot `t` is the plan's power of period `t` (kW).
#[derive(Debug, Clone)]
pub struct PlanPolicy {
    power_kw: Vec<Vec<f32>>,
}

impl PlanPolicy {
    /// The policy of `plan` (MW per period and site).
    pub fn new(plan: &Plan) -> PlanPolicy {
        PlanPolicy {
            power_kw: plan
                .power_mw
                .iter()
                .map(|p| p.iter().map(|x| (x * 1000.0) as f32).collect())
                .collect(),
        }
    }
}

impl BasePolicy for PlanPolicy {
    type Error = PolicyError;

    fn action_dim(&self) -> usize {
        self.power_kw.first().map_or(0, Vec::len)
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), PolicyError> {
        let ctx: &EssContext = input.context()?;
        match self.power_kw.get(ctx.slot) {
            Some(p) => out.copy_from_slice(p),
            None => out.fill(0.0),
        }
        Ok(())
    }
}
