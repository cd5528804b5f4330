//! `report.md` and the figures of the paper's five simulations, merged from every
//! finished run in a directory (one machine's or many shards').
//!
//! Figures per case (and training length), seeds averaged: test reward, loss and
//! violation per day of MBO, AMBO, DRL, RDRL and BRDRL (the paper's Fig. "testing
//! results"); the reward error `MBO − method` over the final days; DRL against RDRL-E and
//! RDRL; the final reward error against `λ` for RDRL and BRDRL; critic losses against `λ`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::config::{BaseKind, Method};
use super::io::{write_atomic, IoError};
use super::plot::{line_chart, Chart, Series};
use super::provenance::Provenance;
use super::run::{DayRow, RunSummary, Wall, FINAL_DAYS};
use crate::profile::STEPS_PER_DAY;

/// A report that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The directory holds no finished run.
    #[error("{0}: no finished run (no */summary.json)")]
    Empty(String),
    /// A result file is unreadable.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Writing failed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] super::plot::PlotError),
}

mod paper;
mod prose;
mod read;
mod stats;
mod tables;

use paper::*;
pub use paper::{authors_mbo_daily_loss, paper_reduction, PAPER_DAYS};
use prose::*;
use read::{read_runs, Finished};
use stats::*;
use tables::*;

/// What [`write_report`] produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportFiles {
    /// `report.md`.
    pub markdown: PathBuf,
    /// `tables.md`: the tables alone, which depend only on the runs' files.
    pub tables: PathBuf,
    /// `headline.md`: one row per feeder (and run length) of the final reward errors (the
    /// README's table).
    pub headline: PathBuf,
    /// The SVG figures.
    pub figures: Vec<PathBuf>,
}

/// Reads every finished run under `dir` and writes `dir/report.md` and `dir/figures/*.svg`.
pub fn write_report(dir: &Path) -> Result<ReportFiles, ReportError> {
    // Processes sharing an output folder write the report one at a time.
    let _lock = runs::FileLock::acquire(&dir.join(".locks").join("report.lock"))?;
    let runs = read_runs(dir)?;
    if runs.is_empty() {
        return Err(ReportError::Empty(dir.display().to_string()));
    }
    let code = code_table(&runs);
    // (case, days) → method label → runs of every seed.
    let mut groups: BTreeMap<(String, usize), BTreeMap<String, Vec<Finished>>> = BTreeMap::new();
    for r in runs {
        groups
            .entry((r.summary.case.clone(), r.summary.days))
            .or_default()
            .entry(r.summary.method.label())
            .or_default()
            .push(r);
    }
    let mut md = String::from("# Reproduction report\n\n");
    let _ = writeln!(
        md,
        "Merged from the finished runs in `{}`. Rewards are `r_p + c_v r_v` summed over each day's 96 steps \
         (test action: the deterministic policy on the training state), means over seeds and over the final \
         {FINAL_DAYS} days (or all days of a shorter run). Reward error = MBO − method; reduction = 1 − \
         error(method) / error(DRL).\n",
        dir.display()
    );
    let mut figures = Vec::new();
    let mut tables = String::from(TABLES_PREAMBLE);
    let mut headline = String::from(HEADLINE_HEADER);
    let mut costs: Vec<(String, Cost)> = Vec::new();
    // Feeders by size (the number in the name: case33bw, case69, case118zh), then name.
    let mut groups: Vec<_> = groups.into_iter().collect();
    groups.sort_by_cached_key(|((case, days), _)| (feeder_size(case), case.clone(), *days));
    for ((case, n_days), methods) in &groups {
        let mut results: Vec<MethodResult> =
            methods.values().map(|runs| merge_seeds(runs)).collect();
        results.sort_by(|a, b| rank(&a.method).total_cmp(&rank(&b.method)));
        headline.push_str(&headline_row(case, *n_days, &results));
        let cost = Cost::of(
            results
                .iter()
                .flat_map(|r| r.per_seed.iter().map(|s| &s.wall)),
        );
        costs.push((feeder_label(case, *n_days), cost));
        let find = |m: &Method| results.iter().find(|r| &r.method == m);
        let mbo = find(&Method::Mbo);
        let error = |r: &MethodResult| {
            mbo.map(|m| m.final_mean(|d| d.test_reward) - r.final_mean(|d| d.test_reward))
        };
        let t = case_tables(case, *n_days, &results);
        md.push_str(&t);
        tables.push_str(&t);
        md.push('\n');
        let stem = format!("{case}-d{n_days}");
        let fig_dir = dir.join("figures");
        let main: Vec<&MethodResult> = [
            Method::Mbo,
            Method::Ambo,
            Method::Drl,
            rdrl(0.5, BaseKind::Ambo),
            brdrl(0.5, 0.2, BaseKind::Ambo),
        ]
        .iter()
        .filter_map(find)
        .collect();
        let curves = |f: fn(&DayRow) -> f64| -> Vec<Series> {
            main.iter()
                .map(|r| Series {
                    name: r.method.label(),
                    points: r.curve(f),
                    color: Some(color_of(&r.method)),
                })
                .collect()
        };
        let mut draw = |file: String,
                        title: String,
                        x: &str,
                        y: &str,
                        series: Vec<Series>|
         -> Result<(), ReportError> {
            if series.iter().all(|s| s.points.is_empty()) {
                return Ok(());
            }
            let path = fig_dir.join(&file);
            line_chart(
                &path,
                &Chart {
                    title: &title,
                    x_label: x,
                    y_label: y,
                    series: &series,
                },
            )?;
            let _ = writeln!(md, "![{title}](figures/{file})\n");
            figures.push(path);
            Ok(())
        };
        draw(
            format!("{stem}-reward.svg"),
            format!("{case}: test reward per day"),
            "day",
            "reward",
            curves(|d| d.test_reward),
        )?;
        draw(
            format!("{stem}-loss.svg"),
            format!("{case}: mean active loss"),
            "day",
            "loss (kW)",
            curves(|d| d.test_loss_kw),
        )?;
        draw(
            format!("{stem}-violation.svg"),
            format!("{case}: voltage violation per day"),
            "day",
            "violation (p.u.)",
            curves(|d| d.test_violation),
        )?;
        if let Some(m) = mbo {
            let error_curve = |r: &MethodResult, from: usize| Series {
                name: r.method.label(),
                points: r
                    .days
                    .iter()
                    .zip(&m.days)
                    .skip(from)
                    .map(|(d, b)| (d.day as f64, b.test_reward - d.test_reward))
                    .collect(),
                color: Some(color_of(&r.method)),
            };
            let from = n_days.saturating_sub(FINAL_DAYS);
            let finals: Vec<Series> = main
                .iter()
                .filter(|r| r.method != Method::Mbo)
                .map(|r| error_curve(r, from))
                .collect();
            draw(
                format!("{stem}-reward-error.svg"),
                format!("{case}: reward error, final days"),
                "day",
                "MBO − method",
                finals,
            )?;
            let error_curves = |methods: &[Method]| -> Vec<Series> {
                methods
                    .iter()
                    .filter_map(find)
                    .map(|r| error_curve(r, 0))
                    .collect()
            };
            let e_cmp = error_curves(&[
                Method::Drl,
                rdrl(1.0, BaseKind::Ambo),
                rdrl(0.5, BaseKind::Ambo),
            ]);
            draw(
                format!("{stem}-rdrl-e.svg"),
                format!("{case}: DRL, RDRL-E (λ=1), RDRL (λ=0.5)"),
                "day",
                "MBO − method",
                e_cmp,
            )?;
            if results
                .iter()
                .any(|r| r.method.base() == Some(BaseKind::Droop))
            {
                let on_droop = error_curves(&[
                    Method::Droop,
                    rdrl(0.5, BaseKind::Droop),
                    brdrl(0.5, 0.2, BaseKind::Droop),
                    Method::Ambo,
                    rdrl(0.5, BaseKind::Ambo),
                ]);
                draw(
                    format!("{stem}-droop.svg"),
                    format!("{case}: residuals on the IEEE 1547 droop and on AMBO"),
                    "day",
                    "MBO − method",
                    on_droop,
                )?;
            }
            let sweep = |boost: bool| -> Series {
                let mut pts: Vec<(f64, f64)> = results
                    .iter()
                    .filter_map(|r| match (r.method, boost) {
                        (
                            Method::Rdrl {
                                lambda,
                                base: BaseKind::Ambo,
                            },
                            false,
                        ) => Some((lambda, r)),
                        (
                            Method::Brdrl {
                                lambda1,
                                lambda2: 0.2,
                                base: BaseKind::Ambo,
                            },
                            true,
                        ) => Some((lambda1, r)),
                        _ => None,
                    })
                    .filter_map(|(l, r)| error(r).map(|e| (l, e)))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series {
                    name: if boost { "BRDRL (λ2 = 0.2)" } else { "RDRL" }.into(),
                    points: pts,
                    color: None,
                }
            };
            let lambda_series = vec![sweep(false), sweep(true)];
            if lambda_series.iter().any(|s| s.points.len() > 2) {
                draw(
                    format!("{stem}-lambda-sweep.svg"),
                    format!("{case}: final reward error against λ"),
                    "λ (λ1 for BRDRL)",
                    "MBO − method",
                    lambda_series,
                )?;
            }
        }
        let mut critic: Vec<(f64, f64, f64)> = results
            .iter()
            .filter_map(|r| match (r.method, r.final_critic_loss) {
                (
                    Method::Rdrl {
                        lambda,
                        base: BaseKind::Ambo,
                    },
                    (Some(p), Some(v)),
                ) => Some((lambda, p, v)),
                _ => None,
            })
            .collect();
        critic.sort_by(|a, b| a.0.total_cmp(&b.0));
        if critic.len() > 2 {
            let s = vec![
                Series {
                    name: "loss critic".into(),
                    points: critic.iter().map(|c| (c.0, c.1)).collect(),
                    color: None,
                },
                Series {
                    name: "violation critic".into(),
                    points: critic.iter().map(|c| (c.0, c.2)).collect(),
                    color: None,
                },
            ];
            draw(
                format!("{stem}-critic-loss.svg"),
                format!("{case}: RDRL critic loss against λ"),
                "λ",
                "final critic loss (MSE)",
                s,
            )?;
        }
    }
    headline.push_str(&cost_line(&costs));
    md.push_str(&code);
    let markdown = dir.join("report.md");
    write_atomic(&markdown, md.as_bytes())?;
    let tables_path = dir.join("tables.md");
    write_atomic(&tables_path, tables.as_bytes())?;
    let headline_path = dir.join("headline.md");
    write_atomic(&headline_path, headline.as_bytes())?;
    Ok(ReportFiles {
        markdown,
        tables: tables_path,
        headline: headline_path,
        figures,
    })
}

/// The first number in a case's file stem (`case118zh`, `data/v2/case118zh.m` → 118), for
/// ordering feeders by size; names without one come last.
fn feeder_size(case: &str) -> u64 {
    let stem = Path::new(case)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(case);
    let digits: String = stem
        .chars()
        .skip_while(|c| !c.is_ascii_digit())
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().unwrap_or(u64::MAX)
}

/// A fixed palette index per method, the same in every figure.
fn color_of(m: &Method) -> usize {
    match *m {
        Method::Mbo => 0,
        Method::Ambo => 1,
        Method::Drl => 2,
        Method::Rdrl {
            base: BaseKind::Droop,
            ..
        } => 7,
        Method::Rdrl { lambda: 1.0, .. } => 5,
        Method::Rdrl { .. } => 3,
        Method::Brdrl { .. } => 4,
        Method::Droop => 6,
    }
}

/// Table order: MBO, AMBO, DRL, RDRL by λ, BRDRL by λ1; then the droop, RDRL and BRDRL on it.
fn rank(m: &Method) -> f64 {
    let on_droop = if m.base() == Some(BaseKind::Droop) {
        10.0
    } else {
        0.0
    };
    on_droop
        + match *m {
            Method::Mbo => 0.0,
            Method::Ambo => 1.0,
            Method::Drl => 2.0,
            Method::Rdrl { lambda, .. } => 3.0 + lambda / 2.0,
            Method::Brdrl {
                lambda1, lambda2, ..
            } => 4.0 + lambda1 / 2.0 + lambda2 / 100.0,
            Method::Droop => 12.0,
        }
}
