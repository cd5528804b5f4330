//! Controllable devices (IB-ERs and SVGs): placement and reactive-power bounds, the
//! per-step scenario (load multipliers and IB-ER active power), and the one function
//! that turns a network, its devices, a scenario and the device reactive powers into the
//! bus injections of the AC power flow.
//!
//! Injection convention (defined here once, for the OPF and the environment alike): every
//! device bus is a PQ bus; an IB-ER injects `P = der_p_mw` and `Q = q_mvar`, an SVG
//! injects `Q = q_mvar` only; each bus's load P and Q are both multiplied by its load
//! multiplier. Device quantities are in MW and MVAr; [`build_injections`] converts them to
//! per unit on `Network::base_mva`.
//!
//! The paper's placements ([`paper_default_devices`]) count the root as bus 0, so its bus
//! `k` is MATPOWER bus `k + 1`; [`Device::bus_number`] always holds the MATPOWER number.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::network::{BusKind, Network};
use crate::pf::Injections;

mod file;
mod scenario;
mod set;

pub use file::{load_devices, parse_devices};
pub use scenario::{build_injections, fixed_injections, injections, Scenario};
pub use set::DeviceSet;
/// The kind of a controllable device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DeviceKind {
    /// Inverter-based energy resource: active power set by the scenario, reactive power
    /// controlled within `|Q| ≤ sqrt(S² − P̄²)`.
    IbEr,
    /// Static var generator: reactive power only.
    Svg,
}

/// One controllable device, as configured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Device {
    /// IB-ER or SVG.
    pub kind: DeviceKind,
    /// MATPOWER number of the bus it is connected to.
    pub bus_number: usize,
    /// Reactive-power bound: the device's Q lies in `[−q_max_mvar, q_max_mvar]`, MVAr.
    pub q_max_mvar: f64,
    /// Active-power capacity `P̄`, MW (0 for an SVG). Informational: scenario active powers
    /// are not clipped to it.
    pub p_max_mw: f64,
}

impl Device {
    /// The paper's IB-ER at MATPOWER bus `bus_number`: `P̄ = 1.5` MW, `S = 2.5` MVA, so
    /// `|Q| ≤ sqrt(S² − P̄²) = 2` MVAr.
    pub fn paper_ib_er(bus_number: usize) -> Device {
        let (s_mva, p_max_mw) = (2.5_f64, 1.5_f64);
        Device {
            kind: DeviceKind::IbEr,
            bus_number,
            q_max_mvar: (s_mva * s_mva - p_max_mw * p_max_mw).sqrt(),
            p_max_mw,
        }
    }

    /// The paper's SVG at MATPOWER bus `bus_number`: `|Q| ≤ 2` MVAr.
    pub fn paper_svg(bus_number: usize) -> Device {
        Device {
            kind: DeviceKind::Svg,
            bus_number,
            q_max_mvar: 2.0,
            p_max_mw: 0.0,
        }
    }
}

/// The paper's device placements for an embedded case (`case33bw`, `case69`,
/// `case118zh`), IB-ERs first then SVGs, in the paper's order; `None` for other cases.
///
/// Paper bus `k` (root = 0) is MATPOWER bus `k + 1`: 33-bus IB-ERs at 17, 21, 24 and an
/// SVG at 32; 69-bus IB-ERs at 5, 22, 44, 63 and an SVG at 13; 118-bus IB-ERs at 33, 50,
/// 53, 68, 74, 97, 107, 111 and SVGs at 44 and 104.
pub fn paper_default_devices(case_name: &str) -> Option<Vec<Device>> {
    let (ib_er, svg): (&[usize], &[usize]) = match case_name {
        "case33bw" => (&[17, 21, 24], &[32]),
        "case69" => (&[5, 22, 44, 63], &[13]),
        "case118zh" => (&[33, 50, 53, 68, 74, 97, 107, 111], &[44, 104]),
        _ => return None,
    };
    Some(
        ib_er
            .iter()
            .map(|&k| Device::paper_ib_er(k + 1))
            .chain(svg.iter().map(|&k| Device::paper_svg(k + 1)))
            .collect(),
    )
}

/// A device configuration or scenario that does not fit the network.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DeviceError {
    /// No device was given.
    #[error("no controllable device given")]
    NoDevices,
    /// A device refers to a bus number the network does not have.
    #[error(
        "device {device} ({kind:?}) is at bus {bus_number}, which is not in network {network}"
    )]
    UnknownBus {
        /// Position of the device in the list.
        device: usize,
        /// Its kind.
        kind: DeviceKind,
        /// The MATPOWER bus number asked for.
        bus_number: usize,
        /// The network's name.
        network: String,
    },
    /// A device sits on the slack bus or a PV bus; devices must be at PQ buses.
    #[error("device {device} is at bus {bus_number}, a {kind:?} bus; devices must be at PQ buses")]
    NotPqBus {
        /// Position of the device in the list.
        device: usize,
        /// The MATPOWER bus number.
        bus_number: usize,
        /// The bus's role in the power flow.
        kind: BusKind,
    },
    /// A device bound is negative, not finite, or beyond [`MAX_RATING`].
    #[error("device {device} (bus {bus_number}): {field} must be in 0..={MAX_RATING:e} ({unit}), got {value:e}")]
    BadBound {
        /// Position of the device in the list.
        device: usize,
        /// Its MATPOWER bus number.
        bus_number: usize,
        /// `MVAr` or `MW`.
        unit: &'static str,
        /// `q_max_mvar` or `p_max_mw`.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// An SVG given active power: it has none (the same rule wherever devices come from).
    #[error("device {device} (bus {bus_number}): an SVG has no active power, p_max_mw must be 0, got {p_max_mw}")]
    SvgWithActivePower {
        /// Position of the device in the list.
        device: usize,
        /// Its MATPOWER bus number.
        bus_number: usize,
        /// The value given.
        p_max_mw: f64,
    },
    /// A scenario vector of the wrong length.
    #[error("scenario {field} has {got} values, expected {expected}")]
    ScenarioLength {
        /// `load_multiplier` or `der_p_mw`.
        field: &'static str,
        /// Expected length (buses, or IB-ERs).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A scenario value that is NaN or infinite.
    #[error("scenario {field}[{index}] is not finite: {value:?}")]
    ScenarioNonFinite {
        /// `load_multiplier` or `der_p_mw`.
        field: &'static str,
        /// Position of the value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A scenario value that is negative (a load multiplier or an IB-ER output).
    #[error("scenario {field}[{index}] is negative: {value:?} (loads and IB-ER outputs are >= 0)")]
    ScenarioNegative {
        /// `load_multiplier` or `der_p_mw`.
        field: &'static str,
        /// Position of the value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A scenario value beyond any physical meaning.
    #[error("scenario {field}[{index}] = {value:?} is out of range (at most {limit})")]
    ScenarioOutOfRange {
        /// `load_multiplier` or `der_p_mw`.
        field: &'static str,
        /// Position of the value.
        index: usize,
        /// The value.
        value: f64,
        /// The largest value accepted.
        limit: f64,
    },
    /// A devices file that cannot be read or does not describe devices.
    #[error("{file}: {message}")]
    File {
        /// The devices file.
        file: String,
        /// What is wrong, with the field (and for TOML the line) where the parser tells.
        message: String,
    },
    /// A device reactive-power vector of the wrong length or with a non-finite entry.
    #[error("device reactive powers: {0}")]
    BadQ(String),
}

/// Largest load multiplier a scenario may hold (the paper's are below 1.2).
pub const MAX_LOAD_MULTIPLIER: f64 = 100.0;

/// Most devices a devices file may list.
pub const MAX_DEVICES: usize = 10_000;

/// Largest device rating accepted, MVAr or MW (100 GW: beyond any distribution device;
/// 1e300 MVAr, which a hostile corpus tried, ended in a solver status).
pub const MAX_RATING: f64 = 1e5;

impl Device {
    /// The checks every device passes wherever it comes from (a file, Python, a
    /// preset): bounds finite, non-negative and at most [`MAX_RATING`], and an SVG without
    /// active power. `k` is its position in the list, for the message.
    pub fn check(&self, k: usize) -> Result<(), DeviceError> {
        for (field, unit, value) in [
            ("q_max_mvar", "MVAr", self.q_max_mvar),
            ("p_max_mw", "MW", self.p_max_mw),
        ] {
            if !(value.is_finite() && (0.0..=MAX_RATING).contains(&value)) {
                return Err(DeviceError::BadBound {
                    device: k,
                    bus_number: self.bus_number,
                    unit,
                    field,
                    value,
                });
            }
        }
        if self.kind == DeviceKind::Svg && self.p_max_mw != 0.0 {
            return Err(DeviceError::SvgWithActivePower {
                device: k,
                bus_number: self.bus_number,
                p_max_mw: self.p_max_mw,
            });
        }
        Ok(())
    }
}
