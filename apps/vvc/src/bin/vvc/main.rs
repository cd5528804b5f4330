//! The `vvc` command line: power flow, OPF base policies, training and the paper's
//! experiments. Errors go to stderr with a non-zero exit status.

mod opf;
mod powerflow;
mod progress;
mod reproduce;
mod train;

use clap::{Parser, Subcommand};

/// Inverter-based Volt-Var control with residual deep reinforcement learning.
#[derive(Parser)]
#[command(name = "vvc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// AC power flow (Newton-Raphson) of a case at its nominal loads.
    Powerflow(powerflow::Args),
    /// Model-based OPF base policy (MBO or AMBO, DistFlow SOCP) for one scenario.
    Opf(opf::Args),
    /// Train (or evaluate) one method on one case; results in runs/<name>/.
    Train(train::Args),
    /// Run the grid of the paper's simulations (resumable, shardable) and write the report.
    Reproduce(reproduce::Args),
    /// Merge finished runs (e.g. shards) into report.md and figures.
    Report(reproduce::ReportArgs),
}

fn main() -> std::process::ExitCode {
    // Training runs one thread per job; two cores are better spent on parallel runs.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Powerflow(args) => powerflow::run(&args),
        Command::Opf(args) => opf::run(&args),
        Command::Train(args) => train::run_cmd(&args),
        Command::Reproduce(args) => reproduce::run_cmd(&args),
        Command::Report(args) => reproduce::report_cmd(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
