//! `vvc train`: one method on one case, into `runs/<name>/`.

use crate::outln;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use vvc::device::load_devices;
use vvc::experiment::{run, BaseKind, Method, Preset, RunConfig, RunContext};

use crate::progress::Progress;

/// Arguments of `vvc train`.
#[derive(clap::Args)]
pub struct Args {
    /// An embedded case (case33bw, case69, case118zh) or a MATPOWER .m file.
    #[arg(long, value_parser = case_name)]
    case: Option<String>,
    /// mbo, ambo, droop, drl, rdrl, rdrl-e or brdrl [default: rdrl].
    #[arg(long)]
    method: Option<String>,
    /// Residual scale λ of RDRL, or of BRDRL's first stage [default: 0.5].
    #[arg(long)]
    lambda: Option<f64>,
    /// Residual scale of BRDRL's boosting stage [default: 0.2].
    #[arg(long)]
    lambda2: Option<f64>,
    /// The base RDRL and BRDRL learn on: `ambo` (the paper's, OPF on the approximate
    /// network) or `droop` (the IEEE 1547 Category B Volt-Var curve, no network model)
    /// [default: ambo].
    #[arg(long)]
    base: Option<String>,
    /// Training days (default: the preset's).
    #[arg(long)]
    days: Option<usize>,
    /// Seed of scenarios, networks and exploration [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Settings preset [default: paper].
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// A TOML run configuration (as written to runs/<name>/config.toml); replaces the
    /// flags above.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Inputs, output folder and execution settings (shared with `vvc reproduce`).
    #[command(flatten)]
    pub common: RunFlags,
}

/// The flags `vvc train` and `vvc reproduce` share: inputs beside the case, where results
/// go, and how runs execute.
#[derive(clap::Args)]
pub struct RunFlags {
    /// A load/generation profile CSV (columns `load`, `gen`; 96 rows a day) instead of the
    /// embedded 401-day profile.
    #[arg(long)]
    pub profile: Option<String>,
    /// Device placements (TOML `[[devices]]` tables or a JSON list); required for any
    /// case that is not one of the embedded feeders.
    #[arg(long)]
    pub devices: Option<PathBuf>,
    /// Output directory; any number of processes (shards, cluster jobs) may share it.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Minimum wall time between two checkpoints of a learning run, seconds (written at
    /// day boundaries; 0 = every simulated day). A rerun of the same command resumes.
    #[arg(long, default_value_t = 60.0, allow_negative_numbers = true)]
    pub checkpoint_every: f64,
    /// Threads of each SAC update, 1 or 2 (the results are the same bits, so a run may be
    /// resumed with another count; 2 helps when fewer runs than cores are left)
    /// [default: the configuration's, 1].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Resume checkpoints written by other code (another commit, Cargo.lock or CPU): the
    /// resumed run then does not continue the exact bits of the interrupted one.
    #[arg(long)]
    pub resume_other_code: bool,
}

impl RunFlags {
    /// Checks the flags' values.
    pub fn check(&self) -> Result<()> {
        // The bounds `ess` uses for the same flags.
        if !(0.0..=1e7).contains(&self.checkpoint_every) {
            bail!(
                "--checkpoint-every must be a number of seconds in [0, 1e7], got {}",
                self.checkpoint_every
            );
        }
        if let Some(t) = self.threads.filter(|t| !(1..=2).contains(t)) {
            bail!("--threads must be 1 or 2 (the SAC update uses at most two), got {t}");
        }
        Ok(())
    }

    /// The devices of `--devices`, read.
    pub fn devices(&self) -> Result<Option<Vec<vvc::device::Device>>> {
        Ok(match &self.devices {
            Some(path) => Some(load_devices(path)?),
            None => None,
        })
    }

    /// The run context of these flags, telling progress and notices to `bar`.
    pub fn context<'a>(
        &'a self,
        progress: &'a (dyn Fn(vvc::experiment::Steps) + Sync),
        notice: &'a (dyn Fn(&str) + Sync),
    ) -> RunContext<'a> {
        RunContext {
            out_dir: &self.out,
            progress,
            checkpoint_every_s: self.checkpoint_every,
            notice,
            allow_other_code: self.resume_other_code,
        }
    }
}

/// The value parser of `--case` and `--cases`: refuses an empty name (`--cases a,,b`)
/// before anything runs.
pub fn case_name(s: &str) -> Result<String, String> {
    if s.trim().is_empty() {
        Err("empty case name: give an embedded case (case33bw, case69, case118zh) or a MATPOWER .m file".into())
    } else {
        Ok(s.to_string())
    }
}

/// Runs the command.
pub fn run_cmd(args: &Args) -> Result<()> {
    let mut cfg: RunConfig = match &args.config {
        Some(path) => {
            refuse_with_config(args)?;
            let text = grid::input::read_text(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            RunConfig::from_toml(&text)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("{}: invalid run configuration", path.display()))?
        }
        None => {
            refuse_unused_method_flags(args)?;
            let method = Method::parse(
                args.method.as_deref().unwrap_or("rdrl"),
                args.lambda.unwrap_or(0.5),
                args.lambda2.unwrap_or(0.2),
                BaseKind::parse(args.base.as_deref().unwrap_or("ambo"))
                    .map_err(anyhow::Error::msg)?,
            )
            .map_err(anyhow::Error::msg)?;
            RunConfig {
                profile: args.common.profile.clone(),
                devices: args.common.devices()?,
                ..args.preset.unwrap_or(Preset::Paper).run_config(
                    args.case.as_deref().unwrap_or("case33bw"),
                    method,
                    args.seed.unwrap_or(0),
                    args.days,
                )
            }
        }
    };
    args.common.check()?;
    if let Some(t) = args.common.threads {
        if !cfg.method.learns() {
            bail!(
                "--threads sets the SAC update's threads; method `{}` learns nothing: drop it",
                cfg.method.label()
            );
        }
        cfg.sac.threads = t;
    }
    cfg.validate().map_err(anyhow::Error::msg)?;
    let bar = Progress::new(cfg.steps(), 1, &cfg.name());
    let summary = run(
        &cfg,
        &args.common.context(&|n| bar.inc(n), &|m| bar.notice(m)),
    )?;
    bar.finish();
    outln!(
        "{}: {} steps in {:.1} s ({:.1} steps/s)\nfinal {} days: reward {:.4}/day, loss {:.2} kW, violation {:.5}/day\nresults in {}",
        summary.name,
        summary.steps,
        summary.wall_s,
        summary.steps_per_s,
        summary.final_days,
        summary.final_test_reward,
        summary.final_test_loss_kw,
        summary.final_test_violation,
        args.common.out.join(&summary.name).display()
    )?;
    Ok(())
}

/// A method flag the chosen method does not read is an error, not silently dropped (the
/// rule of the configuration files): `--lambda` is RDRL's and BRDRL's (RDRL-E's λ is 1),
/// `--lambda2` BRDRL's, `--base` the residual methods'.
fn refuse_unused_method_flags(args: &Args) -> Result<()> {
    let method = args.method.as_deref().unwrap_or("rdrl");
    let takes = |flag: &str| match flag {
        "--lambda" => matches!(method, "rdrl" | "brdrl"),
        "--lambda2" => method == "brdrl",
        _ => matches!(method, "rdrl" | "rdrl-e" | "brdrl"),
    };
    for (flag, given) in [
        ("--lambda", args.lambda.is_some()),
        ("--lambda2", args.lambda2.is_some()),
        ("--base", args.base.is_some()),
    ] {
        if given && !takes(flag) {
            bail!("{flag} does not apply to method `{method}`: drop it (refused, never ignored)");
        }
    }
    Ok(())
}

/// With `--config` the file is the whole run: a flag that would change it is an error,
/// not silently ignored.
fn refuse_with_config(args: &Args) -> Result<()> {
    let given: Vec<&str> = [
        ("--case", args.case.is_some()),
        ("--method", args.method.is_some()),
        ("--lambda", args.lambda.is_some()),
        ("--lambda2", args.lambda2.is_some()),
        ("--base", args.base.is_some()),
        ("--days", args.days.is_some()),
        ("--seed", args.seed.is_some()),
        ("--preset", args.preset.is_some()),
        ("--profile", args.common.profile.is_some()),
        ("--devices", args.common.devices.is_some()),
    ]
    .into_iter()
    .filter_map(|(flag, set)| set.then_some(flag))
    .collect();
    if !given.is_empty() {
        bail!(
            "--config gives the whole run; {} would be ignored: set it in the configuration file instead",
            given.join(", ")
        );
    }
    Ok(())
}
