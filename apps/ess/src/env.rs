//! The battery-dispatch environment: one day of 96 fifteen-minute steps on the 34-node
//! feeder, five batteries, AC power flow at every step.
//!
//! **State and observation** (`n − 1 + 2m + 2` values, `f32`; 45 for 34 buses and 5
//! batteries): the net load of the `n − 1` load buses (MW ÷
//! 0.5), each battery's state of charge scaled to `[0, 1]` over its limits, the price
//! (€/MWh ÷ 100), the slot (`t / 95`), and the no-battery voltage at the battery buses
//! (`(V − 1) / 0.05`); in the [`Task::DayAhead`] task also the next
//! [`LOOKAHEAD_HOURS`] hourly prices (69 values). **Action:** each battery's charging
//! power, kW in `[−p̄, p̄]`; [`EssEnv::action_bounds`](rdrl::Environment::action_bounds)
//! narrows it to the power that keeps every state of charge within its limits after the
//! step (and, in the day-ahead task, the start energy within reach of the day's end), and
//! the environment clamps an action to those bounds before applying it.
//!
//! **Reward**, two components (one critic each):
//!
//! ```text
//! saving_eur = ρ_t Δt (P⁰_sub,t − P_sub,t)                       (€; P in MW, Δt = 0.25 h)
//! voltage    = c_v Σ_{b ∈ battery buses} min(0, 0.05 − |1 − V_b,t|)   (€; c_v = PENALTY)
//! ```
//!
//! with `P_sub` the substation import of the AC power flow with the batteries and `P⁰_sub`
//! the same slot without them (losses included in both). RL-ADN's own power term is the
//! min–max-normalised price times the saving in MW without `Δt`; the one here is in euros,
//! so a day's return is its saving (`apps/ess/data/TASK.md` §5). RL-ADN's penalty form is
//! kept with a weight that holds its meaning in euros ([`PENALTY`]). The day ends after
//! slot 95 as a terminal state (RL-ADN's convention: no value for the energy left; the
//! day-ahead task leaves none to value).

use std::any::Any;
use std::sync::Arc;

use grid::network::Network;
use grid::pf::{Injections, PfError, PfOptions, PfSolution, PowerFlow};
use rand::{Rng, SeedableRng};
use rdrl::{
    BoxSpace, Checkpoint, CheckpointError, Environment, EpisodeStatus, RewardSpec, SeededRng, Step,
};
use serde::{Deserialize, Serialize};

use crate::data::{Series, DT_H, SLOTS};
use crate::fleet::Fleet;
use crate::task::{Task, LOOKAHEAD_HOURS};

/// RL-ADN's voltage-penalty weight, per p.u. outside `[0.95, 1.05]` per battery bus, in
/// its reward's units (normalised price × MW).
pub const RL_ADN_PENALTY: f64 = 100.0;
/// The reward's voltage-penalty weight `c_v`, € per p.u. outside the band per battery bus
/// per step. RL-ADN's reward is the min–max-normalised price times MW without `Δt`; in
/// euros one MW-step is worth `Δt ρ̄ = 0.25 · 37.65 = 9.4 €` at the data's mean price
/// against `(37.65 + 9.02) / 96.14 = 0.49` there, so RL-ADN's weight of 100 is
/// `100 · 9.4 / 0.49 ≈ 1 940 €` here. 2 000 keeps that relative weight, and it is enough
/// for the optimum to hold the band: the perfect-foresight oracle at this weight has no
/// violation beyond [`VIOLATION_TOL_PU`] on the test days (`results/ess`), so a policy
/// that violates is one that could have done better.
pub const PENALTY: f64 = 2000.0;
/// RL-ADN's half band around 1 p.u.
pub const BAND: f64 = 0.05;
/// A voltage counts as a violation only beyond the band by more than this (p.u.): a
/// solver's optimum on the band's edge (0.94999999 p.u.) is not a violation.
pub const VIOLATION_TOL_PU: f64 = 1e-6;

/// An environment that could not step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EssError {
    /// The setup (network, fleet, days) is inconsistent.
    #[error("battery dispatch: {0}")]
    Setup(String),
    /// An action is not finite or has the wrong length.
    #[error("battery dispatch: action {0:?} is not {1} finite powers (kW)")]
    Action(Vec<f32>, usize),
    /// The AC power flow failed.
    #[error("battery dispatch: power flow of {date} slot {slot}: {source}")]
    PowerFlow {
        /// Day.
        date: String,
        /// Slot.
        slot: usize,
        /// Cause.
        source: PfError,
    },
}

/// How the next day is chosen at `reset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DayOrder {
    /// Uniformly at random from the pool, with replacement (training).
    Random,
    /// The pool in order, from its start (evaluation).
    InOrder,
}

/// What a base policy may know beyond the observation: which day and slot it is and the
/// stored energies (an operator knows its calendar and its batteries).
#[derive(Debug, Clone, PartialEq)]
pub struct EssContext {
    /// Index of the day in the series.
    pub day: usize,
    /// Slot `0..96`.
    pub slot: usize,
    /// Stored energy per battery, kWh.
    pub energy_kwh: Vec<f64>,
}

/// The AC results of the last step, for reports and independent checks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AcStep {
    /// The slot stepped.
    pub slot: usize,
    /// Executed charging power per battery, kW.
    pub power_kw: Vec<f64>,
    /// Voltage magnitude per bus with the batteries, p.u.
    pub vm_pu: Vec<f64>,
    /// Substation import with the batteries, MW.
    pub import_mw: f64,
    /// Substation import without them, MW.
    pub import0_mw: f64,
    /// Price, €/MWh.
    pub price: f64,
}

/// The no-battery power flow of each slot of the current day.
#[derive(Debug, Clone, Default)]
struct Baseline {
    import_mw: Vec<f64>,
    vm_watch: Vec<Vec<f64>>,
    warm: Vec<(Vec<f64>, Vec<f64>)>,
}

#[derive(Serialize, Deserialize)]
struct SavedState {
    day: usize,
    slot: usize,
    energy_kwh: Vec<f64>,
    next_in_order: usize,
    rng: SeededRng,
}

/// The environment (see the module documentation).
pub struct EssEnv {
    pf: PowerFlow,
    series: Arc<Series>,
    fleet: Fleet,
    buses: Vec<usize>,
    pool: Vec<usize>,
    order: DayOrder,
    next_in_order: usize,
    rng: SeededRng,
    space: BoxSpace,
    bounds: BoxSpace,
    spec: RewardSpec,
    context: EssContext,
    baseline: Baseline,
    last: Option<AcStep>,
    opts: PfOptions,
    task: Task,
}

impl EssEnv {
    /// An environment on `net` and `series` with `fleet`, drawing its days from `pool`
    /// (indices into `series.days`) in `order`.
    pub fn new(
        net: &Network,
        series: Arc<Series>,
        fleet: Fleet,
        pool: Vec<usize>,
        order: DayOrder,
    ) -> Result<EssEnv, EssError> {
        let buses = fleet.buses(net).map_err(EssError::Setup)?;
        if pool.is_empty() || pool.iter().any(|&d| d >= series.days.len()) {
            return Err(EssError::Setup(format!(
                "the day pool {pool:?} is empty or names a day the series (of {}) lacks",
                series.days.len()
            )));
        }
        if series.days[0].net_load_mw[0].len() != net.n_bus() {
            return Err(EssError::Setup("the series is not on this network".into()));
        }
        let pf = PowerFlow::new(net).map_err(|e| EssError::Setup(e.to_string()))?;
        let space = fleet.action_space();
        let energy = fleet.start_energy_kwh();
        let bounds = fleet.bounds(&energy);
        let spec = RewardSpec::new([("saving_eur", 1.0), ("voltage", 1.0)])
            .map_err(|e| EssError::Setup(e.to_string()))?;
        Ok(EssEnv {
            pf,
            series,
            fleet,
            buses,
            context: EssContext {
                day: pool[0],
                slot: 0,
                energy_kwh: energy,
            },
            pool,
            order,
            next_in_order: 0,
            rng: SeededRng::seed_from_u64(0),
            space,
            bounds,
            spec,
            baseline: Baseline::default(),
            last: None,
            opts: PfOptions::default(),
            task: Task::RlAdn,
        })
    }

    /// The same environment playing `task` (RL-ADN's by default).
    pub fn with_task(mut self, task: Task) -> EssEnv {
        self.task = task;
        self.bounds = self.step_bounds();
        self
    }

    /// The task played.
    pub fn task(&self) -> Task {
        self.task
    }

    /// The bounds of the next step from the present energies (and, in the day-ahead task,
    /// the start energy within reach after it).
    fn step_bounds(&self) -> BoxSpace {
        let back = self.task.returns_to_start().then(|| {
            let after = SLOTS.saturating_sub(self.context.slot + 1);
            (self.fleet.start_energy_kwh(), after)
        });
        self.fleet.bounds_returning(
            &self.context.energy_kwh,
            back.as_ref().map(|(e, k)| (&e[..], *k)),
        )
    }

    /// The fleet.
    pub fn fleet(&self) -> &Fleet {
        &self.fleet
    }

    /// The series.
    pub fn series(&self) -> &Arc<Series> {
        &self.series
    }

    /// Dense bus index of each battery.
    pub fn battery_buses(&self) -> &[usize] {
        &self.buses
    }

    /// Where the day stands.
    pub fn state(&self) -> &EssContext {
        &self.context
    }

    /// The AC results of the last step.
    pub fn last_step(&self) -> Option<&AcStep> {
        self.last.as_ref()
    }

    /// Starts day `day` (an index into the series, in the pool or not) with the fleet's
    /// start energies, and returns the first observation.
    pub fn start_day(&mut self, day: usize) -> Result<Vec<f32>, EssError> {
        if day >= self.series.days.len() {
            return Err(EssError::Setup(format!(
                "day index {day} is not in the series"
            )));
        }
        self.context = EssContext {
            day,
            slot: 0,
            energy_kwh: self.fleet.start_energy_kwh(),
        };
        self.baseline = self.baseline_of(day)?;
        self.bounds = self.step_bounds();
        self.last = None;
        Ok(self.observe())
    }

    fn solve(&mut self, day: usize, slot: usize, load_mw: &[f64]) -> Result<PfSolution, EssError> {
        let base = self.pf.network().base_mva;
        let inj = Injections {
            p_pu: load_mw.iter().map(|p| -p / base).collect(),
            q_pu: vec![0.0; load_mw.len()],
        };
        self.pf
            .solve(&inj, &self.opts)
            .map_err(|source| EssError::PowerFlow {
                date: self.series.days[day].date.clone(),
                slot,
                source,
            })
    }

    /// The no-battery power flows of `day`, each warm-started from the previous slot's
    /// (the first from a flat start), so the same day always gives the same bits.
    fn baseline_of(&mut self, day: usize) -> Result<Baseline, EssError> {
        self.pf.reset();
        let series = Arc::clone(&self.series);
        let mut out = Baseline::default();
        let base = self.pf.network().base_mva;
        for (slot, load) in series.days[day].net_load_mw.iter().enumerate() {
            let sol = self.solve(day, slot, load)?;
            out.import_mw
                .push(sol.p_inj_pu[self.pf.network().slack] * base);
            out.vm_watch
                .push(self.buses.iter().map(|&b| sol.vm_pu[b]).collect());
            out.warm.push((sol.vm_pu, sol.va_rad));
        }
        Ok(out)
    }

    fn observe(&self) -> Vec<f32> {
        let c = &self.context;
        let slot = c.slot.min(SLOTS - 1);
        let day = &self.series.days[c.day];
        let mut obs = Vec::with_capacity(self.observation_dim());
        let slack = self.pf.network().slack;
        for (i, p) in day.net_load_mw[slot].iter().enumerate() {
            if i != slack {
                obs.push((p / 0.5) as f32);
            }
        }
        for (b, e) in self.fleet.batteries().iter().zip(&c.energy_kwh) {
            let soc = e / b.capacity_kwh;
            obs.push(((soc - b.soc_min) / (b.soc_max - b.soc_min)) as f32);
        }
        obs.push((day.price[slot] / 100.0) as f32);
        obs.push((c.slot as f64 / (SLOTS - 1) as f64) as f32);
        for v in &self.baseline.vm_watch[slot] {
            obs.push(((v - 1.0) / BAND) as f32);
        }
        if self.task.sees_day_prices() {
            for j in 1..=LOOKAHEAD_HOURS {
                let t = c.slot + 4 * j;
                obs.push(day.price.get(t).map_or(0.0, |p| (p / 100.0) as f32));
            }
        }
        obs
    }
}

/// The reward's penalty of the voltages `vm` (p.u.) at the battery buses:
/// `c_v Σ min(0, 0.05 − |1 − V|)`, `c_v` = [`PENALTY`] (€).
pub fn voltage_penalty(vm: impl IntoIterator<Item = f64>) -> f64 {
    PENALTY
        * vm.into_iter()
            .map(|v| (BAND - (1.0 - v).abs()).min(0.0))
            .sum::<f64>()
}

impl Environment for EssEnv {
    type Error = EssError;

    fn observation_dim(&self) -> usize {
        let prices = if self.task.sees_day_prices() {
            LOOKAHEAD_HOURS
        } else {
            0
        };
        self.pf.network().n_bus() - 1 + 2 * self.fleet.len() + 2 + prices
    }

    fn action_space(&self) -> &BoxSpace {
        &self.space
    }

    fn action_bounds(&self) -> &BoxSpace {
        &self.bounds
    }

    fn context(&self) -> &dyn Any {
        &self.context
    }

    fn reward_spec(&self) -> &RewardSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, EssError> {
        if let Some(s) = seed {
            self.rng = SeededRng::seed_from_u64(s);
            self.next_in_order = 0;
        }
        let day = match self.order {
            DayOrder::Random => self.pool[self.rng.gen_range(0..self.pool.len())],
            DayOrder::InOrder => {
                let d = self.pool[self.next_in_order % self.pool.len()];
                self.next_in_order += 1;
                d
            }
        };
        self.start_day(day)
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EssError> {
        let m = self.fleet.len();
        if action.len() != m || action.iter().any(|a| !a.is_finite()) {
            return Err(EssError::Action(action.to_vec(), m));
        }
        let (day, slot) = (self.context.day, self.context.slot);
        if slot >= SLOTS || self.baseline.warm.is_empty() {
            return Err(EssError::Setup(
                "no day is running (the last one is over, or none started): reset first".into(),
            ));
        }
        let (lo, hi) = (self.bounds.lo(), self.bounds.hi());
        let power_kw: Vec<f64> = (0..m)
            .map(|i| action[i].clamp(lo[i], hi[i]) as f64)
            .collect();
        let series = Arc::clone(&self.series);
        let d = &series.days[day];
        let mut load = d.net_load_mw[slot].clone();
        for (&b, p) in self.buses.iter().zip(&power_kw) {
            load[b] += p / 1000.0;
        }
        let (vm0, va0) = &self.baseline.warm[slot];
        self.pf
            .set_warm_start(vm0, va0)
            .map_err(|e| EssError::Setup(e.to_string()))?;
        let sol = self.solve(day, slot, &load)?;
        let net = self.pf.network();
        let import_mw = sol.p_inj_pu[net.slack] * net.base_mva;
        let import0_mw = self.baseline.import_mw[slot];
        let price = d.price[slot];
        let saving = price * DT_H * (import0_mw - import_mw);
        let voltage = voltage_penalty(self.buses.iter().map(|&b| sol.vm_pu[b]));
        self.fleet
            .step_energy(&mut self.context.energy_kwh, &power_kw);
        self.context.slot += 1;
        self.bounds = self.step_bounds();
        self.last = Some(AcStep {
            slot,
            power_kw,
            vm_pu: sol.vm_pu,
            import_mw,
            import0_mw,
            price,
        });
        let status = if self.context.slot == SLOTS {
            EpisodeStatus::Terminated
        } else {
            EpisodeStatus::Running
        };
        Ok(Step {
            obs: self.observe(),
            reward: vec![saving, voltage],
            status,
        })
    }

    fn save_state(&self, prefix: &str, ckpt: &mut Checkpoint) -> Result<(), CheckpointError> {
        let state = SavedState {
            day: self.context.day,
            slot: self.context.slot,
            energy_kwh: self.context.energy_kwh.clone(),
            next_in_order: self.next_in_order,
            rng: self.rng.clone(),
        };
        ckpt.set_meta(&format!("{prefix}.state"), &state)
    }

    fn load_state(&mut self, prefix: &str, ckpt: &Checkpoint) -> Result<(), CheckpointError> {
        let name = format!("{prefix}.state");
        let s: SavedState = ckpt.meta(&name)?;
        let invalid = |reason: String| CheckpointError::Invalid {
            name: name.clone(),
            reason,
        };
        if s.day >= self.series.days.len()
            || s.slot > SLOTS
            || s.energy_kwh.len() != self.fleet.len()
            || s.energy_kwh.iter().any(|e| !e.is_finite())
        {
            return Err(invalid("day, slot or energies out of range".into()));
        }
        let baseline = self
            .baseline_of(s.day)
            .map_err(|e| invalid(e.to_string()))?;
        self.baseline = baseline;
        self.context = EssContext {
            day: s.day,
            slot: s.slot,
            energy_kwh: s.energy_kwh,
        };
        self.bounds = self.step_bounds();
        self.next_in_order = s.next_in_order;
        self.rng = s.rng;
        self.last = None;
        Ok(())
    }
}
