//! The `ess` command line: train one method, reproduce the comparison, write the report.
//! Errors go to stderr with a non-zero exit status.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};

use ess::experiment::report::{read_runs, write_report};
use ess::experiment::{
    run, EvalSet, Learning, Method, Preset, RawRun, Reproduction, RunConfig, RunContext, World,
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
    /// Write report.md and curves.svg from the finished runs in a folder.
    Report(StoreArgs),
}

/// Where runs live and how they resume.
#[derive(Args, Clone)]
struct StoreArgs {
    /// Output folder of the runs.
    #[arg(long, default_value = "runs/ess")]
    out: PathBuf,
}

#[derive(Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    store: StoreArgs,
    /// Minimum seconds between checkpoints of a learning run (at day boundaries).
    #[arg(long, default_value_t = 60.0)]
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

#[derive(Args)]
struct TrainArgs {
    /// The task.
    #[arg(long, value_enum, default_value = "rl-adn")]
    task: TaskArg,
    /// The method.
    #[arg(long, value_enum)]
    method: MethodArg,
    /// Seed (learning methods).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// λ of RDRL, or of BRDRL's second stage.
    #[arg(long)]
    lambda: Option<f32>,
    /// λ of BRDRL's first stage (its RDRL run must be finished in the same folder).
    #[arg(long)]
    first_lambda: Option<f32>,
    /// Training days.
    #[arg(long, default_value_t = 1000)]
    days: u64,
    /// BRDRL: training days of its first (RDRL) stage, when they differ from --days.
    #[arg(long)]
    first_days: Option<u64>,
    /// Width of the hidden layers.
    #[arg(long, default_value_t = 64)]
    hidden: usize,
    /// Days before the first update.
    #[arg(long, default_value_t = 10)]
    learning_starts_days: u64,
    /// A learning-curve point on the validation days every this many days.
    #[arg(long, default_value_t = 50)]
    eval_every_days: u64,
    /// SAC updates per environment step.
    #[arg(long, default_value_t = 2)]
    updates_per_step: usize,
    /// Factor on the rewards the critics regress.
    #[arg(long, default_value_t = 0.1)]
    reward_scale: f64,
    /// Initial SAC temperature α₀.
    #[arg(long, default_value_t = 0.1)]
    init_alpha: f64,
    /// Evaluate on the validation days (every tenth training day) instead of the test days.
    #[arg(long)]
    validation: bool,
    /// Only the first N evaluation days.
    #[arg(long)]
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
    /// Runs carried out at once.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// List the runs and where each stands, and run nothing.
    #[arg(long)]
    plan: bool,
    #[command(flatten)]
    run: RunArgs,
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
            let eta = (of - day) as f64 * 96.0 / rate.max(1e-9);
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
    let cfg = RunConfig::new(RawRun {
        task: args.task.into(),
        method,
        seed: args.seed,
        lambda: args.lambda,
        first_lambda: args.first_lambda,
        first_days: args.first_days,
        learning: method.learns().then_some(Learning {
            days: args.days,
            hidden: args.hidden,
            learning_starts_days: args.learning_starts_days,
            eval_every_days: args.eval_every_days,
            updates_per_step: args.updates_per_step,
            reward_scale: args.reward_scale,
            init_alpha: args.init_alpha,
        }),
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
    println!(
        "{}: {} days, saving {:.2} €, penalty {:.3}, {} violation steps, {:.2} MWh moved ({:.0} s)",
        s.name,
        s.days,
        s.saving_eur,
        s.voltage_penalty,
        s.violation_steps,
        s.energy_moved_mwh,
        s.wall_s
    );
    Ok(())
}

fn reproduce(args: ReproduceArgs) -> Result<()> {
    let mut preset = Preset::named(&args.preset).map_err(anyhow::Error::msg)?;
    if !args.tasks.is_empty() {
        preset = preset.on_tasks(args.tasks.iter().map(|&t| t.into()).collect());
    }
    let repro = Reproduction::new(&preset).map_err(anyhow::Error::msg)?;
    if args.plan {
        let out = &args.run.store.out;
        println!(
            "preset `{}`: {} runs into {}",
            preset.name,
            repro.tasks.len(),
            out.display()
        );
        // A task that waits is named once the runs it waits for have finished.
        let mut finished: Vec<Option<ess::experiment::RunSummary>> = Vec::new();
        for t in &repro.tasks {
            let deps: Option<Vec<_>> = t.deps.iter().map(|&d| finished[d].clone()).collect();
            let name = deps.and_then(|d| t.config_given(&d).ok()).map(|c| c.name());
            let (shown, state) = match &name {
                None => (t.label.clone(), "waits".to_string()),
                Some(n) if out.join(n).join("manifest.json").exists() => {
                    (n.clone(), "finished".into())
                }
                Some(n) if out.join(n).join("checkpoint.json").exists() => {
                    (n.clone(), "partial".into())
                }
                Some(n) => (n.clone(), "to run".into()),
            };
            finished.push(match (&name, state.as_str()) {
                (Some(n), "finished") => ess::experiment::run::read_summary(&out.join(n), n).ok(),
                _ => None,
            });
            let after = t
                .deps
                .iter()
                .map(|d| repro.tasks[*d].label.as_str())
                .collect::<Vec<_>>();
            let after = if after.is_empty() {
                String::new()
            } else {
                format!(" (after {})", after.join(", "))
            };
            println!("  {shown:<34} {state}{after}");
        }
        return Ok(());
    }
    let world = World::embedded()?;
    let progress = progress_printer();
    let notice = |m: &str| eprintln!("{m}");
    let started = Instant::now();
    let done = repro.execute(&world, &context(&args.run, &progress, &notice), args.jobs)?;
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
    println!("{md}");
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
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
