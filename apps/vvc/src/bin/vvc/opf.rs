//! `vvc opf`: the model-based base policy (MBO or AMBO) for one scenario, evaluated by the
//! AC power flow on the accurate network.

use crate::outln;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use vvc::case::load_case;
use vvc::device::{load_devices, paper_default_devices, Device, DeviceSet, Scenario};
use vvc::network::Network;
use vvc::opf::{ModelBasedPolicy, OpfConfig, PolicyModel, SolutionPath};

/// The network model the OPF optimises on.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Model {
    /// The accurate network (MBO).
    Accurate,
    /// Branch r and x scaled by --rx-scale (AMBO).
    Approximate,
}

/// Arguments of `vvc opf`.
#[derive(clap::Args)]
pub struct Args {
    /// An embedded case (case33bw, case69, case118zh) or a MATPOWER .m file.
    #[arg(long, default_value = "case33bw")]
    case: String,
    /// Optimise on the accurate network (MBO) or the approximate one (AMBO).
    #[arg(long, value_enum, default_value = "accurate")]
    model: Model,
    /// AMBO's factor on branch r and x [default: 1.5 for case33bw/case69, 1.3 for
    /// case118zh]; only with --model approximate.
    #[arg(long, allow_hyphen_values = true)]
    rx_scale: Option<f64>,
    /// TOML ([[devices]] tables) or JSON (a list) file of devices, each with kind
    /// ("IbEr" or "Svg"), bus_number, q_max_mvar and p_max_mw; required for any case but
    /// the embedded ones, whose default is the paper's placement.
    #[arg(long)]
    devices: Option<String>,
    /// JSON file {"load_multiplier": [one per bus], "der_p_mw": [one per IB-ER]};
    /// without it, nominal loads and zero IB-ER output.
    #[arg(long)]
    scenario: Option<String>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

/// The JSON report of `vvc opf --json`.
#[derive(Serialize)]
struct Report {
    case: String,
    model: &'static str,
    rx_scale: f64,
    status: String,
    q_mvar: Vec<f64>,
    device_buses: Vec<usize>,
    device_kinds: Vec<String>,
    loss_kw: f64,
    violation: f64,
    objective_mw: f64,
    vmin_pu: f64,
    vmin_bus: usize,
    vmax_pu: f64,
    vmax_bus: usize,
    model_loss_kw: f64,
    fictitious_loss_kw: f64,
    relaxed_fictitious_loss_kw: f64,
    path: SolutionPath,
    solves: usize,
    iterations: u32,
    solve_ms: f64,
}

/// The devices used without `--devices`: the paper's placement, only for a network that
/// is one of the embedded feeders number for number ([`Network::embedded_match`]).
fn default_devices(net: &Network) -> Result<Vec<Device>> {
    match net.embedded_match().and_then(paper_default_devices) {
        Some(devices) => Ok(devices),
        None => bail!(
            "{}: no default device placement for this case (the paper's placements are only \
             for the embedded case33bw, case69 and case118zh, by content); give the devices with \
             --devices FILE, a TOML file of [[devices]] tables or a JSON list, each device \
             with kind (\"IbEr\" or \"Svg\"), bus_number, q_max_mvar and p_max_mw",
            net.source
        ),
    }
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    if args.model == Model::Accurate && args.rx_scale.is_some() {
        bail!(
            "--rx-scale applies only to the approximate model (AMBO); \
             use --model approximate or drop --rx-scale"
        );
    }
    let case = load_case(&args.case)?;
    let net = Network::from_case(&case)?;
    let device_list = match &args.devices {
        Some(path) => load_devices(std::path::Path::new(path))?,
        None => default_devices(&net)?,
    };
    let devices =
        DeviceSet::for_network(&net, &device_list).with_context(|| match &args.devices {
            Some(path) => format!("{path}: the devices do not fit case {}", net.source),
            None => format!("the default devices do not fit case {}", net.source),
        })?;
    let scenario = match &args.scenario {
        Some(path) => {
            let text = grid::input::read_text(path.as_ref())
                .with_context(|| format!("cannot read scenario file {path}"))?;
            let sc: Scenario = serde_json::from_str(&text).with_context(|| {
                format!("{path}: not a scenario JSON object {{\"load_multiplier\": [...], \"der_p_mw\": [...]}}")
            })?;
            sc.validate(&net, &devices)
                .with_context(|| format!("{path}: invalid scenario"))?;
            sc
        }
        None => Scenario::nominal(&net, &devices),
    };
    let scenario_name = args
        .scenario
        .clone()
        .unwrap_or_else(|| "the nominal scenario".into());
    let config = OpfConfig {
        rx_scale: args.rx_scale,
        ..OpfConfig::default()
    };
    config.validate()?;
    let (model, rx_scale) = match args.model {
        Model::Accurate => (PolicyModel::Accurate, 1.0),
        Model::Approximate => {
            let f = config
                .rx_scale_for(&net)
                .context("give the approximate model's factor with --rx-scale")?;
            (PolicyModel::Approximate { rx_scale: f }, f)
        }
    };
    let mut policy = ModelBasedPolicy::new(&net, &devices, model, &config)
        .with_context(|| format!("cannot set up the OPF of {}", net.source))?;
    let out = policy
        .act_and_evaluate(&scenario)
        .with_context(|| format!("OPF of {} failed for {scenario_name}", net.source))?;
    let (sol, ac) = (out.solution, out.ac);
    let report = Report {
        case: net.name.clone(),
        model: match args.model {
            Model::Accurate => "accurate",
            Model::Approximate => "approximate",
        },
        rx_scale,
        status: format!("{:?}", sol.status),
        q_mvar: sol.q_mvar.clone(),
        device_buses: devices.bus_numbers(),
        device_kinds: devices
            .devices()
            .iter()
            .map(|d| format!("{:?}", d.kind))
            .collect(),
        loss_kw: ac.loss_kw,
        violation: ac.violation,
        objective_mw: ac.objective_mw,
        vmin_pu: ac.vmin_pu,
        vmin_bus: ac.vmin_bus,
        vmax_pu: ac.vmax_pu,
        vmax_bus: ac.vmax_bus,
        model_loss_kw: sol.model_loss_kw,
        fictitious_loss_kw: sol.fictitious_loss_kw,
        relaxed_fictitious_loss_kw: sol.relaxed_fictitious_loss_kw,
        path: sol.path,
        solves: sol.solves,
        iterations: sol.iterations,
        solve_ms: sol.solve_ms,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        outln!(
            "{} ({} model, r/x × {}): status {}, path {:?}, {} solves, {:.2} ms",
            report.case,
            report.model,
            report.rx_scale,
            report.status,
            report.path,
            report.solves,
            report.solve_ms
        )?;
        for (k, q) in report.q_mvar.iter().enumerate() {
            outln!(
                "  {:5} at bus {:3}: Q = {:+.4} MVAr",
                report.device_kinds[k],
                report.device_buses[k],
                q
            )?;
        }
        outln!(
            "AC power flow (accurate network): loss {:.3} kW, violation {:.3e} p.u., \
             V in [{:.4} @ {}, {:.4} @ {}] p.u.\n\
             model: loss {:.3} kW, fictitious loss {:.2e} kW (relaxed {:.2e} kW)",
            report.loss_kw,
            report.violation,
            report.vmin_pu,
            report.vmin_bus,
            report.vmax_pu,
            report.vmax_bus,
            report.model_loss_kw,
            report.fictitious_loss_kw,
            report.relaxed_fictitious_loss_kw
        )?;
    }
    Ok(())
}
