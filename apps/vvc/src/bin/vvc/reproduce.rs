//! `vvc reproduce`: the grid of the paper's simulations, resumable and shardable, then
//! the report; `vvc report DIR`: the report alone, merged from any finished runs.

use crate::outln;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use vvc::experiment::{
    execute, finished_in, parse_shard, plan, seconds_left, seconds_on_jobs, shard, units,
    write_report, GridSpec, Preset, RunState, Sealed, StepCount, Unit,
};

use crate::progress::{hms, Progress};
use crate::train::RunFlags;

/// Arguments of `vvc reproduce`.
#[derive(clap::Args)]
pub struct Args {
    /// Cases (embedded names or .m files), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "case33bw", value_parser = crate::train::case_name)]
    cases: Vec<String>,
    /// Training days (default: the preset's).
    #[arg(long)]
    days: Option<usize>,
    /// Seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// Parallel runs on this machine (1 to 64, as `ess`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=64))]
    jobs: u16,
    /// Settings preset: `quick` (minutes) or `paper` (the full 300-day grid with the λ sweep).
    #[arg(long, value_enum, default_value_t = Preset::Quick)]
    preset: Preset,
    /// Include the λ sweep 0.1 … 1.0 of RDRL and BRDRL (on by default with `--preset paper`).
    #[arg(long)]
    sweep: Option<bool>,
    /// Include the IEEE 1547 Volt-Var droop and RDRL (λ = 0.5) and BRDRL (λ2 = 0.2) on it
    /// (on by default with `--preset paper`).
    #[arg(long)]
    droop: Option<bool>,
    /// Run only the units of these methods (comma-separated labels as in run names:
    /// mbo, ambo, drl, rdrl-l0.5, rdrl-l1, brdrl-l0.5-0.2, droop, brdrl-droop-l0.5-0.2, …);
    /// default all.
    #[arg(long, value_delimiter = ',')]
    methods: Vec<String>,
    /// Run only slice K of N of the grid (1-based, e.g. a Slurm array task); merge with `vvc report`.
    #[arg(long)]
    shard: Option<String>,
    /// Inputs, output folder and execution settings (shared with `vvc train`).
    #[command(flatten)]
    common: RunFlags,
    /// Run nothing: list every run of the grid with where it stands in `--out` (finished,
    /// resumable, in conflict, to do) and the wall time left, priced by the finished runs.
    #[arg(long)]
    plan: bool,
}

/// Runs the command.
pub fn run_cmd(args: &Args) -> Result<()> {
    let jobs = usize::from(args.jobs);
    runs::args::refuse_repeats("--cases", &args.cases).map_err(anyhow::Error::msg)?;
    runs::args::refuse_repeats("--seeds", &args.seeds).map_err(anyhow::Error::msg)?;
    args.common.check()?;
    if let Some(days) = args.days {
        if days == 0 || days > vvc::experiment::config::MAX_DAYS {
            bail!(
                "--days {days} must be in 1..={}",
                vvc::experiment::config::MAX_DAYS
            );
        }
    }
    let spec = GridSpec {
        cases: args.cases.clone(),
        seeds: args.seeds.clone(),
        preset: args.preset,
        days: args.days,
        sweep: args.sweep.unwrap_or(args.preset == Preset::Paper),
        droop: args.droop.unwrap_or(args.preset == Preset::Paper),
        profile: args.common.profile.clone(),
        devices: args.common.devices()?,
    };
    let mut todo = units(&spec);
    if let Some(threads) = args.common.threads {
        for run in todo.iter_mut().flat_map(|u| u.runs.iter_mut()) {
            run.sac.threads = threads;
        }
    }
    if !args.methods.is_empty() {
        let mut known: Vec<String> = todo.iter().map(|u| u.runs[0].method.label()).collect();
        known.dedup();
        if let Some(bad) = args.methods.iter().find(|m| !known.contains(m)) {
            bail!(
                "--methods: `{bad}` is not a method of this grid ({})",
                known.join(", ")
            );
        }
        todo.retain(|u| args.methods.contains(&u.runs[0].method.label()));
    }
    if let Some(s) = &args.shard {
        let (k, n) = parse_shard(s).map_err(anyhow::Error::msg)?;
        todo = shard(todo, k, n);
    }
    if todo.is_empty() {
        eprintln!(
            "shard {}: no units of this grid fall into this shard; nothing to do",
            args.shard.as_deref().unwrap_or("")
        );
        return Ok(());
    }
    if args.plan {
        return print_plan(&todo, args);
    }
    let total: StepCount = todo.iter().map(|u| u.steps()).sum();
    // A boost's first stage is a run of its own.
    let runs: usize = todo
        .iter()
        .flat_map(|u| &u.runs)
        .map(|r| 1 + usize::from(r.first_stage().is_some()))
        .sum();
    eprintln!(
        "{runs} runs in {} units on {} jobs → {}",
        todo.len(),
        jobs,
        args.common.out.display()
    );
    let bar = Progress::new(total, jobs, "reproduce");
    let started = Instant::now();
    let (summaries, errors) = execute(
        &todo,
        jobs,
        &args.common.context(&|n| bar.inc(n), &|m| bar.notice(m)),
    );
    bar.finish();
    eprintln!(
        "{} of {} units finished in {:.1} s",
        summaries.len(),
        todo.len(),
        started.elapsed().as_secs_f64()
    );
    for e in &errors {
        eprintln!("error: {e}");
    }
    let files = write_report(&args.common.out)?;
    outln!("report: {}", files.markdown.display())?;
    outln!(
        "plots:  {}/figures/ ({} SVG), and one folder per run under {}",
        args.common.out.display(),
        files.figures.len(),
        args.common.out.display()
    )?;
    if !errors.is_empty() {
        bail!("{} of the runs failed", errors.len());
    }
    Ok(())
}

/// `--plan`: one line per run (state, steps left, time left, name), then the totals.
fn print_plan(todo: &[Unit], args: &Args) -> Result<()> {
    if !args.common.out.is_dir() {
        eprintln!(
            "{} does not exist: nothing has run there yet",
            args.common.out.display()
        );
    }
    let planned = plan(todo, &args.common.out)?;
    if planned
        .iter()
        .any(|p| matches!(p.state, RunState::StageMissing(_)))
    {
        outln!(
            "`no stage`: a finished first stage whose stage.safetensors was not kept (landed results): \
             the boost recomputes the stage beside it and checks it against the stored days.csv"
        )?;
    }
    let left = seconds_left(&planned, &finished_in(&args.common.out));
    let (mut finished, mut resumable, mut conflicts, mut to_do) = (0, 0, 0, 0);
    let (mut steps, mut seconds, mut unpriced) = (StepCount::default(), 0.0, 0);
    outln!(
        "{:<10} {:>14} {:>9}  run",
        "state",
        "steps left",
        "time left"
    )?;
    for (p, t) in planned.iter().zip(&left) {
        let total = p.cfg.own_steps().total();
        let pending = p.steps_left();
        let (state, steps_text) = match &p.state {
            RunState::Finished(_) => {
                finished += 1;
                ("finished", "–".to_string())
            }
            RunState::Conflict { reason } => {
                conflicts += 1;
                outln!(
                    "{:<10} {:>14} {:>9}  {} ({reason})",
                    "conflict",
                    "–",
                    "–",
                    p.cfg.name()
                )?;
                continue;
            }
            RunState::Corrupt { reason } => {
                to_do += 1;
                outln!(
                    "{:<10} {:>14} {:>9}  {} ({reason}: moved to quarantine and redone)",
                    "corrupt",
                    total,
                    t.map_or("?".to_string(), hms),
                    p.cfg.name()
                )?;
                steps = steps + pending;
                match t {
                    Some(t) => seconds += t,
                    None => unpriced += 1,
                }
                continue;
            }
            RunState::StageMissing(_) => {
                to_do += 1;
                ("no stage", format!("{total} (stage)"))
            }
            RunState::Resumable { .. } => {
                resumable += 1;
                ("resumable", format!("{} of {total}", pending.total()))
            }
            RunState::ToDo => {
                to_do += 1;
                ("to do", total.to_string())
            }
        };
        let time = match (&p.state, t) {
            (RunState::Finished(_), _) => "–".to_string(),
            (_, Some(t)) => hms(*t),
            (_, None) => "?".to_string(),
        };
        if !matches!(p.state, RunState::Finished(_)) {
            steps = steps + pending;
            match t {
                Some(t) => seconds += t,
                None => unpriced += 1,
            }
        }
        outln!("{state:<10} {steps_text:>14} {time:>9}  {}", p.cfg.name())?;
    }
    outln!(
        "\n{finished} finished, {resumable} resumable, {conflicts} in conflict, {to_do} to do in {}",
        args.common.out.display()
    )?;
    if resumable + to_do > 0 {
        let unpriced = match unpriced {
            0 => String::new(),
            n => format!(
                "; {n} run{} unpriced (no finished run of its case and length prices it)",
                if n == 1 { "" } else { "s" }
            ),
        };
        outln!(
            "left: {} learning and {} other steps, ≈ {} of one job at the finished runs' rates, \
             ≈ {} on {} jobs as they would take the units{unpriced}",
            steps.learning,
            steps.plain,
            hms(seconds),
            hms(seconds_on_jobs(
                todo,
                &planned,
                &left,
                usize::from(args.jobs)
            )),
            args.jobs
        )?;
    }
    if conflicts > 0 {
        bail!(
            "{conflicts} runs in {} hold results of other inputs or settings",
            args.common.out.display()
        );
    }
    Ok(())
}

/// Arguments of `vvc report`.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// A directory of runs (shards' outputs copied together are fine).
    dir: PathBuf,
}

/// Runs `vvc report`.
pub fn report_cmd(args: &ReportArgs) -> Result<()> {
    let files = write_report(&args.dir)?;
    outln!(
        "report: {}\nfigures: {}",
        files.markdown.display(),
        files.figures.len()
    )?;
    Ok(())
}

/// Arguments of `vvc seal`.
#[derive(clap::Args)]
pub struct SealArgs {
    /// A directory of runs written by an earlier vvc (e.g. results/paper): before
    /// manifests, or under the run keys of the keying before today's.
    dir: PathBuf,
}

/// Runs `vvc seal`: brings every finished run of an earlier store in `dir` up to today's
/// (from its own `config.toml`): writes the manifest of a run before manifests, moves a
/// run under the previous keying's run key to today's; recomputes no number.
pub fn seal_cmd(args: &SealArgs) -> Result<()> {
    let mut folders: Vec<PathBuf> = std::fs::read_dir(&args.dir)?
        .filter_map(|e| Some(e.ok()?.path()))
        .filter(|p| p.join("summary.json").is_file())
        .collect();
    folders.sort();
    let (mut sealed, mut rekeyed, mut already) = (0, 0, 0);
    for dir in folders {
        let path = dir.join("config.toml");
        let text = grid::input::read_text(&path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let cfg = vvc::experiment::RunConfig::from_toml(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        if cfg.name() != dir.file_name().unwrap_or_default().to_string_lossy() {
            bail!(
                "{}: its configuration names the run {}",
                dir.display(),
                cfg.name()
            );
        }
        match vvc::experiment::seal_finished(&cfg, &args.dir)? {
            Sealed::Sealed => sealed += 1,
            Sealed::Rekeyed => rekeyed += 1,
            Sealed::Current => already += 1,
        }
    }
    outln!(
        "{sealed} runs sealed, {rekeyed} moved to today's run keys, {already} were current, in {}",
        args.dir.display()
    )?;
    Ok(())
}
