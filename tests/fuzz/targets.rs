//! The readers the fuzzer drives, each followed by what a program does next with what it
//! read. Every function must return for any bytes; errors are fine, panics are not.

use std::sync::OnceLock;

use grid::case::{parse_matpower, parse_node_tables};
use grid::device::{parse_devices, DeviceSet, Scenario};
use grid::network::Network;
use grid::pf::{Injections, PfOptions, PowerFlow};
use grid::profile::Profile;

use super::Target;

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A network as the applications use it: built, checked for radiality, and solved once
/// at its own injections (whatever the outcome).
fn use_network(net: &Network) {
    let _ = net.check_radial();
    if let Ok(mut pf) = PowerFlow::new(net) {
        let _ = pf.solve_cold(&Injections::nominal(net), &PfOptions::default());
    }
}

fn case33() -> &'static (Network, DeviceSet) {
    static NET: OnceLock<(Network, DeviceSet)> = OnceLock::new();
    NET.get_or_init(|| {
        let case = grid::case::load_case("case33bw").unwrap();
        let net = Network::from_case(&case).unwrap();
        let devices = DeviceSet::paper_default(&net).unwrap().unwrap();
        (net, devices)
    })
}

/// MATPOWER `.m` files.
pub fn matpower() -> Target {
    Target {
        name: "matpower",
        run: |file, bytes| {
            if let Ok(case) = parse_matpower(&text(bytes), file) {
                if let Ok(net) = Network::from_case(&case) {
                    use_network(&net);
                }
            }
        },
    }
}

const NODES: &str = include_str!("../../apps/ess/data/network/nodes_34.csv");
const LINES: &str = include_str!("../../apps/ess/data/network/lines_34.csv");

/// RL-ADN's node and line tables (one mutated, the other as shipped).
pub fn node_tables() -> Target {
    Target {
        name: "node_tables",
        run: |file, bytes| {
            let s = text(bytes);
            let (nodes, lines) = if file.starts_with("nodes") {
                (s.as_str(), LINES)
            } else {
                (NODES, s.as_str())
            };
            let read = parse_node_tables(
                "fuzz",
                ("nodes.csv", nodes),
                ("lines.csv", lines),
                ess::data::BASES,
            );
            if let Ok(case) = read {
                if let Ok(net) = Network::from_case(&case) {
                    use_network(&net);
                }
            }
        },
    }
}

/// Load/generation profiles (`--profile`).
pub fn profile() -> Target {
    Target {
        name: "profile",
        run: |file, bytes| {
            if let Ok(p) = Profile::parse_csv(&text(bytes), file) {
                let _ = p.n_days();
            }
        },
    }
}

const PV_COLUMNS: &str = include_str!("../../apps/ess/data/pv_columns_34.csv");

/// The battery application's time series, on its feeder.
pub fn ess_series() -> Target {
    Target {
        name: "ess_series",
        run: |file, bytes| {
            static NET: OnceLock<Network> = OnceLock::new();
            let net = NET.get_or_init(|| ess::data::feeder().unwrap());
            if let Ok(series) =
                ess::data::Series::parse(net, (file, &text(bytes)), ("pv.csv", PV_COLUMNS))
            {
                let _ = series.training_mean();
            }
        },
    }
}

/// Devices files (TOML or JSON, by extension), placed on `case33bw`.
pub fn devices() -> Target {
    Target {
        name: "devices",
        run: |file, bytes| {
            let toml = file.ends_with(".toml");
            if let Ok(devices) = parse_devices(&text(bytes), file, toml) {
                if let Ok(set) = DeviceSet::for_network(&case33().0, &devices) {
                    let _ = set.q_bounds_mvar();
                }
            }
        },
    }
}

/// Scenario files of `vvc opf --scenario`, checked against `case33bw` and its devices.
pub fn scenario() -> Target {
    Target {
        name: "scenario",
        run: |_, bytes| {
            if let Ok(sc) = serde_json::from_str::<Scenario>(&text(bytes)) {
                let (net, devices) = case33();
                let _ = sc.validate(net, devices);
            }
        },
    }
}

/// `vvc train --config` files.
pub fn vvc_config() -> Target {
    Target {
        name: "vvc_config",
        run: |_, bytes| {
            if let Ok(cfg) = vvc::experiment::RunConfig::from_toml(&text(bytes)) {
                if cfg.validate().is_ok() {
                    let _ = cfg.name();
                }
            }
        },
    }
}

/// The battery runs' `config.json` (read back by `ess --plan` and `ess report`).
pub fn ess_config() -> Target {
    Target {
        name: "ess_config",
        run: |_, bytes| {
            if let Ok(raw) = serde_json::from_str::<ess::experiment::RawRun>(&text(bytes)) {
                if let Ok(cfg) = ess::experiment::RunConfig::new(raw) {
                    let _ = (cfg.name(), cfg.first_stage());
                }
            }
        },
    }
}
