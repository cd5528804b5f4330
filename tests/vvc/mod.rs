//! The VVC application: profiles, scenarios, the environment and the experiments.

mod bad_input;
mod env;
mod profile;
mod runner;
