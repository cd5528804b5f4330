//! The experiment runner: configurations, the grid of the paper's simulations, resumable
//! and shardable execution, results (CSV, JSON, SVG) and the report.

pub mod io;
pub mod plot;
