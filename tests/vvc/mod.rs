//! The VVC application: profiles, scenarios, the environment and the experiments.

mod env;
mod profile;
mod runner;
