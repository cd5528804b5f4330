//! The generic environment machinery: the [`GymEnv`] trait every kind implements, the
//! seed sequence of `reset(seed=None)`, and the two Python classes that drive any kind.

use std::sync::Mutex;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use crate::error::err;

/// One value of an `info` dict (or of a description).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// An integer (a step, a seed, a bus number).
    Int(i64),
    /// A number.
    Float(f64),
    /// A vector of numbers (a NumPy `float64` array).
    Array(Vec<f64>),
    /// A vector of integers (a NumPy `int64` array).
    Ints(Vec<i64>),
    /// A text.
    Text(String),
}

/// An `info` dict: names and values, in order.
pub type Info = Vec<(&'static str, Value)>;

/// What one step returns.
pub struct Transition {
    /// The next observation.
    pub obs: Vec<f32>,
    /// The scalar reward.
    pub reward: f64,
    /// Whether a terminal state was reached (gymnasium's `terminated`).
    pub terminated: bool,
    /// Whether the episode was cut off by its time limit (gymnasium's `truncated`).
    pub truncated: bool,
    /// The step's info.
    pub info: Info,
}

/// The shape of an environment, read once by the Python classes.
pub struct Spec {
    /// Observation length.
    pub obs_dim: usize,
    /// Action lower bounds.
    pub act_lo: Vec<f32>,
    /// Action upper bounds.
    pub act_hi: Vec<f32>,
    /// Steps of one episode, if fixed.
    pub episode_steps: Option<usize>,
    /// Names of the base policies `base_action` accepts.
    pub bases: Vec<&'static str>,
    /// Static facts (bus numbers, device buses, reward weights …) for `description`.
    pub description: Info,
}

/// An environment the Python package can drive: implement this and add a line to
/// [`factory`].
pub trait GymEnv: Send {
    /// The spaces and static facts.
    fn spec(&self) -> Spec;
    /// Starts an episode with scenario seed `seed`; returns the observation and info. The
    /// result must depend on `seed` alone, not on earlier episodes. `explicit` says
    /// whether the caller chose the seed (`reset(seed=…)`) or it was drawn
    /// (`reset()`), for an environment whose episodes follow an order.
    fn reset(&mut self, seed: u64, explicit: bool) -> Result<(Vec<f32>, Info), String>;
    /// One step with `action` (clipped to the bounds; wrong length or non-finite values
    /// are errors).
    fn step(&mut self, action: &[f32]) -> Result<Transition, String>;
    /// The action base policy `name` takes in the current state.
    fn base_action(&mut self, name: &str) -> Result<Vec<f32>, String>;
    /// What the current state is made of (its scenario), for inspection.
    fn state(&self) -> Info;
}

/// Builds environments of one kind and configuration; the argument is the default seed.
pub type Factory = Box<dyn Fn(u64) -> Result<Box<dyn GymEnv>, String> + Send + Sync>;

/// The kinds of environment, as the Python classes name them.
pub const KINDS: [&str; 2] = ["volt_var", "battery"];

/// The factory of `kind` for the configuration `config_json` (a JSON object of the Python
/// class's keyword arguments; unknown keys are errors).
pub fn factory(kind: &str, config_json: &str) -> Result<Factory, String> {
    match kind {
        "volt_var" => crate::volt_var::factory(config_json),
        "battery" => crate::battery::factory(config_json),
        other => Err(format!(
            "unknown environment kind `{other}`; known: {}",
            KINDS.join(", ")
        )),
    }
}

/// `splitmix64`: the next scenario seed of a `reset(seed=None)`.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One environment with its episode bookkeeping; the same code serves the single and the
/// vector class, so a vector of N is N single environments exactly.
struct Slot {
    env: Box<dyn GymEnv>,
    /// The scenario seed of the current (or, before the first reset, the first) episode.
    seed: u64,
    /// Whether an episode has started.
    started: bool,
    /// Whether the current episode has ended (terminated or truncated).
    ended: bool,
    /// Whether the vector form resets this environment at its next step (`NextStep`).
    pending: bool,
}

impl Slot {
    fn new(env: Box<dyn GymEnv>, seed: u64) -> Slot {
        Slot {
            env,
            seed,
            started: false,
            ended: false,
            pending: false,
        }
    }

    /// `reset(seed)`: that seed; `reset(None)`: the constructor's seed for the first
    /// episode, then a seed drawn (splitmix64) from the last one.
    fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Info), String> {
        self.seed = match seed {
            Some(s) => s,
            None if self.started => splitmix64(self.seed),
            None => self.seed,
        };
        let out = self.env.reset(self.seed, seed.is_some())?;
        self.started = true;
        self.ended = false;
        self.pending = false;
        Ok(out)
    }

    fn step(&mut self, action: &[f32]) -> Result<Transition, String> {
        if !self.started {
            return Err("step() before reset(): call reset() first".into());
        }
        if self.ended {
            return Err("the episode has ended (terminated or truncated): call reset()".into());
        }
        let t = self.env.step(action)?;
        self.ended = t.terminated || t.truncated;
        Ok(t)
    }
}

fn value_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Int(i) => i.into_pyobject(py)?.into_any(),
        Value::Float(x) => x.into_pyobject(py)?.into_any(),
        Value::Array(a) => a.clone().into_pyarray(py).into_any(),
        Value::Ints(a) => a.clone().into_pyarray(py).into_any(),
        Value::Text(s) => s.into_pyobject(py)?.into_any(),
    })
}

/// An info as a Python dict (arrays as NumPy arrays).
pub fn info_to_py<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in info {
        d.set_item(*k, value_to_py(py, v)?)?;
    }
    Ok(d)
}

/// The infos of N environments in gymnasium's vector form: each key an array over the
/// environments (`(N,)` or `(N, k)`, zero where an environment has no such entry) and
/// `_key` a boolean mask of the environments that have it.
fn stack_infos<'py>(py: Python<'py>, infos: &[Option<&Info>]) -> PyResult<Bound<'py, PyDict>> {
    let n = infos.len();
    let mut keys: Vec<&'static str> = Vec::new();
    for info in infos.iter().flatten() {
        for (k, _) in info.iter() {
            if !keys.contains(k) {
                keys.push(k);
            }
        }
    }
    let d = PyDict::new(py);
    for key in keys {
        let values: Vec<Option<&Value>> = infos
            .iter()
            .map(|i| i.and_then(|i| i.iter().find(|(k, _)| *k == key).map(|(_, v)| v)))
            .collect();
        let mask: Vec<bool> = values.iter().map(Option::is_some).collect();
        let first = values.iter().flatten().next().copied();
        let array = match first {
            Some(Value::Int(_)) => values
                .iter()
                .map(|v| match v {
                    Some(Value::Int(i)) => *i,
                    _ => 0,
                })
                .collect::<Vec<i64>>()
                .into_pyarray(py)
                .into_any(),
            Some(Value::Float(_)) => values
                .iter()
                .map(|v| match v {
                    Some(Value::Float(x)) => *x,
                    _ => 0.0,
                })
                .collect::<Vec<f64>>()
                .into_pyarray(py)
                .into_any(),
            Some(Value::Array(a)) => {
                let k = a.len();
                let mut m = Array2::<f64>::zeros((n, k));
                for (i, v) in values.iter().enumerate() {
                    if let Some(Value::Array(a)) = v {
                        if a.len() == k {
                            m.row_mut(i).iter_mut().zip(a).for_each(|(o, x)| *o = *x);
                        }
                    }
                }
                m.into_pyarray(py).into_any()
            }
            Some(Value::Ints(a)) => {
                let k = a.len();
                let mut m = Array2::<i64>::zeros((n, k));
                for (i, v) in values.iter().enumerate() {
                    if let Some(Value::Ints(a)) = v {
                        if a.len() == k {
                            m.row_mut(i).iter_mut().zip(a).for_each(|(o, x)| *o = *x);
                        }
                    }
                }
                m.into_pyarray(py).into_any()
            }
            Some(Value::Text(_)) => {
                let list = PyList::empty(py);
                for v in &values {
                    match v {
                        Some(Value::Text(s)) => list.append(s)?,
                        _ => list.append(py.None())?,
                    }
                }
                list.into_any()
            }
            None => continue,
        };
        d.set_item(key, array)?;
        d.set_item(format!("_{key}"), mask.into_pyarray(py))?;
    }
    Ok(d)
}

/// The spec as a Python dict.
fn spec_to_py<'py>(py: Python<'py>, spec: &Spec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("obs_dim", spec.obs_dim)?;
    d.set_item("act_lo", spec.act_lo.clone().into_pyarray(py))?;
    d.set_item("act_hi", spec.act_hi.clone().into_pyarray(py))?;
    d.set_item("episode_steps", spec.episode_steps)?;
    d.set_item("bases", spec.bases.clone())?;
    d.set_item("description", info_to_py(py, &spec.description)?)?;
    Ok(d)
}

/// An action array as a vector (any layout).
fn action_vec(a: &PyReadonlyArray1<'_, f32>) -> Vec<f32> {
    match a.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => a.as_array().iter().copied().collect(),
    }
}

/// One environment of any kind: `CoreEnv(kind, config_json, seed)`.
#[pyclass(module = "rdrl_grid._core")]
pub struct CoreEnv {
    slot: Mutex<Slot>,
    spec: Spec,
}

impl CoreEnv {
    fn with_slot<T>(&self, f: impl FnOnce(&mut Slot) -> Result<T, String>) -> PyResult<T> {
        let mut slot = self
            .slot
            .lock()
            .map_err(|_| err("the environment is unusable: a thread panicked in it"))?;
        f(&mut slot).map_err(err)
    }
}

#[pymethods]
impl CoreEnv {
    #[new]
    fn new(kind: &str, config_json: &str, seed: u64) -> PyResult<CoreEnv> {
        let make = factory(kind, config_json).map_err(err)?;
        let env = make(seed).map_err(err)?;
        let spec = env.spec();
        Ok(CoreEnv {
            slot: Mutex::new(Slot::new(env, seed)),
            spec,
        })
    }

    /// The spaces and static facts: `obs_dim`, `act_lo`, `act_hi`, `episode_steps`,
    /// `bases`, `description`.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_to_py(py, &self.spec)
    }

    /// `(obs, info)` of a new episode with scenario seed `seed` (`None`: see the module).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let (obs, info) = py.detach(|| self.with_slot(|s| s.reset(seed)))?;
        Ok((obs.into_pyarray(py), info_to_py(py, &info)?))
    }

    /// `(obs, reward, terminated, truncated, info)` of one step.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let action = action_vec(&action);
        let t = py.detach(|| self.with_slot(|s| s.step(&action)))?;
        Ok((
            t.obs.into_pyarray(py),
            t.reward,
            t.terminated,
            t.truncated,
            info_to_py(py, &t.info)?,
        ))
    }

    /// The action of base policy `name` in the current state.
    fn base_action<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let a = py.detach(|| {
            self.with_slot(|s| {
                if !s.started {
                    return Err("base_action() before reset(): call reset() first".into());
                }
                s.env.base_action(name)
            })
        })?;
        Ok(a.into_pyarray(py))
    }

    /// The current state's make-up (its scenario).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let info = self.with_slot(|s| Ok(s.env.state()))?;
        info_to_py(py, &info)
    }
}

/// How a vector environment restarts finished episodes (gymnasium's `AutoresetMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Autoreset {
    /// The step after the last one resets (its action is ignored; reward 0).
    NextStep,
    /// The last step resets at once; its observation and info go to `final_obs` /
    /// `final_info`.
    SameStep,
    /// No automatic reset: `reset(options={"reset_mask": …})` restarts chosen ones.
    Disabled,
}

/// What a vector step computed for one environment.
struct Outcome {
    obs: Vec<f32>,
    reward: f64,
    terminated: bool,
    truncated: bool,
    info: Info,
    /// Under `SameStep`, the last observation and info of an episode that just ended.
    last: Option<(Vec<f32>, Info)>,
}

/// N environments of one kind stepped together on Rust threads with the GIL released:
/// `CoreVectorEnv(kind, config_json, seeds, autoreset, threads)`; environment `i`
/// is built as `CoreEnv(kind, config_json, seeds[i])` would be.
#[pyclass(module = "rdrl_grid._core")]
pub struct CoreVectorEnv {
    slots: Mutex<Vec<Slot>>,
    /// How many.
    n: usize,
    spec: Spec,
    mode: Autoreset,
    pool: Option<rayon::ThreadPool>,
}

impl CoreVectorEnv {
    fn run<T: Send>(
        &self,
        f: impl Fn(usize, &mut Slot) -> Result<T, String> + Sync,
    ) -> PyResult<Vec<T>> {
        let mut slots = self
            .slots
            .lock()
            .map_err(|_| err("the environments are unusable: a thread panicked in one"))?;
        let work = |slots: &mut Vec<Slot>| -> Vec<Result<T, String>> {
            slots
                .par_iter_mut()
                .enumerate()
                .map(|(i, s)| f(i, s).map_err(|e| format!("environment {i}: {e}")))
                .collect()
        };
        let slots: &mut Vec<Slot> = &mut slots;
        let results = match &self.pool {
            Some(pool) => pool.install(|| work(slots)),
            None => slots
                .iter_mut()
                .enumerate()
                .map(|(i, s)| f(i, s).map_err(|e| format!("environment {i}: {e}")))
                .collect(),
        };
        results
            .into_iter()
            .collect::<Result<Vec<T>, String>>()
            .map_err(err)
    }
}

/// Most environments one vector environment holds (the Python side's `MAX_NUM_ENVS`).
const MAX_NUM_ENVS: usize = 4096;
/// Most threads one vector environment starts (the Python side's `MAX_NUM_THREADS`).
const MAX_NUM_THREADS: usize = 256;

#[pymethods]
impl CoreVectorEnv {
    #[new]
    fn new(
        kind: &str,
        config_json: &str,
        seeds: Vec<u64>,
        autoreset: &str,
        threads: usize,
    ) -> PyResult<CoreVectorEnv> {
        if !(1..=MAX_NUM_ENVS).contains(&seeds.len()) {
            return Err(err(format!(
                "num_envs must be an integer in 1..={MAX_NUM_ENVS}, got {}",
                seeds.len()
            )));
        }
        if !(1..=MAX_NUM_THREADS).contains(&threads) {
            return Err(err(format!(
                "num_threads must be an integer in 1..={MAX_NUM_THREADS}, got {threads}"
            )));
        }
        let mode = match autoreset {
            "next_step" => Autoreset::NextStep,
            "same_step" => Autoreset::SameStep,
            "disabled" => Autoreset::Disabled,
            other => {
                return Err(err(format!(
                    "autoreset mode `{other}`: expected next_step, same_step or disabled"
                )))
            }
        };
        let make = factory(kind, config_json).map_err(err)?;
        let slots = seeds
            .iter()
            .map(|&s| make(s).map(|e| Slot::new(e, s)))
            .collect::<Result<Vec<Slot>, String>>()
            .map_err(err)?;
        let spec = slots[0].env.spec();
        let threads = threads.min(slots.len());
        let pool = if threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("rdrl-grid-{i}"))
                    .build()
                    .map_err(|e| err(format!("cannot start {threads} threads: {e}")))?,
            )
        } else {
            None
        };
        Ok(CoreVectorEnv {
            n: slots.len(),
            slots: Mutex::new(slots),
            spec,
            mode,
            pool,
        })
    }

    /// The spaces and static facts of one environment.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_to_py(py, &self.spec)
    }

    /// Resets every environment (or those where `mask` is set) with `seeds[i]` for
    /// environment `i` (`None`: the constructor's seed first, then one drawn from the
    /// last); returns `(obs (N, d), infos)`. The rows of environments left out by `mask`
    /// are zero (the Python class fills in their last observations).
    #[pyo3(signature = (seeds, mask=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<(Bound<'py, numpy::PyArray2<f32>>, Bound<'py, PyDict>)> {
        let n = self.n;
        if seeds.len() != n || mask.as_ref().is_some_and(|m| m.len() != n) {
            return Err(err(format!(
                "reset: {} seeds and {} mask entries for {n} environments",
                seeds.len(),
                mask.as_ref().map_or(n, Vec::len)
            )));
        }
        let mask_ref = &mask;
        let seeds_ref = &seeds;
        let out = py.detach(|| {
            self.run(|i, s| {
                if mask_ref.as_ref().is_some_and(|m| !m[i]) {
                    return Ok(None);
                }
                s.reset(seeds_ref[i]).map(Some)
            })
        })?;
        let d = self.spec.obs_dim;
        let mut obs = Array2::<f32>::zeros((n, d));
        for (i, o) in out.iter().enumerate() {
            if let Some((x, _)) = o {
                obs.row_mut(i).iter_mut().zip(x).for_each(|(a, b)| *a = *b);
            }
        }
        let infos: Vec<Option<&Info>> = out.iter().map(|o| o.as_ref().map(|(_, i)| i)).collect();
        Ok((obs.into_pyarray(py), stack_infos(py, &infos)?))
    }

    /// One step of every environment with `actions` (N, m): `(obs, rewards, terminations,
    /// truncations, infos, final)`, where `final` is `None` or, under `same_step`,
    /// `(mask, final_obs (N, d), final_infos)` of the episodes that just ended.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let n = self.n;
        let m = self.spec.act_lo.len();
        let view = actions.as_array();
        let shape = view.shape();
        if shape != [n, m] {
            return Err(err(format!(
                "actions of shape {shape:?} for {n} environments of {m} actions: expected ({n}, {m})"
            )));
        }
        let flat: Vec<f32> = view.iter().copied().collect();
        let mode = self.mode;
        let flat_ref = &flat;
        let out = py.detach(|| {
            self.run(|i, s| {
                if s.pending {
                    let (obs, info) = s.reset(None)?;
                    return Ok(Outcome {
                        obs,
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                        info,
                        last: None,
                    });
                }
                let t = s.step(&flat_ref[i * m..(i + 1) * m])?;
                let done = t.terminated || t.truncated;
                s.pending = mode == Autoreset::NextStep && done;
                if mode == Autoreset::SameStep && done {
                    let (obs, info) = s.reset(None)?;
                    return Ok(Outcome {
                        obs,
                        reward: t.reward,
                        terminated: t.terminated,
                        truncated: t.truncated,
                        info,
                        last: Some((t.obs, t.info)),
                    });
                }
                Ok(Outcome {
                    obs: t.obs,
                    reward: t.reward,
                    terminated: t.terminated,
                    truncated: t.truncated,
                    info: t.info,
                    last: None,
                })
            })
        })?;
        let d = self.spec.obs_dim;
        let mut obs = Array2::<f32>::zeros((n, d));
        for (i, o) in out.iter().enumerate() {
            obs.row_mut(i)
                .iter_mut()
                .zip(&o.obs)
                .for_each(|(a, b)| *a = *b);
        }
        let rewards: Vec<f64> = out.iter().map(|o| o.reward).collect();
        let terms: Vec<bool> = out.iter().map(|o| o.terminated).collect();
        let truncs: Vec<bool> = out.iter().map(|o| o.truncated).collect();
        let infos: Vec<Option<&Info>> = out.iter().map(|o| Some(&o.info)).collect();
        let last = if out.iter().any(|o| o.last.is_some()) {
            let mask: Vec<bool> = out.iter().map(|o| o.last.is_some()).collect();
            let mut fobs = Array2::<f32>::zeros((n, d));
            for (i, o) in out.iter().enumerate() {
                if let Some((x, _)) = &o.last {
                    fobs.row_mut(i).iter_mut().zip(x).for_each(|(a, b)| *a = *b);
                }
            }
            let finfos: Vec<Option<&Info>> = out
                .iter()
                .map(|o| o.last.as_ref().map(|(_, i)| i))
                .collect();
            (
                mask.into_pyarray(py),
                fobs.into_pyarray(py),
                stack_infos(py, &finfos)?,
            )
                .into_pyobject(py)?
                .into_any()
        } else {
            py.None().into_bound(py)
        };
        (
            obs.into_pyarray(py),
            rewards.into_pyarray(py),
            terms.into_pyarray(py),
            truncs.into_pyarray(py),
            stack_infos(py, &infos)?,
            last,
        )
            .into_pyobject(py)
    }

    /// The actions `(N, m)` of base policy `name` in every environment's current state.
    fn base_actions<'py>(
        &self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
        let n = self.n;
        let m = self.spec.act_lo.len();
        let out = py.detach(|| {
            self.run(|_, s| {
                if !s.started {
                    return Err("base_actions() before reset(): call reset() first".into());
                }
                s.env.base_action(name)
            })
        })?;
        let mut a = Array2::<f32>::zeros((n, m));
        for (i, o) in out.iter().enumerate() {
            a.row_mut(i).iter_mut().zip(o).for_each(|(x, y)| *x = *y);
        }
        Ok(a.into_pyarray(py))
    }

    /// The make-up of environment `index`'s current state.
    fn state<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let slots = self
            .slots
            .lock()
            .map_err(|_| err("the environments are unusable: a thread panicked in one"))?;
        let slot = slots
            .get(index)
            .ok_or_else(|| err(format!("no environment {index} of {}", slots.len())))?;
        info_to_py(py, &slot.env.state())
    }
}
