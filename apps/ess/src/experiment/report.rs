//! The report of finished runs: the table (saving, share of the oracle's saving, gap
//! closed, voltage violations, energy moved; mean ± standard deviation over seeds), the
//! λ sweep and the learning curves.
//!
//! Every run folder is checked against its manifest before it is read (an edited file is
//! refused, not reported), and the table takes only runs on the test days.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use runs::plot::{line_chart, Chart, Series as Line};
use runs::store;

use super::config::{EvalSet, Method};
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

/// A method's row: its label and the runs (seeds) behind it.
fn label(s: &RunSummary) -> String {
    let r = s.config.raw();
    match (r.first_lambda, r.lambda) {
        (Some(a), Some(b)) => format!("{} (λ {a} + {b})", r.method.name().to_uppercase()),
        (None, Some(l)) => format!("{} (λ {l})", r.method.name().to_uppercase()),
        _ => r.method.name().to_uppercase(),
    }
}

/// Writes `report.md` and `curves.svg` into `out` and returns the markdown.
pub fn write_report(out: &Path, runs: &[FinishedRun]) -> Result<String, ReportError> {
    let test: Vec<&FinishedRun> = runs
        .iter()
        .filter(|r| r.summary.config.raw().eval == EvalSet::Test)
        .collect();
    let oracle = test
        .iter()
        .find(|r| r.summary.config.raw().method == Method::Oracle)
        .map(|r| r.summary.saving_eur);
    let mpc = test
        .iter()
        .find(|r| r.summary.config.raw().method == Method::Mpc)
        .map(|r| r.summary.saving_eur);
    let mut groups: BTreeMap<(Method, String), Vec<&RunSummary>> = BTreeMap::new();
    let mut lowest: BTreeMap<(Method, String), f64> = BTreeMap::new();
    for r in &test {
        let key = (r.summary.config.raw().method, label(&r.summary));
        let v = lowest.entry(key.clone()).or_insert(f64::INFINITY);
        *v = v.min(r.v_min_pu);
        groups.entry(key).or_default().push(&r.summary);
    }
    let days = test.first().map_or(0, |r| r.summary.days);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Battery dispatch on RL-ADN's 34-node feeder: results\n"
    );
    let _ = writeln!(
        md,
        "{days} test days. Saving: Σ over the test days of ρ Δt (P⁰ − P) at the substation (€), mean ± std over seeds. \
         Share: of the oracle's saving. Gap closed: (saving − MPC's) / (oracle's − MPC's) for the residual methods, \
         saving / oracle's for the others (their own gap is the whole saving). Violations: steps with a battery bus \
         outside [0.95, 1.05] p.u. (summed over the test days, counted strictly: a voltage on the band's edge to the solver's \
         tolerance counts), days with any, and the lowest battery-bus voltage of any seed.\n"
    );
    let _ = writeln!(
        md,
        "| method | seeds | saving (€) | share of oracle | gap closed | penalty | violation steps | violation days | lowest V (p.u.) | energy moved (MWh) | train steps/s |"
    );
    let _ = writeln!(
        md,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for ((method, name), runs) in &groups {
        let f =
            |g: fn(&RunSummary) -> f64| mean_std(&runs.iter().map(|s| g(s)).collect::<Vec<_>>());
        let (saving, sd) = f(|s| s.saving_eur);
        let share = oracle
            .map(|o| format!("{:.1} %", 100.0 * saving / o))
            .unwrap_or("–".into());
        let closed = match (method, oracle, mpc) {
            (Method::Rdrl | Method::Brdrl, Some(o), Some(m)) => {
                format!("{:.1} %", 100.0 * (saving - m) / (o - m))
            }
            (_, Some(o), _) => format!("{:.1} %", 100.0 * saving / o),
            _ => "–".into(),
        };
        let (pen, _) = f(|s| s.voltage_penalty);
        let (vs, _) = f(|s| s.violation_steps as f64);
        let (vd, _) = f(|s| s.violation_days as f64);
        let (mwh, _) = f(|s| s.energy_moved_mwh);
        let rate = runs
            .iter()
            .filter_map(|s| s.train_steps_per_s)
            .collect::<Vec<_>>();
        let rate = if rate.is_empty() {
            "–".into()
        } else {
            format!("{:.0}", mean_std(&rate).0)
        };
        let _ = writeln!(
            md,
            "| {name} | {} | {saving:.1} ± {sd:.1} | {share} | {closed} | {pen:.2} | {vs:.1} | {vd:.1} | {:.4} | {mwh:.1} | {rate} |",
            runs.len(),
            lowest[&(*method, name.clone())]
        );
    }
    let sweep: Vec<&RunSummary> = runs
        .iter()
        .map(|r| &r.summary)
        .filter(|s| s.config.raw().eval == EvalSet::Validation)
        .collect();
    if !sweep.is_empty() {
        let _ = writeln!(
            md,
            "\n## λ sweep (RDRL, seed 0, validation days: every tenth training day; MPC and oracle on the same days)\n"
        );
        let _ = writeln!(
            md,
            "| run | training days | validation return | saving (€) | penalty | violation steps |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|");
        for s in &sweep {
            let r = s.config.raw();
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} | {:.2} | {:.2} | {} |",
                label(s),
                r.learning
                    .as_ref()
                    .map_or("–".into(), |l| l.days.to_string()),
                s.saving_eur + s.voltage_penalty,
                s.saving_eur,
                s.voltage_penalty,
                s.violation_steps
            );
        }
        if let Some(best) =
            super::plan::best_lambda(&sweep.iter().map(|s| (*s).clone()).collect::<Vec<_>>())
        {
            let _ = writeln!(md, "\nChosen: λ = {best}.");
        }
    }
    let _ = writeln!(md, "\n## Runs\n\n| run | code |\n|---|---|");
    for r in runs {
        let _ = writeln!(md, "| {} | {} |", r.summary.name, r.summary.code.describe());
    }
    // Learning curves: the mean over seeds of each method's evaluation points.
    let mut lines: BTreeMap<String, BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
    for r in &test {
        for p in &r.curve {
            lines
                .entry(label(&r.summary))
                .or_default()
                .entry(p.days_trained)
                .or_default()
                .push(p.mean_saving_eur);
        }
    }
    let mut series: Vec<Line> = lines
        .into_iter()
        .enumerate()
        .map(|(k, (name, pts))| Line {
            name,
            points: pts
                .into_iter()
                .map(|(d, v)| (d as f64, mean_std(&v).0))
                .collect(),
            color: Some(k + 2),
        })
        .collect();
    let max_days = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(0.0f64, f64::max);
    for (k, (name, value)) in [("oracle", oracle), ("MPC", mpc)].into_iter().enumerate() {
        if let Some(v) = value.filter(|_| max_days > 0.0) {
            let per_day = v / days.max(1) as f64;
            series.push(Line {
                name: name.into(),
                points: vec![(0.0, per_day), (max_days, per_day)],
                color: Some(k),
            });
        }
    }
    if !series.is_empty() && max_days > 0.0 {
        line_chart(
            &out.join("curves.svg"),
            &Chart {
                title: "Mean test-day saving of the deterministic policy",
                x_label: "training days",
                y_label: "€ per test day",
                series: &series,
            },
        )?;
        let _ = writeln!(md, "\n![learning curves](curves.svg)");
    }
    runs::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(md)
}
