//! The markdown tables: the headline row per feeder, the per-case tables, the costs.

use super::*;

/// The head of `headline.md`: one row per feeder (and run length).
pub(super) const HEADLINE_HEADER: &str = "| feeder | MBO daily loss (authors' code) | AMBO | droop | DRL | RDRL λ = 0.5 | BRDRL λ = 0.5, 0.2 | RDRL on the droop | BRDRL on the droop |\n|---|---|---|---|---|---|---|---|---|\n";

/// One row of `headline.md` (per feeder and run length, where MBO ran): the final reward error (MBO − method per day, mean ± std
/// over the seeds that ran, paired with MBO's) of each method of the paper's table and
/// the droop's, the residuals' reduction of DRL's error beside the paper's, and the MBO
/// daily loss beside the authors' code's. `–` where a method has not run.
pub(super) fn headline_row(case: &str, n_days: usize, results: &[MethodResult]) -> String {
    let find = |m: &Method| results.iter().find(|r| &r.method == m);
    let Some(mbo) = find(&Method::Mbo) else {
        return String::new();
    };
    // The seeds an error is over: those the method and MBO both ran.
    let seeds = |r: &MethodResult| match common_seeds(mbo, &[r]).as_slice() {
        [one] => format!("seed {one}"),
        all => format!("{} seeds", all.len()),
    };
    let error = |m: &Method| -> Option<(&MethodResult, String)> {
        let r = find(m)?;
        let e = r.error_vs(mbo)?;
        Some((r, format!("{} ({})", e.show(4), seeds(r))))
    };
    let cell = |m: Method| error(&m).map_or("–".to_string(), |(_, text)| text);
    let drl = find(&Method::Drl);
    let residual = |m: Method| -> String {
        let Some((r, text)) = error(&m) else {
            return "–".into();
        };
        let Some((red, n)) = drl.and_then(|d| r.reduction_paired(d, mbo)) else {
            return text;
        };
        let paired = n.map_or(String::new(), |n| format!(", {n} paired"));
        let paper = paper_reduction(case, &m)
            .filter(|_| n_days == PAPER_DAYS)
            .map_or(String::new(), |p| format!(" (paper {:.0} %)", 100.0 * p));
        format!("{text}: **{:.0} %**{paired}{paper}", 100.0 * red)
    };
    let losses: Vec<f64> = mbo
        .per_seed
        .iter()
        .filter_map(|s| s.daily_loss_mw)
        .collect();
    let loss = if losses.is_empty() {
        "–".to_string()
    } else {
        let authors = authors_mbo_daily_loss(case).map_or(String::new(), |a| format!(" ({a})"));
        format!("{} MW{authors}", Stat::of(losses.into_iter()).show(4))
    };
    format!(
        "| {} | {loss} | {} | {} | {} | {} | {} | {} | {} |\n",
        feeder_label(case, n_days),
        cell(Method::Ambo),
        cell(Method::Droop),
        cell(Method::Drl),
        residual(rdrl(0.5, BaseKind::Ambo)),
        residual(brdrl(0.5, 0.2, BaseKind::Ambo)),
        residual(rdrl(0.5, BaseKind::Droop)),
        residual(brdrl(0.5, 0.2, BaseKind::Droop)),
    )
}

/// A feeder's name in the headline: the case, with the run length unless it is the paper's.
pub(super) fn feeder_label(case: &str, n_days: usize) -> String {
    if n_days == PAPER_DAYS {
        case.to_string()
    } else {
        format!("{case}, {n_days} days")
    }
}

/// The headline's last line: what the runs cost, per feeder and in all.
pub(super) fn cost_line(costs: &[(String, Cost)]) -> String {
    let mut all = Cost::default();
    let parts: Vec<String> = costs
        .iter()
        .map(|(feeder, c)| {
            all.merge(c);
            format!("{feeder} {}", c.show())
        })
        .collect();
    format!(
        "\nWall time of these runs, summed over the runs and each run's processes: {}; in all {}.{}\n",
        parts.join(", "),
        all.show(),
        all.footnote()
    )
}

/// What `tables.md` says first (it holds only what follows from the runs' files, so it is
/// the same on every machine and is what the book includes).
pub(super) const TABLES_PREAMBLE: &str = "Means ± sample standard deviation over seeds of the final-50-day daily figures \
(test action: the deterministic policy on the training state): reward `r_p + c_v r_v` per day, mean loss \
(kW), voltage violation per day (p.u.); reward error = MBO − method, paired by seed; reduction = 1 − \
error(method) / error(DRL) over the seeds both have (`n paired` when fewer than either has). Written by `vvc report`.\n\n";

/// The per-case tables: every method's final figures, and the MBO daily loss beside the
/// authors' code.
pub(super) fn case_tables(case: &str, n_days: usize, results: &[MethodResult]) -> String {
    let mut t = String::new();
    let find = |m: &Method| results.iter().find(|r| &r.method == m);
    let mbo = find(&Method::Mbo);
    let error = |r: &MethodResult| mbo.and_then(|m| r.error_vs(m));
    let drl = find(&Method::Drl);
    let _ = writeln!(t, "## {case}, {n_days} days\n");
    let _ = writeln!(
        t,
        "| method | seeds | reward/day | loss (kW) | violation/day | reward error | reduction vs DRL | paper | steps/s | steps/s learning |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in results {
        let err = error(r);
        let reduction = match (drl, mbo) {
            (Some(d), Some(m)) if r.method.learns() && r.method != Method::Drl => r
                .reduction_paired(d, m)
                .map_or("–".into(), |(red, n)| match n {
                    Some(n) => format!("{:.0}% ({n} paired)", 100.0 * red),
                    None => format!("{:.0}%", 100.0 * red),
                }),
            _ => "–".into(),
        };
        let paper = if n_days == PAPER_DAYS {
            paper_reduction(case, &r.method).map_or("–".into(), |p| format!("{:.0}%", 100.0 * p))
        } else {
            "–".into()
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.1} | {} |",
            r.method.label(),
            r.seeds,
            r.final_stat(0).show(4),
            r.final_stat(1).show(3),
            r.final_stat(2).show(5),
            err.map_or("–".into(), |e| e.show(4)),
            reduction,
            paper,
            r.steps_per_s,
            r.steps_per_s_learning
                .map_or("–".into(), |v| format!("{v:.1}"))
        );
    }
    t.push_str(&seed_errors(results));
    let learning = Cost::of(
        results
            .iter()
            .filter(|r| r.method.learns())
            .flat_map(|r| r.per_seed.iter().map(|s| &s.wall)),
    );
    let rest = Cost::of(
        results
            .iter()
            .filter(|r| !r.method.learns())
            .flat_map(|r| r.per_seed.iter().map(|s| &s.wall)),
    );
    let mut all = learning;
    all.merge(&rest);
    let _ = writeln!(
        t,
        "\nWall time, summed over the runs and each run's processes: learning {}, the rest {}.{}",
        learning.show(),
        rest.show(),
        all.footnote()
    );
    if n_days != PAPER_DAYS {
        let _ = writeln!(
            t,
            "\nThe paper's reductions are shown only beside {PAPER_DAYS}-day runs (its final-{FINAL_DAYS}-day window after {PAPER_DAYS} training days); these runs are {n_days} days long, so they are not comparable.",
        );
    }
    let losses: Vec<f64> = mbo
        .map(|m| m.per_seed.iter().filter_map(|s| s.daily_loss_mw).collect())
        .unwrap_or_default();
    if let (Some(authors), false) = (authors_mbo_daily_loss(case), losses.is_empty()) {
        let ours = Stat::of(losses.iter().copied());
        let _ = writeln!(
            t,
            "\nMBO daily loss, days {}–{} (daily sum of the MW loss over 96 steps), {} seed(s): {} MW; \
             the authors' published code: {authors} MW ({:+.2} %).",
            AUTHORS_LOSS_DAYS.start,
            AUTHORS_LOSS_DAYS.end - 1,
            losses.len(),
            ours.show(4),
            100.0 * (ours.mean / authors - 1.0)
        );
    }
    t.push_str(&case_findings(results));
    t.push_str(&rdrl_e_finding(case, n_days, results));
    t.push('\n');
    t
}

/// Each method's final reward error (`MBO − method`, same seed) seed by seed: the spread
/// behind the means. Empty unless MBO ran more than one seed.
pub(super) fn seed_errors(results: &[MethodResult]) -> String {
    let Some(mbo) = results.iter().find(|r| r.method == Method::Mbo) else {
        return String::new();
    };
    let seeds: Vec<u64> = mbo.per_seed.iter().map(|s| s.seed).collect();
    if seeds.len() < 2 {
        return String::new();
    }
    let mut t =
        String::from("\nFinal reward error seed by seed (MBO − method, same seed):\n\n| method |");
    for s in &seeds {
        let _ = write!(t, " seed {s} |");
    }
    t.push_str("\n|---|");
    t.push_str(&"---|".repeat(seeds.len()));
    t.push('\n');
    for r in results.iter().filter(|r| r.method != Method::Mbo) {
        let _ = write!(t, "| {} |", r.method.label());
        for &s in &seeds {
            match r.error_at(mbo, s) {
                Some(e) => {
                    let _ = write!(t, " {e:.4} |");
                }
                None => t.push_str(" – |"),
            }
        }
        t.push('\n');
    }
    t
}

/// `seed 0` or `seeds 0, 1`.
pub(super) fn seeds_text(seeds: &[u64]) -> String {
    let v: Vec<String> = seeds.iter().map(|s| s.to_string()).collect();
    format!(
        "seed{} {}",
        if v.len() == 1 { "" } else { "s" },
        v.join(", ")
    )
}

/// Which code computed each run: its code identity (crate version, git commit, a hash of
/// `Cargo.lock`, the CPU features the kernels dispatched to), or, for a run of a vvc
/// before code identities were recorded, that version and the fact.
pub(super) fn code_table(runs: &[Finished]) -> String {
    let mut t = String::from(
        "## The code behind each run\n\n\
         Each run's code identity as its summary records it: crate version @ git commit, \
         a hash of `Cargo.lock`, the CPU features the kernels dispatched to. A run computed \
         by a vvc before code identities were recorded cannot name its code: it says so, \
         with the version it recorded.\n\n\
         | run | run key | code |\n|---|---|---|\n",
    );
    let mut rows: Vec<(&str, &Provenance)> = runs
        .iter()
        .map(|r| (r.summary.name.as_str(), &r.summary.provenance))
        .collect();
    rows.sort_by_key(|(name, _)| *name);
    for (name, p) in rows {
        let code = match &p.code {
            Some(c) => c.describe(),
            None => format!("before code identities (vvc {})", p.vvc_version),
        };
        let _ = writeln!(t, "| {name} | {} | {code} |", p.short_key());
    }
    t.push('\n');
    t
}
