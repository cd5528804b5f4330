//! The grid of the paper's simulations, split into independent units of work that run in
//! parallel on one machine (`--jobs`) or spread over many (`--shard K/N`).
//!
//! Per case and seed the grid holds MBO, AMBO, DRL, RDRL (`λ = 0.5`), RDRL-E (`λ = 1`)
//! and BRDRL (`λ1 = 0.5`, `λ2 = 0.2`); with `droop`, the IEEE 1547 droop and RDRL/BRDRL on
//! it (last, so they shift no other unit between shards); with the sweep, RDRL for `λ = 0.1 … 1.0` (RDRL-E is
//! `λ = 1`) and BRDRL on each of them. A BRDRL run and the RDRL it boosts form one unit,
//! so a unit never waits on another. Model-based units come first: they also fill the
//! action cache that the residual methods read.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::config::{BaseKind, Method, RunConfig};
use super::preset::Preset;
use super::progress::StepCount;
use super::run::{run, RunContext, RunError, RunSummary};
use crate::device::Device;

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    /// Case names or paths.
    pub cases: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Settings preset.
    pub preset: Preset,
    /// Training days (`None`: the preset's).
    pub days: Option<usize>,
    /// Include the λ sweep (0.1 … 1.0) of RDRL and BRDRL.
    pub sweep: bool,
    /// Include the droop base alone and RDRL (λ = 0.5) and BRDRL (λ2 = 0.2) on it, after
    /// every other unit (so adding them moves no other unit between shards).
    pub droop: bool,
    /// A profile CSV instead of the embedded one.
    pub profile: Option<String>,
    /// Device placements for every case (`None`: the paper's, for embedded feeders only).
    pub devices: Option<Vec<Device>>,
}

/// One unit of work: runs executed in order by one worker.
#[derive(Debug, Clone, PartialEq)]
pub struct Unit {
    /// The runs; a BRDRL run's first stage is run by `run` itself when missing.
    pub runs: Vec<RunConfig>,
}

impl Unit {
    /// Environment steps the unit executes, by kind (a boost counts its first stage).
    pub fn steps(&self) -> StepCount {
        self.runs.iter().map(RunConfig::steps).sum()
    }
}

/// The λ values of the sweep.
pub fn sweep_lambdas() -> Vec<f64> {
    (1..=10).map(|k| k as f64 / 10.0).collect()
}

/// The units of a grid, model-based first, in a fixed order.
pub fn units(spec: &GridSpec) -> Vec<Unit> {
    let cfg = |case: &str, m: Method, seed: u64| RunConfig {
        profile: spec.profile.clone(),
        devices: spec.devices.clone(),
        ..spec.preset.run_config(case, m, seed, spec.days)
    };
    let lambdas = if spec.sweep {
        sweep_lambdas()
    } else {
        vec![0.5]
    };
    let mut model_based = Vec::new();
    let mut learning = Vec::new();
    for case in &spec.cases {
        for &seed in &spec.seeds {
            for m in [Method::Mbo, Method::Ambo] {
                model_based.push(Unit {
                    runs: vec![cfg(case, m, seed)],
                });
            }
            learning.push(Unit {
                runs: vec![cfg(case, Method::Drl, seed)],
            });
            if !spec.sweep {
                // RDRL-E (λ = 1) for the reduced-action-space comparison; the sweep has it.
                learning.push(Unit {
                    runs: vec![cfg(
                        case,
                        Method::Rdrl {
                            lambda: 1.0,
                            base: BaseKind::Ambo,
                        },
                        seed,
                    )],
                });
            }
            for &lambda in &lambdas {
                let boost = Method::Brdrl {
                    lambda1: lambda,
                    lambda2: 0.2,
                    base: BaseKind::Ambo,
                };
                learning.push(Unit {
                    runs: vec![cfg(case, boost, seed)],
                });
            }
        }
    }
    model_based.extend(learning);
    if spec.droop {
        for case in &spec.cases {
            for &seed in &spec.seeds {
                let boost = Method::Brdrl {
                    lambda1: 0.5,
                    lambda2: 0.2,
                    base: BaseKind::Droop,
                };
                model_based.push(Unit {
                    runs: vec![cfg(case, Method::Droop, seed)],
                });
                model_based.push(Unit {
                    runs: vec![cfg(case, boost, seed)],
                });
            }
        }
    }
    // A case or seed named twice gives the same runs twice: keep the first of each.
    let mut units = Vec::with_capacity(model_based.len());
    for u in model_based {
        if !units.contains(&u) {
            units.push(u);
        }
    }
    units
}

/// Parses `K/N` (1 ≤ K ≤ N).
pub fn parse_shard(text: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard expects K/N with 1 <= K <= N, got `{text}`");
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// The units of shard `k` of `n` (1-based): every `n`-th unit starting at `k − 1`, so
/// shards get a similar mix of model-based and learning work.
pub fn shard(units: Vec<Unit>, k: usize, n: usize) -> Vec<Unit> {
    units
        .into_iter()
        .enumerate()
        .filter(|(i, _)| i % n == k - 1)
        .map(|(_, u)| u)
        .collect()
}

/// The index of the first unit that learns (`units.len()` if none): [`execute`] runs the
/// units before it, then those from it on.
pub fn first_learning_unit(units: &[Unit]) -> usize {
    units
        .iter()
        .position(|u| u.runs.iter().any(|r| r.method.learns()))
        .unwrap_or(units.len())
}

/// Runs `units` on `jobs` worker threads; model-based units finish before learning units
/// start, so the action cache is filled once. Returns every summary, and every failure
/// (the other units go on).
pub fn execute(
    units: &[Unit],
    jobs: usize,
    ctx: &RunContext<'_>,
) -> (Vec<RunSummary>, Vec<RunError>) {
    let split = first_learning_unit(units);
    let summaries = Mutex::new(Vec::new());
    let errors = Mutex::new(Vec::new());
    for phase in [&units[..split], &units[split..]] {
        let next = AtomicUsize::new(0);
        std::thread::scope(|scope| {
            for _ in 0..jobs.max(1).min(phase.len().max(1)) {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(unit) = phase.get(i) else { break };
                    for cfg in &unit.runs {
                        match run(cfg, ctx) {
                            Ok(s) => summaries.lock().unwrap_or_else(|e| e.into_inner()).push(s),
                            Err(e) => {
                                errors.lock().unwrap_or_else(|e| e.into_inner()).push(e);
                                break;
                            }
                        }
                    }
                });
            }
        });
    }
    (
        summaries.into_inner().unwrap_or_else(|e| e.into_inner()),
        errors.into_inner().unwrap_or_else(|e| e.into_inner()),
    )
}
