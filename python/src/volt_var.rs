//! The Volt-Var environment: `vvc::environment::VvcEnv` with its MBO, AMBO and droop
//! bases, set up from the same inputs and defaults as `vvc train`.

use std::sync::Arc;

use rdrl::{BaseInput, BasePolicy, Environment};
use serde::Deserialize;
use vvc::device::parse_devices;
use vvc::environment::{DroopBase, ModelBase, VoltVarCurve, VvcEnv};
use vvc::experiment::{Method, RunConfig, RunError, RunInputs};
use vvc::profile::ScenarioConfig;

use crate::env::{Factory, GymEnv, Info, Spec, Transition, Value};
use crate::error::message;

/// The keyword arguments of `VoltVarEnv` (as JSON from the Python class).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Args {
    /// Embedded case name or MATPOWER file.
    case: String,
    /// First day of the profile.
    first_day: usize,
    /// Days in one episode.
    days: usize,
    /// A devices file (TOML or JSON), as `vvc --devices`.
    devices: Option<String>,
    /// Devices given inline: the JSON text of a list.
    devices_json: Option<String>,
    /// A profile CSV, as `vvc --profile`.
    profile: Option<String>,
    /// Weight of the violation component.
    c_v: Option<f64>,
    /// AMBO's factor on r and x.
    rx_scale: Option<f64>,
    /// Scenario noise (with `gen_scale_mw`; both or neither).
    noise: Option<f64>,
    /// IB-ER output scale, MW.
    gen_scale_mw: Option<f64>,
    /// Base actions put into every info (`mbo`, `ambo`, `droop`).
    bases: Vec<String>,
    /// The droop's curve voltages (with `droop_q_per_s`).
    droop_v_pu: Option<[f64; 4]>,
    /// The droop's reactive powers per rating.
    droop_q_per_s: Option<[f64; 4]>,
}

/// Names of the bases, in the order of [`VoltVar::bases`].
const BASES: [&str; 3] = ["mbo", "ambo", "droop"];

fn base_index(name: &str) -> Result<usize, String> {
    BASES.iter().position(|b| *b == name).ok_or_else(|| {
        format!(
            "unknown base `{name}`: expected one of {}",
            BASES.join(", ")
        )
    })
}

/// The message of a run error without the run's name (which the runner makes up from
/// the configuration and a Python user never chose).
fn run_message(e: RunError) -> String {
    match e {
        RunError::Config { message, .. } | RunError::Setup { message, .. } => message,
        other => message(&other),
    }
}

/// The factory of a configuration: the inputs are loaded and checked once, here.
pub fn factory(config_json: &str) -> Result<Factory, String> {
    let args: Args = serde_json::from_str(config_json).map_err(|e| e.to_string())?;
    let info_bases = args
        .bases
        .iter()
        .map(|b| base_index(b))
        .collect::<Result<Vec<usize>, String>>()?;
    let mut cfg = RunConfig::paper(&args.case, Method::Mbo, 0, args.days);
    cfg.env.first_day = args.first_day;
    cfg.env.scenario = match (args.noise, args.gen_scale_mw) {
        (None, None) => None,
        (Some(noise), Some(scale)) => Some(ScenarioConfig::new(noise, scale)?),
        _ => return Err("noise and gen_scale_mw go together: give both or neither".into()),
    };
    if let Some(c_v) = args.c_v {
        cfg.opf.c_v = c_v;
    }
    cfg.opf.rx_scale = args.rx_scale;
    cfg.profile = args.profile.clone();
    cfg.devices = match (&args.devices, &args.devices_json) {
        (Some(path), None) => {
            Some(vvc::device::load_devices(std::path::Path::new(path)).map_err(|e| message(&e))?)
        }
        (None, Some(text)) => {
            Some(parse_devices(text, "the devices argument", false).map_err(|e| message(&e))?)
        }
        (None, None) => None,
        (Some(_), Some(_)) => return Err("devices given twice".into()),
    };
    let curve = match (args.droop_v_pu, args.droop_q_per_s) {
        (None, None) => None,
        (Some(v_pu), Some(q_per_s)) => {
            let c = VoltVarCurve { v_pu, q_per_s };
            c.validate()?;
            Some(c)
        }
        _ => return Err("droop_v_pu and droop_q_per_s go together: give both or neither".into()),
    };
    let inputs = Arc::new(RunInputs::load(&cfg).map_err(run_message)?);
    // The bases are built now, so that a bad one fails at construction.
    for &b in &info_bases {
        build_base(&inputs, b, curve)?;
    }
    Ok(Box::new(move |seed| {
        let mut env = inputs.env().map_err(|e| message(&e))?;
        env.reset(Some(seed)).map_err(|e| message(&e))?;
        let space = env.action_space();
        let (lo, hi) = (space.lo().to_vec(), space.hi().to_vec());
        let mut bases: [Option<Base>; 3] = [None, None, None];
        for &b in &info_bases {
            bases[b] = Some(build_base(&inputs, b, curve)?);
        }
        Ok(Box::new(VoltVar {
            env,
            inputs: Arc::clone(&inputs),
            curve,
            obs: Vec::new(),
            lo,
            hi,
            info_bases: info_bases.clone(),
            bases,
            cached: [None, None, None],
        }) as Box<dyn GymEnv>)
    }))
}

/// A base policy of the environment.
enum Base {
    Model(Box<ModelBase>),
    Droop(DroopBase),
}

fn build_base(
    inputs: &RunInputs,
    index: usize,
    curve: Option<VoltVarCurve>,
) -> Result<Base, String> {
    Ok(match BASES[index] {
        "mbo" | "ambo" => {
            let method = if index == 0 {
                Method::Mbo
            } else {
                Method::Ambo
            };
            let policy = inputs.model_based_policy(method).map_err(run_message)?;
            Base::Model(Box::new(ModelBase::new(policy, None)))
        }
        _ => Base::Droop(inputs.droop_base(curve).map_err(run_message)?),
    })
}

/// The environment with its bases.
struct VoltVar {
    env: VvcEnv,
    inputs: Arc<RunInputs>,
    curve: Option<VoltVarCurve>,
    /// The current observation.
    obs: Vec<f32>,
    lo: Vec<f32>,
    hi: Vec<f32>,
    /// Bases whose actions go into every info.
    info_bases: Vec<usize>,
    /// Built bases (on first use).
    bases: [Option<Base>; 3],
    /// Base actions of the current state, once computed.
    cached: [Option<Vec<f32>>; 3],
}

impl VoltVar {
    fn base(&mut self, index: usize) -> Result<Vec<f32>, String> {
        if let Some(a) = &self.cached[index] {
            return Ok(a.clone());
        }
        if self.bases[index].is_none() {
            self.bases[index] = Some(build_base(&self.inputs, index, self.curve)?);
        }
        let mut out = vec![0.0f32; self.lo.len()];
        let input = BaseInput::from_env(&self.env, &self.obs);
        match self.bases[index].as_mut().ok_or("the base was not built")? {
            Base::Model(b) => b.base_action(&input, &mut out).map_err(|e| message(&e))?,
            Base::Droop(b) => b.base_action(&input, &mut out).map_err(|e| message(&e))?,
        }
        self.cached[index] = Some(out.clone());
        Ok(out)
    }

    /// The info entries every state has: where it is, and the requested base actions.
    fn state_info(&mut self, info: &mut Info) -> Result<(), String> {
        let c = self.env.current();
        info.push(("seed", Value::Int(c.seed as i64)));
        info.push(("profile_step", Value::Int(c.step as i64)));
        for k in self.info_bases.clone() {
            let a = self.base(k)?;
            let key = match k {
                0 => "base_mbo",
                1 => "base_ambo",
                _ => "base_droop",
            };
            info.push((key, Value::Array(a.iter().map(|&x| f64::from(x)).collect())));
        }
        Ok(())
    }
}

impl GymEnv for VoltVar {
    fn spec(&self) -> Spec {
        let net = &self.inputs.net;
        let devices = &self.inputs.devices;
        let opf = &self.inputs.resolved.opf;
        let ints = |v: Vec<usize>| Value::Ints(v.into_iter().map(|x| x as i64).collect());
        Spec {
            obs_dim: self.env.observation_dim(),
            act_lo: self.lo.clone(),
            act_hi: self.hi.clone(),
            episode_steps: Some(self.env.episode_steps()),
            bases: BASES.to_vec(),
            description: vec![
                ("case", Value::Text(net.name.clone())),
                ("n_bus", Value::Int(net.n_bus() as i64)),
                ("bus_numbers", ints(net.bus_numbers.clone())),
                ("device_buses", ints(devices.bus_numbers())),
                (
                    "device_kinds",
                    Value::Text(
                        devices
                            .devices()
                            .iter()
                            .map(|d| format!("{:?}", d.kind))
                            .collect::<Vec<_>>()
                            .join(","),
                    ),
                ),
                ("base_mva", Value::Float(net.base_mva)),
                ("c_v", Value::Float(opf.c_v)),
                ("v_min", Value::Float(opf.v_min)),
                ("v_max", Value::Float(opf.v_max)),
                ("rx_scale", Value::Float(opf.rx_scale.unwrap_or(f64::NAN))),
                (
                    "first_day",
                    Value::Int(self.inputs.resolved.env.first_day as i64),
                ),
                ("days", Value::Int(self.inputs.resolved.env.days as i64)),
            ],
        }
    }

    fn reset(&mut self, seed: u64, _explicit: bool) -> Result<(Vec<f32>, Info), String> {
        self.env.forget_warm_start();
        self.obs = self.env.reset(Some(seed)).map_err(|e| message(&e))?;
        self.cached = [None, None, None];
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
        let ev = *self
            .env
            .last_evaluation()
            .ok_or("the step evaluated no action")?;
        let executed: Vec<f64> = action
            .iter()
            .zip(self.lo.iter().zip(&self.hi))
            .map(|(a, (l, h))| f64::from(a.clamp(*l, *h)))
            .collect();
        let mut info: Info = vec![
            ("reward_loss", Value::Float(st.reward[0])),
            ("reward_violation", Value::Float(st.reward[1])),
            ("loss_kw", Value::Float(ev.loss_kw)),
            ("violation", Value::Float(ev.violation)),
            ("vmin_pu", Value::Float(ev.vmin_pu)),
            ("vmax_pu", Value::Float(ev.vmax_pu)),
            ("vm_pu", Value::Array(self.env.last_voltages().to_vec())),
            ("q_mvar", Value::Array(executed)),
        ];
        self.obs = st.obs;
        self.cached = [None, None, None];
        self.state_info(&mut info)?;
        Ok(Transition {
            obs: self.obs.clone(),
            reward,
            terminated: false,
            truncated: st.status == rdrl::EpisodeStatus::Truncated,
            info,
        })
    }

    fn base_action(&mut self, name: &str) -> Result<Vec<f32>, String> {
        let k = base_index(name)?;
        self.base(k)
    }

    fn state(&self) -> Info {
        let c = self.env.current();
        vec![
            ("seed", Value::Int(c.seed as i64)),
            ("profile_step", Value::Int(c.step as i64)),
            (
                "load_multiplier",
                Value::Array(c.scenario.load_multiplier.clone()),
            ),
            ("der_p_mw", Value::Array(c.scenario.der_p_mw.clone())),
        ]
    }
}
