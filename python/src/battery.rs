//! The battery-dispatch environment: `ess::env::EssEnv` on RL-ADN's 34-node feeder with
//! its five batteries and the MPC base, on the embedded data as `ess` runs it.

use std::sync::Arc;

use ess::data::SLOTS;
use ess::env::{DayOrder, EssEnv};
use ess::experiment::World;
use ess::policy::{Forecast, Mpc};
use ess::task::Task;
use rdrl::{BaseInput, BasePolicy, Environment, EpisodeStatus};
use serde::Deserialize;

use crate::env::{Factory, GymEnv, Info, Spec, Transition, Value};
use crate::error::message;

/// The keyword arguments of `BatteryDispatchEnv` (as JSON from the Python class).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Args {
    /// Which days reset draws from: `train`, `test` or `all`.
    days: String,
    /// `random` (uniform with replacement, seeded by reset's seed) or `in_order`.
    order: String,
    /// The MPC's forecast of the rest of the day: `training_mean` (the base of `ess`) or
    /// `perfect` (perfect foresight; a check, not a deployable base).
    forecast: String,
    /// Base actions put into every info (`mpc`).
    bases: Vec<String>,
}

/// Names of the bases.
const BASES: [&str; 1] = ["mpc"];

fn base_index(name: &str) -> Result<usize, String> {
    BASES.iter().position(|b| *b == name).ok_or_else(|| {
        format!(
            "unknown base `{name}`: expected one of {}",
            BASES.join(", ")
        )
    })
}

/// The factory: the embedded feeder and series are loaded once, here.
pub fn factory(config_json: &str) -> Result<Factory, String> {
    let args: Args = serde_json::from_str(config_json).map_err(|e| e.to_string())?;
    let info_bases = args
        .bases
        .iter()
        .map(|b| base_index(b))
        .collect::<Result<Vec<usize>, String>>()?;
    let world = Arc::new(World::embedded().map_err(|e| message(&e))?);
    let pool = match args.days.as_str() {
        "train" => world.series.train.clone(),
        "test" => world.series.test.clone(),
        "all" => (0..world.series.days.len()).collect(),
        other => return Err(format!("days `{other}`: expected train, test or all")),
    };
    let order = match args.order.as_str() {
        "random" => DayOrder::Random,
        "in_order" => DayOrder::InOrder,
        other => return Err(format!("order `{other}`: expected random or in_order")),
    };
    let forecast = match args.forecast.as_str() {
        "training_mean" => Forecast::TrainingMean,
        "perfect" => Forecast::Perfect,
        other => {
            return Err(format!(
                "forecast `{other}`: expected training_mean or perfect"
            ))
        }
    };
    let mpc = || {
        Mpc::new(
            &world.net,
            &world.fleet,
            Arc::clone(&world.series),
            forecast,
            Task::RlAdn,
        )
        .map_err(|e| message(&e))
    };
    if !info_bases.is_empty() {
        mpc()?; // a bad base fails at construction
    }
    Ok(Box::new(move |_seed| {
        let env = EssEnv::new(
            &world.net,
            Arc::clone(&world.series),
            world.fleet.clone(),
            pool.clone(),
            order,
        )
        .map_err(|e| message(&e))?;
        Ok(Box::new(Battery {
            env,
            world: Arc::clone(&world),
            forecast,
            order,
            mpc: None,
            cached: None,
            info_bases: info_bases.clone(),
            obs: Vec::new(),
        }) as Box<dyn GymEnv>)
    }))
}

/// The environment with its base.
struct Battery {
    env: EssEnv,
    world: Arc<World>,
    forecast: Forecast,
    order: DayOrder,
    /// The MPC, built on first use.
    mpc: Option<Box<Mpc>>,
    /// Its action in the current state, once computed.
    cached: Option<Vec<f32>>,
    info_bases: Vec<usize>,
    obs: Vec<f32>,
}

impl Battery {
    fn mpc_action(&mut self) -> Result<Vec<f32>, String> {
        if let Some(a) = &self.cached {
            return Ok(a.clone());
        }
        if self.mpc.is_none() {
            let w = &self.world;
            let mpc = Mpc::new(
                &w.net,
                &w.fleet,
                Arc::clone(&w.series),
                self.forecast,
                Task::RlAdn,
            )
            .map_err(|e| message(&e))?;
            self.mpc = Some(Box::new(mpc));
        }
        let mut out = vec![0.0f32; self.env.fleet().len()];
        let input = BaseInput::from_env(&self.env, &self.obs);
        self.mpc
            .as_mut()
            .ok_or("the MPC was not built")?
            .base_action(&input, &mut out)
            .map_err(|e| message(&e))?;
        self.cached = Some(out.clone());
        Ok(out)
    }

    /// Where the day stands, the state-dependent bounds, and the requested bases.
    fn state_info(&mut self, info: &mut Info) -> Result<(), String> {
        let c = self.env.state();
        info.push(("day", Value::Int(c.day as i64)));
        info.push((
            "date",
            Value::Text(self.env.series().days[c.day].date.clone()),
        ));
        info.push(("slot", Value::Int(c.slot as i64)));
        info.push(("energy_kwh", Value::Array(c.energy_kwh.clone())));
        let b = self.env.action_bounds();
        let f = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        info.push(("bounds_lo_kw", Value::Array(f(b.lo()))));
        info.push(("bounds_hi_kw", Value::Array(f(b.hi()))));
        if self.info_bases.contains(&0) && c.slot < SLOTS {
            let a = self.mpc_action()?;
            info.push((
                "base_mpc",
                Value::Array(a.iter().map(|&x| f64::from(x)).collect()),
            ));
        }
        Ok(())
    }
}

impl GymEnv for Battery {
    fn spec(&self) -> Spec {
        let space = self.env.action_space();
        let w = &self.world;
        let buses = self.env.battery_buses();
        let fleet = self.env.fleet();
        Spec {
            obs_dim: self.env.observation_dim(),
            act_lo: space.lo().to_vec(),
            act_hi: space.hi().to_vec(),
            episode_steps: Some(SLOTS),
            bases: BASES.to_vec(),
            description: vec![
                ("case", Value::Text(w.net.name.clone())),
                ("n_bus", Value::Int(w.net.n_bus() as i64)),
                (
                    "bus_numbers",
                    Value::Ints(w.net.bus_numbers.iter().map(|&b| b as i64).collect()),
                ),
                (
                    "battery_buses",
                    Value::Ints(buses.iter().map(|&i| w.net.bus_numbers[i] as i64).collect()),
                ),
                (
                    "capacity_kwh",
                    Value::Array(fleet.batteries().iter().map(|b| b.capacity_kwh).collect()),
                ),
                (
                    "power_max_kw",
                    Value::Array(fleet.batteries().iter().map(|b| b.power_max_kw).collect()),
                ),
                ("n_days", Value::Int(w.series.days.len() as i64)),
                ("n_train_days", Value::Int(w.series.train.len() as i64)),
                ("n_test_days", Value::Int(w.series.test.len() as i64)),
            ],
        }
    }

    /// Random order: the day drawn by `seed`. In order: `reset(seed=…)` starts the order
    /// again, `reset()` plays the next day.
    fn reset(&mut self, seed: u64, explicit: bool) -> Result<(Vec<f32>, Info), String> {
        let seed = (explicit || self.order == DayOrder::Random).then_some(seed);
        self.obs = self.env.reset(seed).map_err(|e| message(&e))?;
        self.cached = None;
        let mut info = Info::new();
        self.state_info(&mut info)?;
        Ok((self.obs.clone(), info))
    }

    fn step(&mut self, action: &[f32]) -> Result<Transition, String> {
        let st = self.env.step(action).map_err(|e| message(&e))?;
        let reward = self
            .env
            .reward_spec()
            .weighted(&st.reward)
            .map_err(|e| message(&e))?;
        let last = self
            .env
            .last_step()
            .ok_or("the step recorded no AC result")?;
        let mut info: Info = vec![
            ("reward_saving_eur", Value::Float(st.reward[0])),
            ("reward_voltage", Value::Float(st.reward[1])),
            ("power_kw", Value::Array(last.power_kw.clone())),
            ("import_mw", Value::Float(last.import_mw)),
            ("import0_mw", Value::Float(last.import0_mw)),
            ("price_eur_mwh", Value::Float(last.price)),
            ("vm_pu", Value::Array(last.vm_pu.clone())),
        ];
        self.obs = st.obs;
        self.cached = None;
        self.state_info(&mut info)?;
        Ok(Transition {
            obs: self.obs.clone(),
            reward,
            terminated: st.status == EpisodeStatus::Terminated,
            truncated: st.status == EpisodeStatus::Truncated,
            info,
        })
    }

    fn base_action(&mut self, name: &str) -> Result<Vec<f32>, String> {
        base_index(name)?;
        if self.env.state().slot >= SLOTS {
            return Err("the day is over: no base action after its last slot".into());
        }
        self.mpc_action()
    }

    fn state(&self) -> Info {
        let c = self.env.state();
        vec![
            ("day", Value::Int(c.day as i64)),
            (
                "date",
                Value::Text(self.env.series().days[c.day].date.clone()),
            ),
            ("slot", Value::Int(c.slot as i64)),
            ("energy_kwh", Value::Array(c.energy_kwh.clone())),
        ]
    }
}
