//! What a run records: its step and day rows, its summary (`summary.json`) and its own
//! learning curves.

use super::*;

/// Days averaged for the final-performance figures (the paper's "final 50 episodes").
pub const FINAL_DAYS: usize = 50;

/// One step of a run: training and test reward components, learner statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// Step, from 1.
    pub step: u64,
    /// Day, from 0 (relative to the run's first day).
    pub day: usize,
    /// Loss of the training (exploring) action, kW.
    pub train_loss_kw: f64,
    /// Voltage violation of the training action, Σ p.u.
    pub train_violation: f64,
    /// `r_p + c_v r_v` of the training action.
    pub train_reward: f64,
    /// Loss of the deterministic test action on the same state, kW.
    pub test_loss_kw: f64,
    /// Voltage violation of the test action.
    pub test_violation: f64,
    /// `r_p + c_v r_v` of the test action.
    pub test_reward: f64,
    /// Mean critic loss of the loss critic over this step's updates.
    pub critic_loss_p: Option<f64>,
    /// Mean critic loss of the violation critic.
    pub critic_loss_v: Option<f64>,
    /// Entropy temperature after this step's updates.
    pub alpha: Option<f64>,
    /// Mean policy entropy estimate over this step's updates.
    pub entropy: Option<f64>,
    /// Mean value of the loss critic on this step's batches (reward units: −MW).
    #[serde(default)]
    pub q_mean_p: Option<f64>,
    /// Mean value of the violation critic (reward units: −p.u.).
    #[serde(default)]
    pub q_mean_v: Option<f64>,
    /// Largest |Q| of the loss critic on this step's batches.
    #[serde(default)]
    pub q_abs_max_p: Option<f64>,
    /// Largest |Q| of the violation critic.
    #[serde(default)]
    pub q_abs_max_v: Option<f64>,
    /// The critics' gradient norm before any clipping (mean over this step's updates).
    #[serde(default)]
    pub critic_grad_norm: Option<f64>,
    /// The actor's gradient norm before any clipping.
    #[serde(default)]
    pub actor_grad_norm: Option<f64>,
}

impl StepRow {
    /// Step `k + 1` (from index `k`) of a run without a learner (model-based, droop): the
    /// one deterministic action is both the training and the test action, with its loss
    /// (kW), violation (Σ p.u.) and reward; no learner statistics.
    pub fn deterministic(k: usize, loss_kw: f64, violation: f64, reward: f64) -> Self {
        Self {
            step: k as u64 + 1,
            day: k / STEPS_PER_DAY,
            train_loss_kw: loss_kw,
            train_violation: violation,
            train_reward: reward,
            test_loss_kw: loss_kw,
            test_violation: violation,
            test_reward: reward,
            critic_loss_p: None,
            critic_loss_v: None,
            alpha: None,
            entropy: None,
            q_mean_p: None,
            q_mean_v: None,
            q_abs_max_p: None,
            q_abs_max_v: None,
            critic_grad_norm: None,
            actor_grad_norm: None,
        }
    }
}

/// One day of a run: sums of rewards over its 96 steps, means of losses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DayRow {
    /// Day, from 0.
    pub day: usize,
    /// Σ training reward over the day.
    pub train_reward: f64,
    /// Σ test reward over the day.
    pub test_reward: f64,
    /// Mean test loss, kW.
    pub test_loss_kw: f64,
    /// Σ test voltage violation over the day, p.u.
    pub test_violation: f64,
    /// Mean loss-critic loss (empty before learning starts).
    pub critic_loss_p: Option<f64>,
    /// Mean violation-critic loss.
    pub critic_loss_v: Option<f64>,
}

/// What a finished run reports (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Run name.
    pub name: String,
    /// Case name.
    pub case: String,
    /// The method.
    pub method: Method,
    /// Seed.
    pub seed: u64,
    /// Days played.
    pub days: usize,
    /// Environment steps.
    pub steps: u64,
    /// Wall time of the process that finished the run, seconds (of this run alone,
    /// excluding any first stage it needed).
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_s: f64,
    /// Wall time of every process that ran it, seconds: for a resumed run the earlier
    /// processes' time up to their last checkpoint plus [`Self::wall_s`] (work redone
    /// after an interruption counts again). `None` when an earlier process did not
    /// record its time (a checkpoint written before this field existed).
    #[serde(default)]
    pub total_wall_s: Option<f64>,
    /// Environment steps per second of the process that finished the run (its steps over
    /// [`Self::wall_s`]; model-based methods: the rate at which their action table was
    /// computed, one OPF solve and one AC evaluation per step).
    #[serde(deserialize_with = "nan_if_null")]
    pub steps_per_s: f64,
    /// Steps per second before learning starts (environment, base policy, tests).
    pub steps_per_s_before_learning: Option<f64>,
    /// Steps per second once learning has started (with `updates_per_step` updates each).
    pub steps_per_s_learning: Option<f64>,
    /// Test reward of day 0 (Σ over its steps).
    #[serde(deserialize_with = "nan_if_null")]
    pub first_day_test_reward: f64,
    /// Mean daily test reward over the final days.
    #[serde(deserialize_with = "nan_if_null")]
    pub final_test_reward: f64,
    /// Mean test loss over the final days, kW.
    #[serde(deserialize_with = "nan_if_null")]
    pub final_test_loss_kw: f64,
    /// Mean daily test violation over the final days.
    #[serde(deserialize_with = "nan_if_null")]
    pub final_test_violation: f64,
    /// Mean loss-critic loss over the final days (learning methods).
    pub final_critic_loss_p: Option<f64>,
    /// Mean violation-critic loss over the final days.
    pub final_critic_loss_v: Option<f64>,
    /// How many final days those means cover.
    pub final_days: usize,
    /// The step a resumed run continued from (its rates and wall time cover only the
    /// part this process ran); `None` for a run done in one go.
    pub resumed_at_step: Option<u64>,
    /// What produced the run.
    pub provenance: Provenance,
}

/// An `f64` written by `serde_json` as `null` (which is how it writes NaN and ±inf) reads
/// back as NaN, so a summary of a run whose numbers diverged is still read.
pub(super) fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Wall time of a run over all the processes that ran it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Seconds.
    pub seconds: f64,
    /// Extrapolated: the run was resumed from a checkpoint that did not record its
    /// processes' time, so `seconds` is the last process's rate over all steps.
    pub extrapolated: bool,
}

impl RunSummary {
    /// The run's wall time over all its processes: [`Self::total_wall_s`] when recorded,
    /// [`Self::wall_s`] for a run done in one go, and for a run resumed from a checkpoint
    /// that did not record its processes' time `wall_s · steps / (steps − resumed_at_step)`.
    pub fn wall(&self) -> Wall {
        let (seconds, extrapolated) = match (self.total_wall_s, self.resumed_at_step) {
            (Some(t), _) => (t, false),
            (None, None) => (self.wall_s, false),
            (None, Some(at)) => (
                self.wall_s * self.steps as f64 / self.steps.saturating_sub(at).max(1) as f64,
                true,
            ),
        };
        Wall {
            seconds,
            extrapolated,
        }
    }
}

/// Rates of a run: steps per second before and during learning, and where it resumed.
pub(super) struct Rates {
    pub(super) per_phase: (Option<f64>, Option<f64>),
    pub(super) resumed_at: Option<u64>,
    /// Wall seconds spent on the run before this process: 0 for a run started here, the
    /// checkpoint's for a resumed one, `None` if its earlier processes did not record it.
    pub(super) earlier_wall_s: Option<f64>,
}

/// Mean of the values that are present; `None` if none is.
pub(super) fn mean_of_some(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = values
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// Per-day sums and means of the step rows.
pub fn day_rows(rows: &[StepRow]) -> Vec<DayRow> {
    rows.chunk_by(|a, b| a.day == b.day)
        .map(|day| {
            let n = day.len() as f64;
            DayRow {
                day: day[0].day,
                train_reward: day.iter().map(|r| r.train_reward).sum(),
                test_reward: day.iter().map(|r| r.test_reward).sum(),
                test_loss_kw: day.iter().map(|r| r.test_loss_kw).sum::<f64>() / n,
                test_violation: day.iter().map(|r| r.test_violation).sum(),
                critic_loss_p: mean_of_some(day.iter().map(|r| r.critic_loss_p)),
                critic_loss_v: mean_of_some(day.iter().map(|r| r.critic_loss_v)),
            }
        })
        .collect()
}

/// Records a finished run in `dir`: its steps, days and plots, then its summary, then the
/// manifest that seals them; the run's checkpoint, superseded, goes.
pub(super) fn record_finished(
    resolved: &ResolvedRun,
    dir: &Path,
    rows: &[StepRow],
    wall_s: f64,
    rates: &Rates,
) -> Result<RunSummary, RunError> {
    let days = day_rows(rows);
    write_csv(&dir.join("steps.csv"), rows)?;
    write_csv(&dir.join("days.csv"), &days)?;
    plot_run(dir, &resolved.name, &days)?;
    let summary = summarise(resolved, rows, &days, wall_s, rates);
    write_json(&dir.join("summary.json"), &summary)?;
    let code = code_identity();
    store::seal(dir, resolved.key(), Some(&code), &RUN_FILES)?;
    // The finished result supersedes the run's checkpoint (the store's own files).
    store::remove_partial(dir, resolved.key())?;
    store::remove_if_present(&dir.join(CHECKPOINT_FILE))?;
    Ok(summary)
}

fn summarise(
    resolved: &ResolvedRun,
    rows: &[StepRow],
    days: &[DayRow],
    wall_s: f64,
    rates: &Rates,
) -> RunSummary {
    let cfg = &resolved.cfg;
    let k = FINAL_DAYS.min(days.len());
    let tail = &days[days.len() - k..];
    let mean = |f: fn(&DayRow) -> f64| tail.iter().map(f).sum::<f64>() / k as f64;
    RunSummary {
        name: resolved.name.clone(),
        case: resolved.net.name.clone(),
        method: cfg.method,
        seed: cfg.seed,
        days: days.len(),
        steps: rows.len() as u64,
        wall_s,
        total_wall_s: rates.earlier_wall_s.map(|w| w + wall_s),
        // this process's steps
        steps_per_s: (rows.len() as u64 - rates.resumed_at.unwrap_or(0)) as f64 / wall_s.max(1e-9),
        steps_per_s_before_learning: rates.per_phase.0,
        steps_per_s_learning: rates.per_phase.1,
        first_day_test_reward: days.first().map_or(0.0, |d| d.test_reward),
        final_test_reward: mean(|d| d.test_reward),
        final_test_loss_kw: mean(|d| d.test_loss_kw),
        final_test_violation: mean(|d| d.test_violation),
        final_critic_loss_p: mean_of_some(tail.iter().map(|d| d.critic_loss_p)),
        final_critic_loss_v: mean_of_some(tail.iter().map(|d| d.critic_loss_v)),
        final_days: k,
        resumed_at_step: rates.resumed_at,
        provenance: resolved.provenance.clone(),
    }
}

/// The run's own learning curves.
pub(super) fn plot_run(dir: &Path, name: &str, days: &[DayRow]) -> Result<(), RunError> {
    let series = |label: &str, f: fn(&DayRow) -> f64| Series {
        name: label.to_string(),
        points: days.iter().map(|d| (d.day as f64, f(d))).collect(),
        color: None,
    };
    let charts = [
        (
            "reward.svg",
            "reward per day",
            vec![
                series("test", |d| d.test_reward),
                series("train", |d| d.train_reward),
            ],
        ),
        (
            "loss.svg",
            "mean active loss (kW)",
            vec![series("test", |d| d.test_loss_kw)],
        ),
        (
            "violation.svg",
            "voltage violation per day (p.u.)",
            vec![series("test", |d| d.test_violation)],
        ),
    ];
    for (file, y, s) in charts {
        let title = format!("{name}: {y}");
        line_chart(
            &dir.join(file),
            &Chart {
                title: &title,
                x_label: "day",
                y_label: y,
                series: &s,
            },
        )
        .map_err(|e| RunError::Setup {
            run: name.to_string(),
            message: e.to_string(),
        })?;
    }
    Ok(())
}
