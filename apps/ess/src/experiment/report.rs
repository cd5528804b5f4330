//! The report of finished runs, per task: the table (saving, share of the band-holding
//! oracle's saving, penalty, return, gap closed, voltage violations, energy moved; mean ±
//! standard deviation over seeds), the λ sweep and the learning curves.
//!
//! Every run folder is checked against its manifest before it is read (an edited file is
//! refused, not reported), and the table takes only runs on the test days.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use runs::plot::{line_chart, Chart, Series as Line};
use runs::store;

use super::config::{EvalSet, Method, Task};
use super::run::{CurvePoint, RunSummary};

/// A report that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A run folder does not check out.
    #[error("{0}")]
    Run(String),
    /// A file could not be written.
    #[error(transparent)]
    Io(#[from] runs::IoError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] runs::plot::PlotError),
}

/// A finished run as the report reads it.
#[derive(Debug, Clone)]
pub struct FinishedRun {
    /// Its summary.
    pub summary: RunSummary,
    /// Its learning curve (learning runs).
    pub curve: Vec<CurvePoint>,
    /// The lowest battery-bus voltage over its evaluation days, p.u.
    pub v_min_pu: f64,
}

/// Every finished run in `out` (folders with a manifest that checks out; others are
/// skipped with a note in `skipped`).
pub fn read_runs(out: &Path) -> Result<(Vec<FinishedRun>, Vec<String>), ReportError> {
    let mut found = Vec::new();
    let mut skipped = Vec::new();
    let entries = std::fs::read_dir(out)
        .map_err(runs::io::io_err("cannot read", out))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.path())
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        });
    let mut dirs: Vec<_> = entries.collect();
    dirs.sort();
    for dir in dirs {
        let shown = dir.display().to_string();
        match store::check_finished(&dir, &["summary.json", "days.csv"]) {
            Ok(Some(_)) => {}
            Ok(None) => {
                skipped.push(format!("{shown}: not finished"));
                continue;
            }
            Err(why) => return Err(ReportError::Run(why)),
        }
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let summary =
            super::run::read_summary(&dir, &name).map_err(|e| ReportError::Run(e.to_string()))?;
        if summary.name != name {
            return Err(ReportError::Run(format!(
                "{shown}: its summary names run `{}`, not the folder's",
                summary.name
            )));
        }
        let curve = match runs::io::read_file(&dir.join("curve.csv")) {
            Ok(bytes) => csv::Reader::from_reader(bytes.as_slice())
                .deserialize()
                .collect::<Result<Vec<CurvePoint>, _>>()
                .map_err(|e| ReportError::Run(format!("{shown}/curve.csv: {e}")))?,
            Err(e) if e.is_not_found() => Vec::new(),
            Err(e) => return Err(e.into()),
        };
        let days = runs::io::read_file(&dir.join("days.csv"))?;
        let v_min_pu = csv::Reader::from_reader(days.as_slice())
            .deserialize()
            .collect::<Result<Vec<crate::evaluate::DayResult>, _>>()
            .map_err(|e| ReportError::Run(format!("{shown}/days.csv: {e}")))?
            .iter()
            .map(|d| d.v_min_pu)
            .fold(f64::INFINITY, f64::min);
        found.push(FinishedRun {
            summary,
            curve,
            v_min_pu,
        });
    }
    Ok((found, skipped))
}

/// Mean and population standard deviation.
fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// `x` with `digits` decimals, or `–` when it is not a finite number.
fn num(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

/// A share `x / of` in per cent, or `–` when the reference is missing or not positive.
fn percent(x: f64, of: Option<f64>) -> String {
    match of {
        Some(o) if o.is_finite() && o > 0.0 && x.is_finite() => format!("{:.1} %", 100.0 * x / o),
        _ => "–".into(),
    }
}

/// A method's row label: method, λ and (learning runs) training days.
fn label(s: &RunSummary) -> String {
    let r = s.config.raw();
    let mut l = r.method.name().to_uppercase();
    match (r.first_lambda, r.lambda) {
        (Some(a), Some(b)) => l += &format!(" (λ {a} + {b})"),
        (None, Some(b)) => l += &format!(" (λ {b})"),
        _ => {}
    }
    if let Some(learning) = &r.learning {
        match r.first_days {
            Some(f) => l += &format!(", {f} + {} days", learning.days),
            None => l += &format!(", {} days", learning.days),
        }
    }
    l
}

/// What makes runs the same experiment: the whole configuration but the seed. Runs of
/// other settings are other rows, never averaged together as if they were seeds.
fn group_key(s: &RunSummary) -> String {
    let mut raw = s.config.raw().clone();
    raw.seed = 0;
    serde_json::to_string(&raw).unwrap_or_default()
}

/// The return of a summary: `Σ saving + Σ penalty`, €.
fn day_return(s: &RunSummary) -> f64 {
    s.saving_eur + s.voltage_penalty
}

/// Writes `report.md` and one `curves-<task>.svg` per task into `out` and returns the
/// markdown.
pub fn write_report(out: &Path, runs: &[FinishedRun]) -> Result<String, ReportError> {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Battery dispatch on RL-ADN's 34-node feeder: results\n\n\
         Per task, on its test days. Saving: Σ ρ Δt (P⁰ − P) at the substation (€); penalty: Σ of the \
         reward's voltage term (€ {} per p.u. outside [0.95, 1.05] per battery bus and step); return = saving + penalty; \
         mean ± std over seeds (runs that differ in anything but the seed are separate rows). Share: of the band-holding \
         oracle's saving. Gap closed: (return − MPC's) / (band-holding oracle's − MPC's), the same formula for every row, \
         `–` where a reference run is missing. Worst seed: the lowest return of any seed minus the MPC's. Violations: steps \
         with a battery bus farther outside the band than {} p.u., days with any, and the lowest battery-bus voltage of \
         any seed.\n",
        crate::env::PENALTY,
        crate::env::VIOLATION_TOL_PU
    );
    let tasks: BTreeSet<Task> = runs.iter().map(|r| r.summary.config.raw().task).collect();
    for task in tasks {
        task_section(out, runs, task, &mut md)?;
    }
    let _ = writeln!(md, "\n## Runs\n\n| run | code |\n|---|---|");
    for r in runs {
        let _ = writeln!(md, "| {} | {} |", r.summary.name, r.summary.code.describe());
    }
    runs::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(md)
}

/// The single run of `method` on `eval` in `task`, if exactly one.
fn reference<'a>(
    runs: &'a [&FinishedRun],
    method: Method,
    eval: EvalSet,
) -> Option<&'a RunSummary> {
    let mut it = runs.iter().map(|r| &r.summary).filter(|s| {
        let c = s.config.raw();
        c.method == method && c.eval == eval && c.eval_limit.is_none()
    });
    let first = it.next()?;
    it.next().is_none().then_some(first)
}

fn task_section(
    out: &Path,
    all: &[FinishedRun],
    task: Task,
    md: &mut String,
) -> Result<(), ReportError> {
    let runs: Vec<&FinishedRun> = all
        .iter()
        .filter(|r| r.summary.config.raw().task == task)
        .collect();
    let test: Vec<&FinishedRun> = runs
        .iter()
        .copied()
        .filter(|r| r.summary.config.raw().eval == EvalSet::Test)
        .collect();
    let band = reference(&test, Method::OracleBand, EvalSet::Test);
    let mpc = reference(&test, Method::Mpc, EvalSet::Test);
    let gap = |ret: f64| match (band, mpc) {
        (Some(b), Some(m)) if day_return(b) > day_return(m) => {
            percent(ret - day_return(m), Some(day_return(b) - day_return(m)))
        }
        _ => "–".into(),
    };
    let mut groups: BTreeMap<(Method, String), Vec<&FinishedRun>> = BTreeMap::new();
    for r in &test {
        groups
            .entry((r.summary.config.raw().method, group_key(&r.summary)))
            .or_default()
            .push(r);
    }
    let days = test.first().map_or(0, |r| r.summary.days);
    let _ = writeln!(md, "\n## Task `{}` ({days} test days)\n", task.name());
    let _ = writeln!(
        md,
        "| method | seeds | saving (€) | share of band oracle | penalty (€) | return (€) | gap closed | worst seed vs MPC (€) | violation steps | violation days | lowest V (p.u.) | energy moved (MWh) | train steps/s |"
    );
    let _ = writeln!(
        md,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for ((_, _), rs) in &groups {
        let s: Vec<&RunSummary> = rs.iter().map(|r| &r.summary).collect();
        let f = |g: fn(&RunSummary) -> f64| mean_std(&s.iter().map(|x| g(x)).collect::<Vec<_>>());
        let (saving, sd) = f(|x| x.saving_eur);
        let (pen, _) = f(|x| x.voltage_penalty);
        let (ret, ret_sd) = f(day_return);
        let worst = s
            .iter()
            .map(|x| day_return(x))
            .fold(f64::INFINITY, f64::min);
        let worst = mpc.map_or("–".into(), |m| num(worst - day_return(m), 1));
        let (vs, _) = f(|x| x.violation_steps as f64);
        let (vd, _) = f(|x| x.violation_days as f64);
        let (mwh, _) = f(|x| x.energy_moved_mwh);
        let lowest = rs.iter().map(|r| r.v_min_pu).fold(f64::INFINITY, f64::min);
        let rate: Vec<f64> = s.iter().filter_map(|x| x.train_steps_per_s).collect();
        let rate = if rate.is_empty() {
            "–".into()
        } else {
            num(mean_std(&rate).0, 0)
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} ± {} | {} | {} | {} ± {} | {} | {worst} | {} | {} | {} | {} | {rate} |",
            label(s[0]),
            s.len(),
            num(saving, 1),
            num(sd, 1),
            percent(saving, band.map(|b| b.saving_eur)),
            num(pen, 1),
            num(ret, 1),
            num(ret_sd, 1),
            gap(ret),
            num(vs, 1),
            num(vd, 1),
            num(lowest, 4),
            num(mwh, 1),
        );
    }
    let validation: Vec<&RunSummary> = runs
        .iter()
        .map(|r| &r.summary)
        .filter(|s| s.config.raw().eval == EvalSet::Validation)
        .collect();
    let sweep: Vec<RunSummary> = validation
        .iter()
        .filter(|s| s.config.raw().method == Method::Rdrl)
        .map(|s| (*s).clone())
        .collect();
    if !validation.is_empty() {
        let _ = writeln!(
            md,
            "\n### λ sweep (RDRL, seed 0, on the validation days: every tenth training day)\n"
        );
        let _ = writeln!(
            md,
            "| run | validation return (€) | saving (€) | penalty (€) | violation steps |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|---:|");
        for s in &validation {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} |",
                label(s),
                num(day_return(s), 2),
                num(s.saving_eur, 2),
                num(s.voltage_penalty, 2),
                s.violation_steps
            );
        }
        if let Some(best) = super::plan::best_lambda(&sweep) {
            let _ = writeln!(md, "\nChosen: λ = {best}.");
        }
    }
    let val_ref = |method| {
        let v: Vec<&FinishedRun> = runs
            .iter()
            .copied()
            .filter(|r| r.summary.config.raw().eval == EvalSet::Validation)
            .collect();
        reference(&v, method, EvalSet::Validation).map(|s| day_return(s) / s.days.max(1) as f64)
    };
    if let Some(file) = plot_curves(
        out,
        task,
        &groups,
        [val_ref(Method::Mpc), val_ref(Method::OracleBand)],
    )? {
        let _ = writeln!(md, "\n![learning curves]({file})");
    }
    Ok(())
}

/// `curves-<task>.svg`: each learning row's validation return per day against training
/// days (mean over seeds), with the MPC's and the band-holding oracle's on the same days.
fn plot_curves(
    out: &Path,
    task: Task,
    groups: &BTreeMap<(Method, String), Vec<&FinishedRun>>,
    refs: [Option<f64>; 2],
) -> Result<Option<String>, ReportError> {
    let mut series = Vec::new();
    for (k, rs) in groups.values().enumerate() {
        let mut pts: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
        for r in rs {
            for p in r.curve.iter().filter(|p| p.days == "validation") {
                pts.entry(p.days_trained).or_default().push(p.mean_return);
            }
        }
        if pts.is_empty() {
            continue;
        }
        series.push(Line {
            name: label(&rs[0].summary),
            points: pts
                .into_iter()
                .map(|(d, v)| (d as f64, mean_std(&v).0))
                .collect(),
            color: Some(k + 2),
        });
    }
    let max_days = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0f64, f64::max);
    if series.is_empty() || max_days <= 0.0 {
        return Ok(None);
    }
    for (k, (name, value)) in [("MPC", refs[0]), ("band-holding oracle", refs[1])]
        .into_iter()
        .enumerate()
    {
        if let Some(v) = value {
            series.push(Line {
                name: name.into(),
                points: vec![(0.0, v), (max_days, v)],
                color: Some(k),
            });
        }
    }
    let file = format!("curves-{}.svg", task.name());
    let title = format!(
        "{}: validation return of the deterministic policy",
        task.name()
    );
    line_chart(
        &out.join(&file),
        &Chart {
            title: &title,
            x_label: "training days",
            y_label: "€ per validation day (saving + penalty)",
            series: &series,
        },
    )?;
    Ok(Some(file))
}
