//! The experiments: the methods ([`config`]), one run in the run store ([`run`]), the
//! reproduction's presets and its phases ([`plan`]), and the report ([`report`]).

pub mod config;
pub mod plan;
pub mod report;
pub mod run;

pub use config::{EvalSet, Learning, Method, RawRun, RunConfig};
pub use plan::{Preset, Reproduction};
pub use run::{run, standing, RunContext, RunError, RunSummary, Standing, World};
