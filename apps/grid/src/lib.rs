//! # grid — the power-grid substrate shared by the applications
//!
//! Everything a power-system application needs below its environment, and nothing of
//! reinforcement learning (this crate does not depend on `rdrl`):
//!
//! * [`case`] — MATPOWER `.m` case files (strict parser, embedded feeders);
//! * [`network`] — the validated per-unit network model and its radial tree;
//! * [`pf`] — AC power flow by Newton-Raphson on a sparse faer LU, and by backward/forward
//!   sweep on radial feeders (Newton the fallback);
//! * [`device`] — controllable IB-ERs and SVGs, scenarios, the one injection convention;
//! * [`opf`] — the single-period reactive-power OPF on the DistFlow SOCP relaxation
//!   (clarabel), its AC evaluation and repair, and the model-based policies built on it;
//! * [`dispatch`] — multi-period storage dispatch on LinDistFlow (an LP) or the
//!   branch-flow SOCP (clarabel), the base and yardstick of battery applications;
//! * [`profile`] — load/generation profiles and the seeded per-step scenarios.
//!
//! Power-system quantities are `f64`, per unit on the case's `baseMVA` unless a field
//! name says otherwise (`_mw`, `_kw`, `_deg`). Layers only look down:
//! `case → network → pf → device → opf`, `profile` beside `device`.

pub mod case;
pub mod device;
pub mod dispatch;
pub mod input;
pub mod network;
pub mod opf;
pub mod pf;
pub mod profile;
