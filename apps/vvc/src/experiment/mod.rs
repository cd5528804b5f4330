//! The experiment runner: configurations, the grid of the paper's simulations, resumable
//! and shardable execution, results (CSV, JSON, SVG) and the report.

pub mod cache;
pub mod config;
pub mod grid;
pub mod plan;
pub mod preset;
pub mod provenance;
pub mod report;
pub mod run;

// The generic machinery lives in the `runs` crate; re-exported under the old paths.
pub use runs::{io, plot, progress};

pub use config::{BaseKind, Method, RunConfig};
pub use grid::{execute, parse_shard, shard, units, GridSpec, Unit};
pub use plan::{finished_in, plan, seconds_left, seconds_on_jobs, Planned};
pub use preset::Preset;
pub use progress::{StepCount, StepKind, Steps};
pub use provenance::Provenance;
pub use report::{write_report, ReportFiles};
pub use run::{
    code_identity, run, run_key, run_state, run_state_with, seal_finished, stage_state, RunContext,
    RunError, RunInputs, RunState, RunSummary, Sealed, Wall, CHECKPOINT_FILE, STAGE_FILE,
};
