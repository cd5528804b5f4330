//! `vvc train`: one method on one case, into `runs/<name>/`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use vvc::experiment::{run, Method, Preset, RunConfig, RunContext};

use crate::progress::steps_bar;

/// Arguments of `vvc train`.
#[derive(clap::Args)]
pub struct Args {
    /// An embedded case (case33bw, case69, case118zh) or a MATPOWER .m file.
    #[arg(long, default_value = "case33bw")]
    case: String,
    /// mbo, ambo, drl, rdrl, rdrl-e or brdrl.
    #[arg(long, default_value = "rdrl")]
    method: String,
    /// Residual scale λ of RDRL, or of BRDRL's first stage.
    #[arg(long, default_value_t = 0.5)]
    lambda: f64,
    /// Residual scale of BRDRL's boosting stage.
    #[arg(long, default_value_t = 0.2)]
    lambda2: f64,
    /// Training days (default: the preset's).
    #[arg(long)]
    days: Option<usize>,
    /// Seed of scenarios, networks and exploration.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Settings preset.
    #[arg(long, value_enum, default_value_t = Preset::Paper)]
    preset: Preset,
    /// A TOML run configuration (as written to runs/<name>/config.toml); replaces the
    /// flags above.
    #[arg(long)]
    config: Option<PathBuf>,
    /// A load/generation profile CSV (columns `load`, `gen`; 96 rows a day) instead of the
    /// embedded 401-day profile.
    #[arg(long)]
    profile: Option<String>,
    /// Output directory.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
}

/// Runs the command.
pub fn run_cmd(args: &Args) -> Result<()> {
    let cfg: RunConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("{}: invalid run configuration", path.display()))?
        }
        None => {
            let method = Method::parse(&args.method, args.lambda, args.lambda2)
                .map_err(anyhow::Error::msg)?;
            RunConfig {
                profile: args.profile.clone(),
                ..args
                    .preset
                    .run_config(&args.case, method, args.seed, args.days)
            }
        }
    };
    cfg.validate().map_err(anyhow::Error::msg)?;
    let total = cfg.env.days as u64 * 96 * if cfg.first_stage().is_some() { 2 } else { 1 };
    let bar = steps_bar(total, &cfg.name());
    let summary = run(
        &cfg,
        &RunContext {
            out_dir: &args.out,
            progress: &bar,
        },
    )?;
    bar.finish_and_clear();
    println!(
        "{}: {} steps in {:.1} s ({:.1} steps/s)\nfinal {} days: reward {:.4}/day, loss {:.2} kW, violation {:.5}/day\nresults in {}",
        summary.name,
        summary.steps,
        summary.wall_s,
        summary.steps_per_s,
        summary.final_days,
        summary.final_test_reward,
        summary.final_test_loss_kw,
        summary.final_test_violation,
        args.out.join(&summary.name).display()
    );
    Ok(())
}
