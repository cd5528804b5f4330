//! The model-based policies: the operator's MPC (the base of the residual agents) and the
//! perfect-foresight oracle (the yardstick).
//!
//! * **MPC** ([`Mpc`]): at every step, the rest of the day as one LinDistFlow linear
//!   program (lossless, linear voltage; [`grid::dispatch`]) from the batteries' present
//!   energies; the first period's powers are applied. The present slot's load and price
//!   are measured (they are in the observation); every later slot comes from a
//!   [`Forecast`] — in RL-ADN's task each slot's mean over the training days, which knows
//!   nothing of the day; in the day-ahead task the day's published prices with the
//!   training-mean load. It plans inside a band narrowed by [`MPC_MARGIN_PU`] (LinDistFlow
//!   overstates the battery-bus voltage by up to 0.0033 p.u. near the band's lower edge,
//!   `../design/ess-review.md`), and in the day-ahead task to end the day at the start
//!   energy. Its errors are the two a residual should learn to correct: the forecast's,
//!   and the lossless linear model's.
//! * **Drain** ([`Drain`]): discharge as fast as the bounds allow — in RL-ADN's task
//!   "empty to the floor and stop", a floor any method should beat, since that task pays
//!   for the energy a day starts with.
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
use crate::task::Task;

/// How far inside the band the MPC plans (p.u.): LinDistFlow, lossless, overstates the
/// battery-bus voltage by up to 0.0033 p.u. when the AC voltage is near 0.95, so a plan
/// on `[0.955, 1.045]` lands inside `[0.95, 1.05]` on the AC network.
pub const MPC_MARGIN_PU: f64 = 0.005;

/// What the MPC assumes about the slots after the present one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Forecast {
    /// Each slot's mean over the training days (load per bus and price).
    TrainingMean,
    /// The day's published (day-ahead) prices and each slot's training-mean load.
    DayAheadPrice,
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
/// the battery buses with the reward's weight.
pub fn dispatcher(net: &Network, fleet: &Fleet) -> Result<Dispatcher, PolicyError> {
    dispatcher_with(net, fleet, PENALTY, 0.0)
}

/// Penalty of [`Method::OracleBand`](crate::experiment::Method::OracleBand), per p.u. outside
/// the band per battery bus per step: € 10⁴, five times the reward's, so that no saving
/// pays for a violation the batteries can avoid.
pub const BAND_PENALTY: f64 = 5.0 * PENALTY;

/// [`dispatcher`] with band penalty `c_v` per p.u., planning inside the band narrowed by
/// `margin_pu` on each side.
pub fn dispatcher_with(
    net: &Network,
    fleet: &Fleet,
    penalty_per_pu: f64,
    margin_pu: f64,
) -> Result<Dispatcher, PolicyError> {
    let sites = fleet.sites(net).map_err(PolicyError::Setup)?;
    let watched = sites.iter().map(|s| s.bus).collect();
    let spec = DispatchSpec {
        sites,
        dt_h: DT_H,
        v_min_pu: 1.0 - BAND + margin_pu,
        v_max_pu: 1.0 + BAND - margin_pu,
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
    /// Energy each battery must end the day with, MWh (the day-ahead task).
    end_mwh: Option<Vec<f64>>,
}

impl Mpc {
    /// The MPC of `fleet` on `net` for `task`, reading the present slot from `series`,
    /// with `forecast` for the later slots (the task's own is [`Task::mpc_forecast`]).
    pub fn new(
        net: &Network,
        fleet: &Fleet,
        series: Arc<Series>,
        forecast: Forecast,
        task: Task,
    ) -> Result<Mpc, PolicyError> {
        let end_mwh = task.returns_to_start().then(|| {
            fleet
                .start_energy_kwh()
                .iter()
                .map(|e| e / 1000.0)
                .collect()
        });
        Ok(Mpc {
            dispatcher: dispatcher_with(net, fleet, PENALTY, MPC_MARGIN_PU)?,
            mean: series.training_mean(),
            zeros: vec![vec![0.0; net.n_bus()]; SLOTS],
            series,
            forecast,
            end_mwh,
        })
    }

    /// The plan from `slot` to the end of day `day` from energies `energy_kwh`.
    pub fn plan(&self, day: usize, slot: usize, energy_kwh: &[f64]) -> Result<Plan, PolicyError> {
        let today = &self.series.days[day];
        let known = |t: usize, price: bool| {
            t == slot
                || self.forecast == Forecast::Perfect
                || (price && self.forecast == Forecast::DayAheadPrice)
        };
        let pick = |t: usize, price: bool| if known(t, price) { today } else { &self.mean };
        let load: Vec<Vec<f64>> = (slot..SLOTS)
            .map(|t| pick(t, false).net_load_mw[t].clone())
            .collect();
        let price: Vec<f64> = (slot..SLOTS).map(|t| pick(t, true).price[t]).collect();
        let energy: Vec<f64> = energy_kwh.iter().map(|e| e / 1000.0).collect();
        let horizon = Horizon {
            load_p_mw: &load,
            load_q_mvar: &self.zeros[slot..],
            price_per_mwh: &price,
            energy0_mwh: &energy,
            energy_end_mwh: self.end_mwh.as_deref(),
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

/// The oracle's plan of day `day` in `task`: the branch-flow SOCP with the day's true
/// data (ending at the start energies in the day-ahead task).
pub fn oracle_plan(
    dispatcher: &Dispatcher,
    series: &Series,
    fleet: &Fleet,
    day: usize,
    task: Task,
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
        energy_end_mwh: task.returns_to_start().then_some(&energy[..]),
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

/// The "discharge as fast as allowed" rule: the lower end of the step's bounds (kW). In
/// RL-ADN's task it empties each battery to its floor and then idles; in the day-ahead
/// task the bounds make it charge back at the day's end.
#[derive(Debug, Clone, Copy)]
pub struct Drain {
    batteries: usize,
}

impl Drain {
    /// The rule for `fleet`.
    pub fn new(fleet: &Fleet) -> Drain {
        Drain {
            batteries: fleet.len(),
        }
    }
}

impl BasePolicy for Drain {
    type Error = PolicyError;

    fn action_dim(&self) -> usize {
        self.batteries
    }

    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), PolicyError> {
        let lo = input.bounds.lo();
        if lo.len() != out.len() || out.len() != self.batteries {
            return Err(PolicyError::Setup(format!(
                "drain: {} bounds for {} batteries",
                lo.len(),
                out.len()
            )));
        }
        out.copy_from_slice(lo);
        Ok(())
    }
}
