//! The VVC application: profiles, scenarios, the environment and the experiments.

mod bad_input;
mod env;
mod golden;
mod keys;
mod profile;
mod report_input;
mod runner;
mod store;
