//! `powerflow` and `opf`: the `vvc powerflow` and `vvc opf` commands as functions
//! returning dicts (arrays as NumPy arrays), on the same inputs and defaults.

use std::time::Instant;

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vvc::case::load_case;
use vvc::device::{
    load_devices, paper_default_devices, parse_devices, Device, DeviceSet, Scenario,
};
use vvc::network::Network;
use vvc::opf::{ModelBasedPolicy, OpfConfig, PolicyModel};
use vvc::pf::{Injections, PfOptions, PowerFlow};

use crate::error::{err, from, message};

fn network(case: &str) -> PyResult<Network> {
    let c = load_case(case).map_err(|e| from(&e))?;
    Network::from_case(&c).map_err(|e| from(&e))
}

/// The AC power flow (Newton-Raphson) of `case` at its nominal loads, or with every bus
/// load multiplied by `load_multiplier` (one per bus, bus-row order), from a flat start.
#[pyfunction]
#[pyo3(signature = (case="case33bw", load_multiplier=None, tolerance=None, max_iterations=None))]
pub fn powerflow<'py>(
    py: Python<'py>,
    case: &str,
    load_multiplier: Option<Vec<f64>>,
    tolerance: Option<f64>,
    max_iterations: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let net = network(case)?;
    let defaults = PfOptions::default();
    let opts = PfOptions {
        tolerance_pu: tolerance.unwrap_or(defaults.tolerance_pu),
        max_iterations: max_iterations.unwrap_or(defaults.max_iterations),
    };
    opts.validate().map_err(|e| {
        err(format!(
            "invalid tolerance or max_iterations: {}",
            message(&e)
        ))
    })?;
    let inj = match &load_multiplier {
        None => Injections::nominal(&net),
        Some(m) => {
            if m.len() != net.n_bus() {
                return Err(err(format!(
                    "load_multiplier has {} values for the {} buses of {}",
                    m.len(),
                    net.n_bus(),
                    net.source
                )));
            }
            if let Some(i) = m.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(err(format!(
                    "load_multiplier[{i}] = {}: must be a finite non-negative number",
                    m[i]
                )));
            }
            Injections::scaled_loads(&net, m)
        }
    };
    let mut pf = PowerFlow::new(&net).map_err(|e| from(&e))?;
    let started = Instant::now();
    let sol = py.detach(|| pf.solve_cold(&inj, &opts)).map_err(|e| {
        let why = match &load_multiplier {
            None => vvc::pf::explain_failure(&net, &opts, &e),
            Some(_) => "the scaled loads may be more than the network can carry".into(),
        };
        err(format!(
            "{}: no power flow at these loads; {why}: {}",
            net.source,
            message(&e)
        ))
    })?;
    let solve_us = started.elapsed().as_secs_f64() * 1e6;
    let (vmin, imin) = sol.vmin();
    let (vmax, imax) = sol.vmax();
    let base = net.base_mva;
    let kw = base * 1e3;
    let d = PyDict::new(py);
    d.set_item("case", &net.name)?;
    d.set_item("source", &net.source)?;
    d.set_item("n_bus", net.n_bus())?;
    d.set_item(
        "n_branch_in_service",
        net.branches.iter().filter(|b| b.in_service).count(),
    )?;
    d.set_item("converged", true)?;
    d.set_item("iterations", sol.iterations)?;
    d.set_item("mismatch_pu", sol.mismatch_pu)?;
    d.set_item("p_loss_kw", sol.p_loss_pu * kw)?;
    d.set_item("q_loss_kvar", sol.q_loss_pu * kw)?;
    d.set_item("vmin_pu", vmin)?;
    d.set_item("vmin_bus", net.bus_numbers[imin])?;
    d.set_item("vmax_pu", vmax)?;
    d.set_item("vmax_bus", net.bus_numbers[imax])?;
    d.set_item("solve_us", solve_us)?;
    let ints = |v: &[usize]| v.iter().map(|&x| x as i64).collect::<Vec<i64>>();
    let scaled = |v: &[f64], f: f64| v.iter().map(|x| x * f).collect::<Vec<f64>>();
    d.set_item("bus", ints(&net.bus_numbers).into_pyarray(py))?;
    d.set_item("vm_pu", sol.vm_pu.clone().into_pyarray(py))?;
    d.set_item(
        "va_deg",
        sol.va_rad
            .iter()
            .map(|a| a.to_degrees())
            .collect::<Vec<f64>>()
            .into_pyarray(py),
    )?;
    d.set_item("p_inj_mw", scaled(&sol.p_inj_pu, base).into_pyarray(py))?;
    d.set_item("q_inj_mvar", scaled(&sol.q_inj_pu, base).into_pyarray(py))?;
    d.set_item("p_from_mw", scaled(&sol.p_from_pu, base).into_pyarray(py))?;
    d.set_item("q_from_mvar", scaled(&sol.q_from_pu, base).into_pyarray(py))?;
    d.set_item(
        "p_loss_branch_kw",
        scaled(&sol.p_loss_branch_pu, kw).into_pyarray(py),
    )?;
    Ok(d)
}

/// The devices of a call: a file, an inline JSON list, or the paper's placement for an
/// embedded feeder (by content), as `vvc opf`.
fn devices_of(
    net: &Network,
    devices: Option<&str>,
    devices_json: Option<&str>,
) -> PyResult<Vec<Device>> {
    match (devices, devices_json) {
        (Some(path), None) => load_devices(std::path::Path::new(path)).map_err(|e| from(&e)),
        (None, Some(text)) => {
            parse_devices(text, "the devices argument", false).map_err(|e| from(&e))
        }
        (Some(_), Some(_)) => Err(err("devices given twice")),
        (None, None) => net
            .embedded_match()
            .and_then(paper_default_devices)
            .ok_or_else(|| {
                err(format!(
                    "{}: no default device placement for this case (the paper's placements are \
                     only for the embedded case33bw, case69 and case118zh, by content); give \
                     devices=, a TOML file of [[devices]] tables, a JSON list, or a list of \
                     dicts, each with kind (\"IbEr\" or \"Svg\"), bus_number, q_max_mvar and \
                     p_max_mw",
                    net.source
                ))
            }),
    }
}

/// The model-based base policy (MBO on the accurate network, or AMBO on the one with r
/// and x scaled) for one scenario, and the AC power flow of its action on the accurate
/// network: `vvc opf --json` as a dict.
#[pyfunction]
#[pyo3(signature = (case="case33bw", scenario_path=None, scenario_json=None, model="accurate", rx_scale=None, devices=None, devices_json=None))]
#[allow(clippy::too_many_arguments)]
pub fn opf<'py>(
    py: Python<'py>,
    case: &str,
    scenario_path: Option<&str>,
    scenario_json: Option<&str>,
    model: &str,
    rx_scale: Option<f64>,
    devices: Option<&str>,
    devices_json: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let accurate = match model {
        "accurate" => true,
        "approximate" => false,
        other => {
            return Err(err(format!(
                "model `{other}`: expected \"accurate\" (MBO) or \"approximate\" (AMBO)"
            )))
        }
    };
    if accurate && rx_scale.is_some() {
        return Err(err(
            "rx_scale applies only to the approximate model (AMBO); use model=\"approximate\" or drop rx_scale",
        ));
    }
    let net = network(case)?;
    let list = devices_of(&net, devices, devices_json)?;
    let set = DeviceSet::for_network(&net, &list).map_err(|e| {
        err(format!(
            "the devices do not fit case {}: {}",
            net.source,
            message(&e)
        ))
    })?;
    let (name, text) = match (scenario_path, scenario_json) {
        (Some(path), None) => (
            path.to_string(),
            Some(
                grid::input::read_text(std::path::Path::new(path))
                    .map_err(|e| err(format!("cannot read scenario file {path}: {e}")))?,
            ),
        ),
        (None, Some(text)) => ("the scenario argument".to_string(), Some(text.to_string())),
        (None, None) => ("the nominal scenario".to_string(), None),
        (Some(_), Some(_)) => return Err(err("scenario given twice")),
    };
    let scenario = match text {
        Some(text) => {
            let sc: Scenario = serde_json::from_str(&text).map_err(|e| {
                err(format!(
                    "{name}: not a scenario {{\"load_multiplier\": [...], \"der_p_mw\": [...]}}: {e}"
                ))
            })?;
            sc.validate(&net, &set)
                .map_err(|e| err(format!("{name}: invalid scenario: {}", message(&e))))?;
            sc
        }
        None => Scenario::nominal(&net, &set),
    };
    let config = OpfConfig {
        rx_scale,
        ..OpfConfig::default()
    };
    config.validate().map_err(|e| from(&e))?;
    let (policy_model, factor) = if accurate {
        (PolicyModel::Accurate, 1.0)
    } else {
        let f = config.rx_scale_for(&net).map_err(|e| {
            err(format!(
                "{}; give the approximate model's factor with rx_scale=",
                message(&e)
            ))
        })?;
        (PolicyModel::Approximate { rx_scale: f }, f)
    };
    let mut policy = ModelBasedPolicy::new(&net, &set, policy_model, &config).map_err(|e| {
        err(format!(
            "cannot set up the OPF of {}: {}",
            net.source,
            message(&e)
        ))
    })?;
    let out = py
        .detach(|| policy.act_and_evaluate(&scenario))
        .map_err(|e| {
            err(format!(
                "OPF of {} failed for {name}: {}",
                net.source,
                message(&e)
            ))
        })?;
    let (sol, ac) = (out.solution, out.ac);
    let d = PyDict::new(py);
    d.set_item("case", &net.name)?;
    d.set_item("model", model)?;
    d.set_item("rx_scale", factor)?;
    d.set_item("status", format!("{:?}", sol.status))?;
    d.set_item("q_mvar", sol.q_mvar.clone().into_pyarray(py))?;
    d.set_item(
        "device_buses",
        set.bus_numbers()
            .iter()
            .map(|&b| b as i64)
            .collect::<Vec<i64>>()
            .into_pyarray(py),
    )?;
    d.set_item(
        "device_kinds",
        set.devices()
            .iter()
            .map(|d| format!("{:?}", d.kind))
            .collect::<Vec<_>>(),
    )?;
    d.set_item("loss_kw", ac.loss_kw)?;
    d.set_item("violation", ac.violation)?;
    d.set_item("objective_mw", ac.objective_mw)?;
    d.set_item("vmin_pu", ac.vmin_pu)?;
    d.set_item("vmin_bus", ac.vmin_bus)?;
    d.set_item("vmax_pu", ac.vmax_pu)?;
    d.set_item("vmax_bus", ac.vmax_bus)?;
    d.set_item("model_loss_kw", sol.model_loss_kw)?;
    d.set_item("fictitious_loss_kw", sol.fictitious_loss_kw)?;
    d.set_item("relaxed_fictitious_loss_kw", sol.relaxed_fictitious_loss_kw)?;
    d.set_item(
        "path",
        serde_json::to_string(&sol.path).map_err(|e| err(e.to_string()))?,
    )?;
    d.set_item("solves", sol.solves)?;
    d.set_item("iterations", sol.iterations)?;
    d.set_item("solve_ms", sol.solve_ms)?;
    Ok(d)
}
