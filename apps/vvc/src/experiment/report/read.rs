//! Reading the finished runs of a directory for the report, trusting nothing the files
//! say: a run's manifest (when it has one) must check out, its summary must agree with
//! its `days.csv` and its folder name, every number must be finite and of a physical
//! size, a run may appear once, and a case name must be a plain name (it becomes a file
//! name of the report).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::super::run::{DayRow, RunSummary, FINAL_DAYS};
use super::ReportError;
use crate::profile::STEPS_PER_DAY;

/// A finished run as read back from disk.
pub(super) struct Finished {
    pub(super) summary: RunSummary,
    pub(super) days: Vec<DayRow>,
}

/// Largest magnitude a reported number may have: a day's reward, loss (kW) or violation
/// sum of a distribution feeder is below 10⁶; a larger one is an edited or broken file
/// (and would stall the plots' axis ticks).
pub const MAX_MAGNITUDE: f64 = 1e9;

/// The files a finished run's manifest must list and have.
const REQUIRED: [&str; 2] = ["summary.json", "days.csv"];

fn read_err(path: &Path, message: String) -> ReportError {
    ReportError::Read {
        path: path.display().to_string(),
        message,
    }
}

/// Checks that `value` is finite and at most [`MAX_MAGNITUDE`] in size.
fn check_number(path: &Path, what: &str, value: f64) -> Result<(), ReportError> {
    if value.is_finite() && value.abs() <= MAX_MAGNITUDE {
        Ok(())
    } else {
        Err(read_err(
            path,
            format!(
                "{what} = {value:e} is not a finite number of at most {MAX_MAGNITUDE:e} in size"
            ),
        ))
    }
}

/// Every `*/summary.json` of `dir` with its `days.csv`, checked.
pub(super) fn read_runs(dir: &Path) -> Result<Vec<Finished>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(|e| read_err(dir, e.to_string()))?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("summary.json").is_file())
        .collect();
    paths.sort();
    let mut runs = Vec::new();
    let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut networks: BTreeMap<String, (String, PathBuf)> = BTreeMap::new();
    for p in paths {
        let run = read_run(&p)?;
        let key = run.summary.provenance.run_key.clone();
        if let Some(first) = seen.insert(key, p.clone()) {
            return Err(read_err(
                &p,
                format!(
                    "is the same run as `{}` (same run key): a copied folder is not another seed; remove one",
                    first.display()
                ),
            ));
        }
        let (case, network) = (&run.summary.case, &run.summary.provenance.network);
        match networks.get(case) {
            Some((other, at)) if other != network => {
                return Err(read_err(
                    &p,
                    format!(
                        "its case `{case}` is another network than the `{case}` of `{}` (network hashes {} and {}): runs of different networks are not seeds of one case; give the file another name",
                        at.display(),
                        runs::hash::short(network, 12),
                        runs::hash::short(other, 12)
                    ),
                ))
            }
            Some(_) => {}
            None => {
                networks.insert(case.clone(), (network.clone(), p.clone()));
            }
        }
        runs.push(run);
    }
    Ok(runs)
}

/// One run folder, checked.
fn read_run(p: &Path) -> Result<Finished, ReportError> {
    runs::store::check_finished(p, &REQUIRED).map_err(|why| read_err(p, why))?;
    let sp = p.join("summary.json");
    let bytes = runs::io::read_file(&sp).map_err(|e| read_err(&sp, e.to_string()))?;
    let summary: RunSummary =
        serde_json::from_slice(&bytes).map_err(|e| read_err(&sp, e.to_string()))?;
    let s = &summary;
    if !runs::store::safe_name(&s.case) || s.case.starts_with('.') {
        return Err(read_err(
            &sp,
            format!(
                "case = {:?} is not a plain name (it names the report's files, which must stay inside the folder)",
                s.case
            ),
        ));
    }
    // The run's name is `<case file stem>-<method>-s<seed>-d<days>` and its folder's.
    let folder = p.file_name().map(|n| n.to_string_lossy().into_owned());
    let tail = format!("-{}-s{}-d{}", s.method.label(), s.seed, s.days);
    if !s.name.ends_with(&tail) || folder.as_deref() != Some(s.name.as_str()) {
        return Err(read_err(
            &sp,
            format!(
                "name {:?}, its method, seed and days (…{tail}) and the folder name {folder:?} disagree: relabelled or moved",
                s.name
            ),
        ));
    }
    if s.days == 0 || s.steps != (s.days * STEPS_PER_DAY) as u64 {
        return Err(read_err(
            &sp,
            format!(
                "days = {}, steps = {}: a run has at least one day of {STEPS_PER_DAY} steps",
                s.days, s.steps
            ),
        ));
    }
    for (what, v) in [
        ("wall_s", s.wall_s),
        ("steps_per_s", s.steps_per_s),
        ("first_day_test_reward", s.first_day_test_reward),
        ("final_test_reward", s.final_test_reward),
        ("final_test_loss_kw", s.final_test_loss_kw),
        ("final_test_violation", s.final_test_violation),
    ] {
        check_number(&sp, what, v)?;
    }
    for (what, v) in [
        ("wall_s", Some(s.wall_s)),
        ("total_wall_s", s.total_wall_s),
        ("steps_per_s", Some(s.steps_per_s)),
    ] {
        if v.is_some_and(|v| v < 0.0) {
            return Err(read_err(&sp, format!("{what} = {v:?} is negative")));
        }
    }
    let dp = p.join("days.csv");
    let text = runs::io::read_file(&dp).map_err(|e| read_err(&dp, e.to_string()))?;
    let mut reader = csv::Reader::from_reader(text.as_slice());
    let days = reader
        .deserialize()
        .collect::<Result<Vec<DayRow>, _>>()
        .map_err(|e| read_err(&dp, e.to_string()))?;
    if days.len() != s.days || days.iter().enumerate().any(|(i, d)| d.day != i) {
        return Err(read_err(
            &dp,
            format!(
                "holds {} day rows numbered {:?}..; its summary.json says {} days 0..{}",
                days.len(),
                days.first().map(|d| d.day),
                s.days,
                s.days
            ),
        ));
    }
    for d in &days {
        let at = |what: &str| format!("day {}: {what}", d.day);
        check_number(&dp, &at("train_reward"), d.train_reward)?;
        check_number(&dp, &at("test_reward"), d.test_reward)?;
        check_number(&dp, &at("test_loss_kw"), d.test_loss_kw)?;
        check_number(&dp, &at("test_violation"), d.test_violation)?;
        for (what, v) in [
            ("critic_loss_p", d.critic_loss_p),
            ("critic_loss_v", d.critic_loss_v),
        ] {
            if let Some(v) = v {
                check_number(&dp, &at(what), v)?;
            }
        }
    }
    // The summary's figures are the days' (as the runner computes them, bit for bit).
    let k = FINAL_DAYS.min(days.len());
    let tail = &days[days.len() - k..];
    let mean = |f: fn(&DayRow) -> f64| tail.iter().map(f).sum::<f64>() / k as f64;
    for (what, stored, from_days) in [
        (
            "final_test_reward",
            s.final_test_reward,
            mean(|d| d.test_reward),
        ),
        (
            "final_test_loss_kw",
            s.final_test_loss_kw,
            mean(|d| d.test_loss_kw),
        ),
        (
            "final_test_violation",
            s.final_test_violation,
            mean(|d| d.test_violation),
        ),
        (
            "first_day_test_reward",
            s.first_day_test_reward,
            days[0].test_reward,
        ),
        ("final_days", s.final_days as f64, k as f64),
    ] {
        if stored.to_bits() != from_days.to_bits() {
            return Err(read_err(
                &sp,
                format!(
                    "{what} = {stored} but its days.csv gives {from_days}: one of them was edited"
                ),
            ));
        }
    }
    Ok(Finished { summary, days })
}
