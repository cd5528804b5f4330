//! MATPOWER case data: the raw tables of a `.m` case file, in MATPOWER's internal units
//! (MW, MVAr, p.u. impedances on `base_mva`), with MATPOWER bus numbers.
//!
//! [`parse_matpower`] reads the text ([`parse_node_tables`] the two-table CSV format of
//! DESL-EPFL and RL-ADN); [`load_case`] resolves an embedded case name or a
//! path. Validation of the topology and conversion to per unit with dense indices is the
//! job of [`crate::network::Network`].

mod embedded;
mod expr;
mod matpower;
mod node_tables;

pub use embedded::{
    embedded_case_names, embedded_case_source, load_case, EmbeddedCase, LoadCaseError,
};
pub use matpower::{parse_matpower, ParseError, ParseErrorKind, MAX_POWER_PU};
pub use node_tables::{parse_node_tables, NodeTableBases, TableError};

/// MATPOWER bus type (`BUS_TYPE` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum BusType {
    /// 1: load bus, P and Q given.
    Pq,
    /// 2: generator bus, P and |V| given.
    Pv,
    /// 3: reference (slack) bus, |V| and angle given.
    Ref,
    /// 4: isolated bus, left out of the power flow.
    Isolated,
}

/// One row of `mpc.bus`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BusRow {
    /// `BUS_I`: the MATPOWER bus number (any positive integer, not necessarily dense).
    pub number: usize,
    /// `BUS_TYPE`.
    pub kind: BusType,
    /// `PD`: active load, MW.
    pub pd_mw: f64,
    /// `QD`: reactive load, MVAr.
    pub qd_mvar: f64,
    /// `GS`: shunt conductance, MW consumed at |V| = 1 p.u.
    pub gs_mw: f64,
    /// `BS`: shunt susceptance, MVAr injected at |V| = 1 p.u.
    pub bs_mvar: f64,
    /// `VM`: initial voltage magnitude, p.u.
    pub vm_pu: f64,
    /// `VA`: initial voltage angle, degrees.
    pub va_deg: f64,
    /// `BASE_KV`: base voltage, kV.
    pub base_kv: f64,
    /// `VMAX`: OPF upper voltage limit, p.u.
    pub vmax_pu: f64,
    /// `VMIN`: OPF lower voltage limit, p.u.
    pub vmin_pu: f64,
    /// Line of the row in the source file (1-based), for error messages.
    pub line: usize,
}

/// One row of `mpc.gen` (the columns a power flow needs).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GenRow {
    /// `GEN_BUS`: MATPOWER bus number.
    pub bus: usize,
    /// `PG`: active output, MW.
    pub pg_mw: f64,
    /// `QG`: reactive output, MVAr.
    pub qg_mvar: f64,
    /// `QMAX`, MVAr.
    pub qmax_mvar: f64,
    /// `QMIN`, MVAr.
    pub qmin_mvar: f64,
    /// `VG`: voltage set-point, p.u.
    pub vg_pu: f64,
    /// `GEN_STATUS`: in service when true.
    pub in_service: bool,
    /// `PMAX`, MW.
    pub pmax_mw: f64,
    /// `PMIN`, MW.
    pub pmin_mw: f64,
    /// Line of the row in the source file (1-based).
    pub line: usize,
}

/// One row of `mpc.branch`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BranchRow {
    /// `F_BUS`: MATPOWER number of the from bus.
    pub from: usize,
    /// `T_BUS`: MATPOWER number of the to bus.
    pub to: usize,
    /// `BR_R`: series resistance, p.u. on `base_mva` (after the file's conversions).
    pub r_pu: f64,
    /// `BR_X`: series reactance, p.u.
    pub x_pu: f64,
    /// `BR_B`: total line-charging susceptance, p.u.
    pub b_pu: f64,
    /// `RATE_A`: long-term rating, MVA (0 = unlimited).
    pub rate_a_mva: f64,
    /// `TAP`: off-nominal turns ratio (0 in the file means a line, ratio 1).
    pub ratio: f64,
    /// `SHIFT`: phase shift, degrees.
    pub shift_deg: f64,
    /// `BR_STATUS`: closed when true; an open tie switch is kept but not in service.
    pub in_service: bool,
    /// Line of the row in the source file (1-based).
    pub line: usize,
}

/// A parsed MATPOWER case (format version 2), in MATPOWER's internal units.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Case {
    /// Case name: the `function mpc = NAME` of the file, else the file stem.
    pub name: String,
    /// The file the case came from (or `<embedded>/NAME.m`), for messages.
    pub source: String,
    /// `mpc.baseMVA`: system base, MVA.
    pub base_mva: f64,
    /// `mpc.bus` rows in file order.
    pub bus: Vec<BusRow>,
    /// `mpc.gen` rows in file order (may be empty).
    pub gen: Vec<GenRow>,
    /// `mpc.branch` rows in file order, open ones included.
    pub branch: Vec<BranchRow>,
    /// `mpc.gencost` rows, raw (only OPF uses them).
    pub gencost: Vec<Vec<f64>>,
}
