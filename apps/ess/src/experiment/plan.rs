//! The reproduction: a preset's runs as tasks with dependencies, carried out by a few
//! worker threads, for each of the preset's [`Task`]s.
//!
//! Per task: the oracle, the band-holding oracle, the MPC and the drain rule on the test
//! days, the MPC and the band-holding oracle on the validation days (every tenth training
//! day, so the test days are never looked at), and the λ sweep of RDRL on the validation
//! days; the RDRL runs wait for the sweep and take the λ with the best validation return;
//! SAC runs beside them; each BRDRL run waits for the RDRL run of its seed and adds a
//! second stage with the preset's `second_lambda`.

use std::sync::{Condvar, Mutex};

use serde::{Deserialize, Serialize};

use super::config::{EvalSet, Learning, Method, RawRun, RunConfig, Task};
use super::run::{run, RunContext, RunError, RunSummary, World};

/// The settings of a reproduction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// Name (`quick`, `full`).
    pub name: String,
    /// The tasks, each with the whole comparison.
    pub tasks: Vec<Task>,
    /// Seeds of the learning runs.
    pub seeds: Vec<u64>,
    /// Learning settings of the test runs.
    pub learning: Learning,
    /// λ values of the sweep (seed 0, validation days).
    pub sweep_lambdas: Vec<f32>,
    /// Training days of each sweep run.
    pub sweep_days: u64,
    /// λ of BRDRL's second stage.
    pub second_lambda: f32,
    /// Training days of BRDRL's second stage (its first is the RDRL run of `learning`).
    pub second_days: u64,
    /// Only the first this many evaluation days (a short reproduction).
    pub eval_limit: Option<usize>,
}

impl Preset {
    /// The short reproduction of the default command: about a minute on two cores.
    pub fn quick() -> Preset {
        Preset {
            name: "quick".into(),
            tasks: Task::ALL.to_vec(),
            seeds: vec![0],
            learning: Learning {
                days: 3,
                hidden: 32,
                learning_starts_days: 1,
                eval_every_days: 2,
                updates_per_step: 1,
                reward_scale: 0.1,
                init_alpha: 0.1,
            },
            sweep_lambdas: vec![0.5, 1.0],
            sweep_days: 2,
            second_lambda: 0.25,
            second_days: 2,
            eval_limit: Some(3),
        }
    }

    /// The committed reproduction: both tasks, seeds 0–2, 64 × 64 networks, rewards × 0.1
    /// for the critics, α₀ = 0.1, two updates per step, a validation point every 50 days;
    /// the λ sweep over {0.25, 0.5, 1} with 500 days each, the test runs 1000 days, BRDRL's
    /// second stage (λ 0.25) 500 days on the 1000-day RDRL stage.
    pub fn full() -> Preset {
        Preset {
            name: "full".into(),
            tasks: Task::ALL.to_vec(),
            seeds: vec![0, 1, 2],
            learning: Learning {
                days: 1000,
                hidden: 64,
                learning_starts_days: 10,
                eval_every_days: 50,
                updates_per_step: 2,
                reward_scale: 0.1,
                init_alpha: 0.1,
            },
            sweep_lambdas: vec![0.25, 0.5, 1.0],
            sweep_days: 500,
            second_lambda: 0.25,
            second_days: 500,
            eval_limit: None,
        }
    }

    /// A preset by name.
    pub fn named(name: &str) -> Result<Preset, String> {
        match name {
            "quick" => Ok(Preset::quick()),
            "full" => Ok(Preset::full()),
            other => Err(format!("no preset `{other}` (quick, full)")),
        }
    }

    /// The preset on `tasks` only.
    pub fn on_tasks(mut self, tasks: Vec<Task>) -> Preset {
        self.tasks = tasks;
        self
    }
}

/// How a task's run is made from the summaries of the tasks it waits for.
type Make = Box<dyn Fn(&[RunSummary]) -> Result<RunConfig, String> + Send + Sync>;

/// One task: the runs it waits for (indices) and how its configuration is made.
pub struct Step {
    /// What it is, for `--plan`.
    pub label: String,
    /// Indices of the tasks it waits for.
    pub deps: Vec<usize>,
    make: Make,
}

impl Step {
    /// The run this task makes once the tasks it waits for have given `deps`.
    pub fn config_given(&self, deps: &[RunSummary]) -> Result<RunConfig, String> {
        (self.make)(deps)
    }
}

/// A preset as tasks.
pub struct Reproduction {
    /// The tasks in the order they are started when ready.
    pub tasks: Vec<Step>,
}

fn fixed(cfg: RunConfig) -> Step {
    Step {
        label: cfg.name(),
        deps: Vec::new(),
        make: Box::new(move |_| Ok(cfg.clone())),
    }
}

/// The λ whose sweep run has the best validation return (`Σ saving + Σ penalty`).
pub fn best_lambda(sweep: &[RunSummary]) -> Option<f32> {
    sweep
        .iter()
        .filter_map(|s| Some((s.config.raw().lambda?, s.saving_eur + s.voltage_penalty)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(l, _)| l)
}

impl Reproduction {
    /// The steps of `preset`: for each of its tasks, the whole comparison, ordered by
    /// phase across the tasks (the model-based runs of every task, then the sweeps, the
    /// RDRL runs, SAC, BRDRL), so that workers take the runs the report needs first.
    pub fn new(preset: &Preset) -> Result<Reproduction, String> {
        let mut per_task = Vec::new();
        for &task in &preset.tasks {
            let mut steps = Vec::new();
            Self::add_task(preset, task, &mut steps)?;
            per_task.push(steps);
        }
        // Each task's steps come in the same phases; interleave them phase by phase and
        // renumber the dependencies.
        let phase = |label: &str, deps: &[usize]| -> usize {
            match () {
                _ if label.contains("-brdrl-") => 4,
                _ if label.contains("-sac-") => 3,
                _ if label.contains("-rdrl-") && !deps.is_empty() => 2,
                _ if label.contains("-rdrl-") => 1,
                _ => 0,
            }
        };
        let mut order: Vec<(usize, usize, usize)> = Vec::new(); // (phase, task, index)
        for (k, steps) in per_task.iter().enumerate() {
            for (i, s) in steps.iter().enumerate() {
                order.push((phase(&s.label, &s.deps), k, i));
            }
        }
        order.sort();
        let mut at = vec![Vec::new(); per_task.len()];
        for (k, steps) in per_task.iter().enumerate() {
            at[k] = vec![0; steps.len()];
        }
        for (n, &(_, k, i)) in order.iter().enumerate() {
            at[k][i] = n;
        }
        let mut slots: Vec<Vec<Option<Step>>> = per_task
            .into_iter()
            .map(|v| v.into_iter().map(Some).collect())
            .collect();
        let mut tasks = Vec::with_capacity(order.len());
        for &(_, k, i) in &order {
            let mut s = slots[k][i].take().ok_or("a step placed twice")?;
            s.deps = s.deps.iter().map(|&d| at[k][d]).collect();
            if s.deps.iter().any(|&d| d >= tasks.len()) {
                return Err(format!("{} would wait for a later step", s.label));
            }
            tasks.push(s);
        }
        Ok(Reproduction { tasks })
    }

    fn add_task(preset: &Preset, task: Task, tasks: &mut Vec<Step>) -> Result<(), String> {
        let raw = |method, seed, lambda, learning: Option<Learning>, eval| RawRun {
            task,
            method,
            seed,
            lambda,
            first_lambda: None,
            first_days: None,
            learning,
            eval,
            eval_limit: preset.eval_limit,
        };
        for (method, eval) in [
            (Method::Oracle, EvalSet::Test),
            (Method::OracleBand, EvalSet::Test),
            (Method::Mpc, EvalSet::Test),
            (Method::Drain, EvalSet::Test),
            (Method::Mpc, EvalSet::Validation),
            (Method::OracleBand, EvalSet::Validation),
        ] {
            tasks.push(fixed(RunConfig::new(raw(method, 0, None, None, eval))?));
        }
        let sweep_learning = Learning {
            days: preset.sweep_days,
            learning_starts_days: preset
                .learning
                .learning_starts_days
                .min(preset.sweep_days - 1),
            ..preset.learning.clone()
        };
        let sweep: Vec<usize> = preset
            .sweep_lambdas
            .iter()
            .map(|&l| {
                let cfg = RunConfig::new(raw(
                    Method::Rdrl,
                    0,
                    Some(l),
                    Some(sweep_learning.clone()),
                    EvalSet::Validation,
                ))?;
                tasks.push(fixed(cfg));
                Ok(tasks.len() - 1)
            })
            .collect::<Result<_, String>>()?;
        let mut rdrl = Vec::new();
        for &seed in &preset.seeds {
            let base = raw(
                Method::Rdrl,
                seed,
                None,
                Some(preset.learning.clone()),
                EvalSet::Test,
            );
            tasks.push(Step {
                label: format!(
                    "{}-rdrl-l<best of sweep>-d{}-s{seed}",
                    task.name(),
                    preset.learning.days
                ),
                deps: sweep.clone(),
                make: Box::new(move |sweep| {
                    let l = best_lambda(sweep).ok_or("the λ sweep has no result")?;
                    RunConfig::new(RawRun {
                        lambda: Some(l),
                        ..base.clone()
                    })
                }),
            });
            rdrl.push(tasks.len() - 1);
        }
        for &seed in &preset.seeds {
            tasks.push(fixed(RunConfig::new(raw(
                Method::Sac,
                seed,
                None,
                Some(preset.learning.clone()),
                EvalSet::Test,
            ))?));
        }
        for (k, &seed) in preset.seeds.iter().enumerate() {
            let (second, second_days) = (preset.second_lambda, preset.second_days);
            tasks.push(Step {
                label: format!(
                    "{}-brdrl-l<best>+{second}-d{}+{second_days}-s{seed}",
                    task.name(),
                    preset.learning.days
                ),
                deps: vec![rdrl[k]],
                make: Box::new(move |first| {
                    let first = first.first().ok_or("no first stage")?;
                    let mut r = first.config.raw().clone();
                    r.method = Method::Brdrl;
                    r.first_lambda = r.lambda;
                    r.lambda = Some(second);
                    // Only the day count differs from the first stage's settings, so that
                    // `first_stage()` names the RDRL run this one builds on.
                    if let Some(l) = r.learning.as_mut() {
                        if l.days != second_days {
                            r.first_days = Some(l.days);
                            l.days = second_days;
                        }
                    }
                    let cfg = RunConfig::new(r)?;
                    if cfg.first_stage().as_ref() != Some(&first.config) {
                        return Err(format!("{} would not build on {}", cfg.name(), first.name));
                    }
                    Ok(cfg)
                }),
            });
        }
        Ok(())
    }

    /// Carries out every task with `jobs` workers; a task starts once the tasks it waits
    /// for have finished. Returns the summaries (in task order) or the first error (the
    /// other workers finish their current run and stop).
    pub fn execute(
        &self,
        world: &World,
        ctx: &RunContext<'_>,
        jobs: usize,
    ) -> Result<Vec<RunSummary>, RunError> {
        enum State {
            Pending,
            Running,
            Done(Box<RunSummary>),
        }
        struct Shared {
            states: Vec<State>,
            error: Option<RunError>,
        }
        let shared = Mutex::new(Shared {
            states: self.tasks.iter().map(|_| State::Pending).collect(),
            error: None,
        });
        let changed = Condvar::new();
        let worker = || loop {
            let (index, cfg) = {
                let mut s = shared.lock().unwrap_or_else(|e| e.into_inner());
                loop {
                    if s.error.is_some() {
                        return;
                    }
                    let ready = self.tasks.iter().enumerate().find(|(i, t)| {
                        matches!(s.states[*i], State::Pending)
                            && t.deps
                                .iter()
                                .all(|&d| matches!(s.states[d], State::Done(_)))
                    });
                    if let Some((i, t)) = ready {
                        let deps: Vec<RunSummary> = t
                            .deps
                            .iter()
                            .filter_map(|&d| match &s.states[d] {
                                State::Done(x) => Some((**x).clone()),
                                _ => None,
                            })
                            .collect();
                        match (t.make)(&deps) {
                            Ok(cfg) => {
                                s.states[i] = State::Running;
                                break (i, cfg);
                            }
                            Err(message) => {
                                s.error = Some(RunError::Setup {
                                    run: t.label.clone(),
                                    message,
                                });
                                changed.notify_all();
                                return;
                            }
                        }
                    }
                    if !s.states.iter().any(|x| matches!(x, State::Running)) {
                        return;
                    }
                    s = changed.wait(s).unwrap_or_else(|e| e.into_inner());
                }
            };
            let result = run(&cfg, world, ctx);
            let mut s = shared.lock().unwrap_or_else(|e| e.into_inner());
            match result {
                Ok(summary) => s.states[index] = State::Done(Box::new(summary)),
                Err(e) => {
                    s.states[index] = State::Pending;
                    s.error.get_or_insert(e);
                }
            }
            changed.notify_all();
        };
        std::thread::scope(|scope| {
            for _ in 0..jobs.max(1) {
                scope.spawn(worker);
            }
        });
        let s = shared.into_inner().unwrap_or_else(|e| e.into_inner());
        if let Some(e) = s.error {
            return Err(e);
        }
        Ok(s.states
            .into_iter()
            .filter_map(|x| match x {
                State::Done(x) => Some(*x),
                _ => None,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_boosted_run_builds_on_the_rdrl_run_of_its_seed() {
        for preset in [Preset::quick(), Preset::full()] {
            let repro = Reproduction::new(&preset).unwrap();
            let rdrl = repro
                .tasks
                .iter()
                .position(|t| t.label.contains("-rdrl-l<"))
                .unwrap();
            let sweep: Vec<RunSummary> = Vec::new();
            assert!(
                repro.tasks[rdrl].config_given(&sweep).is_err(),
                "no sweep, no λ"
            );
            let first = RunConfig::new(RawRun {
                lambda: Some(preset.sweep_lambdas[0]),
                ..repro.tasks[rdrl]
                    .config_given(&[summary_of(
                        RunConfig::new(RawRun {
                            task: preset.tasks[0],
                            method: Method::Rdrl,
                            seed: 0,
                            lambda: Some(preset.sweep_lambdas[0]),
                            first_lambda: None,
                            first_days: None,
                            learning: Some(preset.learning.clone()),
                            eval: EvalSet::Validation,
                            eval_limit: None,
                        })
                        .unwrap(),
                    )])
                    .unwrap()
                    .raw()
                    .clone()
            })
            .unwrap();
            let brdrl = repro
                .tasks
                .iter()
                .position(|t| t.deps == vec![rdrl])
                .unwrap();
            let boosted = repro.tasks[brdrl]
                .config_given(&[summary_of(first.clone())])
                .unwrap();
            assert_eq!(boosted.first_stage(), Some(first));
            assert_eq!(
                boosted.raw().learning.as_ref().unwrap().days,
                preset.second_days
            );
        }
    }

    fn summary_of(config: RunConfig) -> RunSummary {
        RunSummary {
            name: config.name(),
            config,
            days: 1,
            saving_eur: 1.0,
            voltage_penalty: 0.0,
            violation_steps: 0,
            violation_days: 0,
            energy_moved_mwh: 0.0,
            exactness: None,
            wall_s: 0.0,
            train_steps_per_s: None,
            code: super::super::run::code_identity(),
        }
    }
}
