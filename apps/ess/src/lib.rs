//! # ess — battery dispatch in an active distribution network with residual deep RL
//!
//! The second application of `rdrl`, on RL-ADN's public benchmark (Hou et al. 2024): five
//! batteries on a 34-node feeder, one-day episodes of 96 fifteen-minute steps, a reward of
//! money saved at the substation and a voltage penalty, discount `γ = 0.99`. Built on
//! `rdrl` (residual RL), `grid` (the feeder's tables, AC power flow, multi-period
//! DistFlow dispatch) and `runs` (the run store), not on `vvc`:
//!
//! * [`data`] — the embedded feeder and 169-day series, RL-ADN's train/test split;
//! * [`fleet`] — the batteries and their state-of-charge bounds;
//! * [`task`] — RL-ADN's task and the day-ahead task (prices known, days end where they
//!   started);
//! * [`env`] — the environment (`rdrl::Environment`), AC power flow at every step;
//! * [`policy`] — the LinDistFlow MPC base, the perfect-foresight SOCP oracle and the
//!   drain rule;
//! * [`evaluate`] — whole days played through the environment;
//! * [`experiment`] — the methods, their runs in the run store, and the report.
//!
//! Powers are kW (actions) or MW (network), energies kWh, prices €/MWh, voltages p.u.

pub mod data;
pub mod env;
pub mod evaluate;
pub mod experiment;
pub mod fleet;
pub mod policy;
pub mod task;
