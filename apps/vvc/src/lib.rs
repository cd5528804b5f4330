//! # vvc — inverter-based Volt-Var control with residual deep RL
//!
//! The application crate of the workspace, built on the generic `rdrl` framework:
//!
//! * [`case`] — MATPOWER `.m` case files (strict parser, embedded feeders);
//! * [`network`] — the validated per-unit network model and its radial tree;
//! * [`pf`] — AC power flow by Newton-Raphson on a sparse faer LU;
//! * [`device`] — the controllable IB-ERs and SVGs;
//! * [`environment`] — the VVC environment (`rdrl::Environment`) and model-based bases;
//! * [`opf`] — the model-based base policies MBO and AMBO (DistFlow SOCP, clarabel);
//! * [`profile`] — load/generation profiles and the seeded per-step scenarios;
//! * [`experiment`] — the runner of the paper's simulations: results, plots, report.
//!
//! Power-system quantities are `f64`, per unit on the case's `baseMVA` unless a field
//! name says otherwise (`_mw`, `_kw`, `_deg`).

pub mod case;
pub mod device;
pub mod environment;
pub mod experiment;
pub mod network;
pub mod opf;
pub mod pf;
pub mod profile;
