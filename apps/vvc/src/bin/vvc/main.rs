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

/// Every subcommand lets a value start with `-` (`--days -1`), so that a negative number
/// reaches the flag's own check and its message ("--days: invalid value '-1'") instead of
/// clap's "unexpected argument '-1'".
#[derive(Subcommand)]
enum Command {
    /// AC power flow (Newton-Raphson) of a case at its nominal loads.
    #[command(allow_negative_numbers = true)]
    Powerflow(powerflow::Args),
    /// Model-based OPF base policy (MBO or AMBO, DistFlow SOCP) for one scenario.
    #[command(allow_negative_numbers = true)]
    Opf(opf::Args),
    /// Train (or evaluate) one method on one case; results in runs/<name>/.
    #[command(allow_negative_numbers = true)]
    Train(train::Args),
    /// Run the grid of the paper's simulations (resumable, shardable) and write the report.
    #[command(allow_negative_numbers = true)]
    Reproduce(reproduce::Args),
    /// Merge finished runs (e.g. shards) into report.md and figures.
    #[command(allow_negative_numbers = true)]
    Report(reproduce::ReportArgs),
    /// Write the manifests of finished runs of a vvc before manifests (migration; recomputes nothing).
    #[command(allow_negative_numbers = true)]
    Seal(reproduce::SealArgs),
}

/// `println!` that returns the write's error instead of panicking on it: with `?`, a
/// closed pipe (`vvc opf --json | head -c 100`) ends the command, which `main` then treats
/// as a normal end of output.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)
    }};
}
pub(crate) use outln;

/// Whether `e` is (caused by) a write to a closed pipe.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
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
        Command::Seal(args) => reproduce::seal_cmd(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader stopped reading (`| head`): the output ends there, quietly.
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
