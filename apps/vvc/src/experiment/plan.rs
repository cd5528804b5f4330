//! What is left of a grid in an output directory, and what it will cost: every run that
//! [`execute`](super::grid::execute) would run, where it stands (finished, resumable from
//! its checkpoint, in conflict, to do), and the wall time still needed, priced by the
//! finished runs beside it. Reads, never writes: point it at a grid's `--out` or at the
//! committed results.

use std::path::Path;

use super::config::RunConfig;
use super::grid::{first_learning_unit, Unit};
use super::progress::StepCount;
use super::run::{run_state, stage_state, RunError, RunState, RunSummary};

/// A run of a grid and where it stands.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The run.
    pub cfg: RunConfig,
    /// Where it stands in the output directory.
    pub state: RunState,
    /// The index of the unit that runs it (a first stage: the boost's unit).
    pub unit: usize,
}

impl Planned {
    /// The run's own environment steps still to run, by kind (none when it finished or
    /// is in conflict).
    pub fn steps_left(&self) -> StepCount {
        let all = self.cfg.own_steps();
        match self.state {
            RunState::Finished(_) | RunState::Conflict { .. } => StepCount::default(),
            RunState::ToDo | RunState::Corrupt { .. } | RunState::StageMissing(_) => all,
            RunState::Resumable { steps } => {
                let done = StepCount::first(steps, self.cfg.updates_after());
                StepCount {
                    plain: all.plain.saturating_sub(done.plain),
                    learning: all.learning.saturating_sub(done.learning),
                }
            }
        }
    }
}

/// Every run that executing `units` runs, in order — a boost's first stage before the
/// boost when the boost is resumable or to do (a finished boost does not need it, one in
/// conflict is refused first), each configuration once — with where it stands in
/// `out_dir`. Stops at the first run whose state cannot be read (its configuration,
/// inputs or checkpoint), the error `run` would stop that run with.
pub fn plan(units: &[Unit], out_dir: &Path) -> Result<Vec<Planned>, RunError> {
    let mut planned = Vec::new();
    for (unit, u) in units.iter().enumerate() {
        for cfg in &u.runs {
            push(cfg, unit, out_dir, &mut planned, false)?;
        }
    }
    Ok(planned)
}

fn push(
    cfg: &RunConfig,
    unit: usize,
    out_dir: &Path,
    planned: &mut Vec<Planned>,
    as_stage: bool,
) -> Result<(), RunError> {
    if let Some(p) = planned.iter_mut().find(|p| &p.cfg == cfg) {
        // Listed before as a run of its own; a boost needs its stage too.
        if as_stage {
            if let RunState::Finished(s) = &p.state {
                if let RunState::StageMissing(_) = stage_state(cfg, out_dir)? {
                    p.state = RunState::StageMissing(s.clone());
                }
            }
        }
        return Ok(());
    }
    // A first stage of a boost still to run must have its trained stage, not only its
    // summary: landed results have none, and the boost recomputes it.
    let state = if as_stage {
        stage_state(cfg, out_dir)?
    } else {
        run_state(cfg, out_dir)?
    };
    if matches!(
        state,
        RunState::ToDo | RunState::Resumable { .. } | RunState::Corrupt { .. }
    ) {
        if let Some(first) = cfg.first_stage() {
            push(&first, unit, out_dir, planned, true)?;
        }
    }
    planned.push(Planned {
        cfg: cfg.clone(),
        state,
        unit,
    });
    Ok(())
}

/// The summaries of the finished runs in `dir` (`*/summary.json`), to price a plan by; a
/// folder without a readable summary prices nothing and is skipped.
pub fn finished_in(dir: &Path) -> Vec<RunSummary> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<_> = entries
        .filter_map(|e| Some(e.ok()?.path().join("summary.json")))
        .collect();
    paths.sort();
    paths
        .iter()
        .filter_map(|p| serde_json::from_slice(&runs::io::read_file(p).ok()?).ok())
        .collect()
}

/// Wall seconds of one job that each run of `plan` still needs (0 when it has finished),
/// priced by `finished` runs (e.g. [`finished_in`] the output directory) of the same case
/// and length, i.e. whose name is the run's with their method and seed:
///
/// 1. those of the same method (other seeds): the mean of their wall times
///    ([`RunSummary::wall`]) times the share of the run's steps left — of its learning
///    steps for a learning run (its other steps cost under a thousandth as much), of all
///    its steps otherwise;
/// 2. else, for a learning run, its learning steps left at the mean learning rate of
///    those that learn;
/// 3. else `None`: nothing finished prices it.
///
/// The rates are those of the machine and load the finished runs had.
pub fn seconds_left(plan: &[Planned], finished: &[RunSummary]) -> Vec<Option<f64>> {
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    plan.iter()
        .map(|p| {
            let left = p.steps_left();
            if left.total() == 0 {
                return Some(0.0);
            }
            let all = p.cfg.own_steps();
            // Same case and days: this run's name with the summary's method and seed.
            let alike = || {
                finished.iter().filter(|s| {
                    let twin = RunConfig {
                        method: s.method,
                        seed: s.seed,
                        ..p.cfg.clone()
                    };
                    twin.name() == s.name
                })
            };
            let siblings = mean(
                alike()
                    .filter(|s| s.method == p.cfg.method)
                    .map(|s| s.wall().seconds)
                    .collect(),
            );
            let share = if all.learning > 0 {
                left.learning as f64 / all.learning as f64
            } else {
                left.total() as f64 / all.total().max(1) as f64
            };
            if let Some(full) = siblings {
                return Some(full * share);
            }
            if !p.cfg.method.learns() {
                return None;
            }
            let rate = mean(alike().filter_map(|s| s.steps_per_s_learning).collect())?;
            Some(left.learning as f64 / rate)
        })
        .collect()
}

/// Wall seconds until `jobs` workers have run `plan` (of `units`), scheduled as
/// [`execute`](super::grid::execute) schedules it: the model-based units, then the
/// learning ones, each phase's units taken in order by the first worker free. A unit
/// costs the sum of its runs' `seconds` (from [`seconds_left`]; an unpriced run counts 0).
pub fn seconds_on_jobs(
    units: &[Unit],
    plan: &[Planned],
    seconds: &[Option<f64>],
    jobs: usize,
) -> f64 {
    let mut cost = vec![0.0; units.len()];
    for (p, t) in plan.iter().zip(seconds) {
        if let Some(c) = cost.get_mut(p.unit) {
            *c += t.unwrap_or(0.0);
        }
    }
    let split = first_learning_unit(units);
    [&cost[..split], &cost[split..]]
        .iter()
        .map(|phase| {
            let mut busy_until = vec![0.0_f64; jobs.max(1)];
            for c in phase.iter() {
                if let Some(first_free) = busy_until.iter_mut().min_by(|a, b| a.total_cmp(b)) {
                    *first_free += c;
                }
            }
            busy_until.into_iter().fold(0.0, f64::max)
        })
        .sum()
}
