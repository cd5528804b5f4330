//! The `vvc` command line: power flow, OPF base policies, training and the paper's
//! experiments. Errors go to stderr with a non-zero exit status.

mod opf;
mod powerflow;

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
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Powerflow(args) => powerflow::run(&args),
        Command::Opf(args) => opf::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
