//! The `ess` command line: train one method, reproduce the comparison, write the report.
//! Errors go to stderr with a non-zero exit status; a closed or full standard output is
//! not a crash (a closed pipe, as `| head` leaves it, ends the command quietly).

use std::collections::HashMap;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use ess::experiment::report::{read_runs, write_report};
use ess::experiment::{
    run, standing, EvalSet, Learning, Method, Preset, RawRun, Reproduction, RunConfig, RunContext,
    RunSummary, Standing, World,
};
use ess::task::Task;

/// Battery dispatch on RL-ADN's 34-node feeder with residual deep RL.
#[derive(Parser)]
#[command(name = "ess", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train (or evaluate) one method; results in <out>/<run name>/.
    Train(TrainArgs),
    /// Run a preset's comparison (resumable) and write the report.
    Reproduce(ReproduceArgs),
    /// Write report.md and the curves from the finished runs in a folder.
    Report(StoreArgs),
}

/// Where runs live and how they resume.
#[derive(Args, Clone)]
struct StoreArgs {
    /// Output folder of the runs.
    #[arg(long, default_value = "runs/ess")]
    out: PathBuf,
}

/// Seconds ≥ 0, finite.
fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|e| format!("`{s}` is not a number: {e}"))?;
    if (0.0..=1e7).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s} is not a number of seconds in [0, 1e7]"))
    }
}

#[derive(Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    store: StoreArgs,
    /// Minimum seconds between checkpoints of a learning run (at day boundaries).
    #[arg(long, default_value_t = 60.0, value_parser = seconds, allow_negative_numbers = true)]
    checkpoint_every: f64,
    /// Resume checkpoints written by other code (another commit, Cargo.lock or CPU).
    #[arg(long)]
    resume_other_code: bool,
}

#[derive(Copy, Clone, ValueEnum)]
enum MethodArg {
    Oracle,
    OracleBand,
    Mpc,
    Drain,
    Sac,
    Rdrl,
    Brdrl,
}

#[derive(Copy, Clone, ValueEnum)]
enum TaskArg {
    /// RL-ADN's task: present price only, free end of day.
    RlAdn,
    /// Day-ahead prices known, each day ends at its start energy.
    DayAhead,
}

impl From<TaskArg> for Task {
    fn from(t: TaskArg) -> Task {
        match t {
            TaskArg::RlAdn => Task::RlAdn,
            TaskArg::DayAhead => Task::DayAhead,
        }
    }
}

/// The learning settings of `ess train`; each is refused for a method that does not
/// learn (a setting that would be ignored is an error, never dropped).
#[derive(Args)]
struct LearningArgs {
    /// Training days [default: 1000].
    #[arg(long, allow_negative_numbers = true)]
    days: Option<u64>,
    /// Width of the hidden layers [default: 64].
    #[arg(long, allow_negative_numbers = true)]
    hidden: Option<usize>,
    /// Days before the first update [default: 10].
    #[arg(long, allow_negative_numbers = true)]
    learning_starts_days: Option<u64>,
    /// A learning-curve point on the validation days every this many days [default: 50].
    #[arg(long, allow_negative_numbers = true)]
    eval_every_days: Option<u64>,
    /// SAC updates per environment step [default: 2].
    #[arg(long, allow_negative_numbers = true)]
    updates_per_step: Option<usize>,
    /// Factor on the rewards the critics regress [default: 0.1].
    #[arg(long, allow_negative_numbers = true)]
    reward_scale: Option<f64>,
    /// Initial SAC temperature α₀ [default: 0.1].
    #[arg(long, allow_negative_numbers = true)]
    init_alpha: Option<f64>,
}

impl LearningArgs {
    /// The flags given, by name.
    fn given(&self) -> Vec<&'static str> {
        [
            ("--days", self.days.is_some()),
            ("--hidden", self.hidden.is_some()),
            (
                "--learning-starts-days",
                self.learning_starts_days.is_some(),
            ),
            ("--eval-every-days", self.eval_every_days.is_some()),
            ("--updates-per-step", self.updates_per_step.is_some()),
            ("--reward-scale", self.reward_scale.is_some()),
            ("--init-alpha", self.init_alpha.is_some()),
        ]
        .into_iter()
        .filter_map(|(n, g)| g.then_some(n))
        .collect()
    }

    /// The settings, with the full preset's defaults where a flag is absent.
    fn learning(&self) -> Learning {
        let d = Preset::full().learning;
        Learning {
            days: self.days.unwrap_or(d.days),
            hidden: self.hidden.unwrap_or(d.hidden),
            learning_starts_days: self.learning_starts_days.unwrap_or(d.learning_starts_days),
            eval_every_days: self.eval_every_days.unwrap_or(d.eval_every_days),
            updates_per_step: self.updates_per_step.unwrap_or(d.updates_per_step),
            reward_scale: self.reward_scale.unwrap_or(d.reward_scale),
            init_alpha: self.init_alpha.unwrap_or(d.init_alpha),
        }
    }
}

#[derive(Args)]
struct TrainArgs {
    /// The task.
    #[arg(long, value_enum, default_value = "rl-adn")]
    task: TaskArg,
    /// The method.
    #[arg(long, value_enum)]
    method: MethodArg,
    /// Seed (learning methods).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// λ of RDRL, or of BRDRL's second stage.
    #[arg(long, allow_negative_numbers = true)]
    lambda: Option<f32>,
    /// λ of BRDRL's first stage (its RDRL run must be finished in the same folder).
    #[arg(long, allow_negative_numbers = true)]
    first_lambda: Option<f32>,
    /// BRDRL: training days of its first (RDRL) stage, when they differ from --days.
    #[arg(long, allow_negative_numbers = true)]
    first_days: Option<u64>,
    #[command(flatten)]
    learning: LearningArgs,
    /// Evaluate on the validation days (every tenth training day) instead of the test days.
    #[arg(long)]
    validation: bool,
    /// Only the first N evaluation days.
    #[arg(long, allow_negative_numbers = true)]
    eval_limit: Option<usize>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
struct ReproduceArgs {
    /// `quick` (about a minute) or `full` (the committed results: hours).
    #[arg(long, default_value = "quick")]
    preset: String,
    /// Only these tasks (default: the preset's, both).
    #[arg(long, value_enum, value_delimiter = ',')]
    tasks: Vec<TaskArg>,
    /// Runs carried out at once (1 to 64).
    #[arg(long, default_value_t = 2, allow_negative_numbers = true,
          value_parser = clap::value_parser!(u16).range(1..=64))]
    jobs: u16,
    /// List the runs and where each stands, and run nothing.
    #[arg(long)]
    plan: bool,
    #[command(flatten)]
    run: RunArgs,
}

/// Standard output was closed (`| head`): the command stops quietly.
#[derive(Debug, thiserror::Error)]
#[error("standard output was closed")]
struct PipeClosed;

/// Writes `text` and a newline to standard output; a closed pipe is [`PipeClosed`], any
/// other failure (a full disk, `/dev/full`) an error naming it.
fn say(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(PipeClosed.into()),
        Err(e) => Err(anyhow::Error::new(e).context("cannot write to standard output")),
    }
}

/// Prints a progress line per run at most every ten seconds: days, rate and ETA.
fn progress_printer() -> impl Fn(&str, u64, u64, f64) + Sync {
    let last: Mutex<HashMap<String, Instant>> = Mutex::new(HashMap::new());
    move |name, day, of, rate| {
        let mut last = last.lock().unwrap_or_else(|e| e.into_inner());
        let due = last
            .get(name)
            .is_none_or(|t| t.elapsed().as_secs_f64() >= 10.0);
        if due || day == of {
            last.insert(name.to_string(), Instant::now());
            let eta = of.saturating_sub(day) as f64 * 96.0 / rate.max(1e-9);
            eprintln!(
                "{name}: day {day}/{of} · {rate:.0} steps/s · ETA {:.0} min",
                eta / 60.0
            );
        }
    }
}

fn context<'a>(
    args: &'a RunArgs,
    progress: &'a (dyn Fn(&str, u64, u64, f64) + Sync),
    notice: &'a (dyn Fn(&str) + Sync),
) -> RunContext<'a> {
    RunContext {
        out_dir: &args.store.out,
        progress,
        notice,
        checkpoint_every_s: args.checkpoint_every,
        allow_other_code: args.resume_other_code,
    }
}

fn train(args: TrainArgs) -> Result<()> {
    let method = match args.method {
        MethodArg::Oracle => Method::Oracle,
        MethodArg::OracleBand => Method::OracleBand,
        MethodArg::Mpc => Method::Mpc,
        MethodArg::Drain => Method::Drain,
        MethodArg::Sac => Method::Sac,
        MethodArg::Rdrl => Method::Rdrl,
        MethodArg::Brdrl => Method::Brdrl,
    };
    let given = args.learning.given();
    if !method.learns() && !given.is_empty() {
        anyhow::bail!(
            "invalid run: method `{}` does not train: {} would be ignored",
            method.name(),
            given.join(", ")
        );
    }
    let cfg = RunConfig::new(RawRun {
        task: args.task.into(),
        method,
        seed: args.seed,
        lambda: args.lambda,
        first_lambda: args.first_lambda,
        first_days: args.first_days,
        learning: method.learns().then(|| args.learning.learning()),
        eval: if args.validation {
            EvalSet::Validation
        } else {
            EvalSet::Test
        },
        eval_limit: args.eval_limit,
    })
    .map_err(anyhow::Error::msg)
    .context("invalid run")?;
    let world = World::embedded()?;
    let progress = progress_printer();
    let notice = |m: &str| eprintln!("{m}");
    let s = run(&cfg, &world, &context(&args.run, &progress, &notice))?;
    say(&format!(
        "{}: {} days, saving {:.2} €, penalty {:.3}, {} violation steps, {:.2} MWh moved ({:.0} s)",
        s.name,
        s.days,
        s.saving_eur,
        s.voltage_penalty,
        s.violation_steps,
        s.energy_moved_mwh,
        s.wall_s
    ))
}

/// `--plan`: where each run of the reproduction stands in the output folder, as the
/// store finds it (a waiting run is named once the runs it waits for have finished).
fn plan(repro: &Reproduction, preset: &Preset, args: &RunArgs) -> Result<()> {
    let out = &args.store.out;
    let world = World::embedded()?;
    say(&format!(
        "preset `{}`: {} runs into {}",
        preset.name,
        repro.tasks.len(),
        out.display()
    ))?;
    let mut finished: Vec<Option<RunSummary>> = Vec::new();
    for t in &repro.tasks {
        let deps: Option<Vec<_>> = t.deps.iter().map(|&d| finished[d].clone()).collect();
        let cfg = deps.and_then(|d| t.config_given(&d).ok());
        let (shown, state, summary) = match &cfg {
            None => (t.label.clone(), "waits".to_string(), None),
            Some(c) => {
                let (state, summary) = match standing(c, &world, out, args.resume_other_code)? {
                    Standing::Finished(s) => ("finished".to_string(), Some(*s)),
                    Standing::Resumable(steps) => (
                        format!("resumable after {} training days", steps / 96),
                        None,
                    ),
                    Standing::Conflict(why) => (format!("in conflict (left alone): {why}"), None),
                    Standing::Damaged(why) => {
                        (format!("damaged (to quarantine and redo): {why}"), None)
                    }
                    Standing::ToRun => ("to run".to_string(), None),
                };
                (c.name(), state, summary)
            }
        };
        finished.push(summary);
        let after: Vec<&str> = t
            .deps
            .iter()
            .map(|d| repro.tasks[*d].label.as_str())
            .collect();
        let after = if after.is_empty() {
            String::new()
        } else {
            format!(" (after {})", after.join(", "))
        };
        say(&format!("  {shown:<40} {state}{after}"))?;
    }
    Ok(())
}

fn reproduce(args: ReproduceArgs) -> Result<()> {
    let mut preset = Preset::named(&args.preset).map_err(anyhow::Error::msg)?;
    if !args.tasks.is_empty() {
        let tasks: Vec<Task> = args.tasks.iter().map(|&t| t.into()).collect();
        let names: Vec<&str> = tasks.iter().map(|t| t.name()).collect();
        runs::args::refuse_repeats("--tasks", &names).map_err(anyhow::Error::msg)?;
        preset = preset.on_tasks(tasks);
    }
    let repro = Reproduction::new(&preset).map_err(anyhow::Error::msg)?;
    if args.plan {
        return plan(&repro, &preset, &args.run);
    }
    let world = World::embedded()?;
    let progress = progress_printer();
    let notice = |m: &str| eprintln!("{m}");
    let started = Instant::now();
    let done = repro.execute(
        &world,
        &context(&args.run, &progress, &notice),
        usize::from(args.jobs),
    )?;
    eprintln!(
        "{} runs finished in {:.0} s",
        done.len(),
        started.elapsed().as_secs_f64()
    );
    report(args.run.store)
}

fn report(args: StoreArgs) -> Result<()> {
    let (runs, skipped) = read_runs(&args.out)?;
    for s in skipped {
        eprintln!("skipped {s}");
    }
    let md = write_report(&args.out, &runs)?;
    say(&md)?;
    eprintln!("wrote {}", args.out.join("report.md").display());
    Ok(())
}

fn main() -> std::process::ExitCode {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let result = match Cli::parse().command {
        Command::Train(a) => train(a),
        Command::Reproduce(a) => reproduce(a),
        Command::Report(a) => report(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.is::<PipeClosed>() => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
