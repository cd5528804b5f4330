//! The two tasks on the same feeder, fleet, data and reward: what the operator knows and
//! what a day must leave behind.
//!
//! * [`Task::RlAdn`] — RL-ADN's own task: the observation has the present slot's loads and
//!   price only, and a day may end at any state of charge (so emptying the batteries to
//!   their floor pays: the [`Drain`](crate::policy::Drain) rule's saving is the floor every
//!   figure should be read against).
//! * [`Task::DayAhead`] — the operator's task: day-ahead prices are published the day
//!   before, so the observation also carries the rest of the day's prices
//!   ([`LOOKAHEAD_HOURS`] hourly values ahead of the present slot) and the MPC plans on
//!   them; and each battery must end the day with the energy it started with, as an
//!   operator's schedule does. The environment enforces the return in its step bounds:
//!   after slot `t` the energy must stay within `p̄ Δt (95 − t)` of the start, so at the
//!   last slot the only action left brings it back (to 1 Wh, [`RETURN_SLACK_KW`]).
//!
//! Everything else — the feeder, the batteries, the AC power flow, the reward (€ saved
//! at the substation plus [`PENALTY`](crate::env::PENALTY) per p.u. of band violation) and
//! the train/test split — is the same.

use serde::{Deserialize, Serialize};

use crate::policy::Forecast;

/// Hourly day-ahead prices the [`Task::DayAhead`] observation carries: the price at slots
/// `t + 4 j`, `j = 1..=24` (÷ 100 €/MWh; 0 past the day's last slot).
pub const LOOKAHEAD_HOURS: usize = 24;

/// Width (kW) the step bounds keep when the return to the start energy leaves a single
/// action (a box needs `lo < hi`): with it and the `f32` rounding of the actions, a
/// battery ends a [`Task::DayAhead`] day within 1 Wh of its start (tested).
pub const RETURN_SLACK_KW: f64 = 1e-3;

/// Which task a run plays (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// RL-ADN's task: present price only, free end of day.
    RlAdn,
    /// Day-ahead prices known, each day ends at its start energy.
    DayAhead,
}

impl Task {
    /// Both, RL-ADN's first.
    pub const ALL: [Task; 2] = [Task::RlAdn, Task::DayAhead];

    /// The name in run names, folders and the CLI.
    pub fn name(self) -> &'static str {
        match self {
            Task::RlAdn => "rl-adn",
            Task::DayAhead => "day-ahead",
        }
    }

    /// The task of a name.
    pub fn named(name: &str) -> Result<Task, String> {
        Task::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| format!("no task `{name}` (rl-adn, day-ahead)"))
    }

    /// Whether the observation carries the rest of the day's prices.
    pub fn sees_day_prices(self) -> bool {
        self == Task::DayAhead
    }

    /// Whether each day must end with the energy it started with.
    pub fn returns_to_start(self) -> bool {
        self == Task::DayAhead
    }

    /// What the MPC base knows of the slots after the present one: the training mean of
    /// load and price in RL-ADN's task, the day's published prices (and the training-mean
    /// load) in the day-ahead task.
    pub fn mpc_forecast(self) -> Forecast {
        match self {
            Task::RlAdn => Forecast::TrainingMean,
            Task::DayAhead => Forecast::DayAheadPrice,
        }
    }
}
