//! `rdrl_grid._core`: the native module of the `rdrl_grid` Python package.
//!
//! Thin on purpose: the environments, power flow and OPF are the `vvc` and `grid`
//! crates'; this crate converts arguments and results and runs vectorised steps on Rust
//! threads with the GIL released. The gymnasium classes themselves are Python
//! (`rdrl_grid/`), on the two generic classes here:
//!
//! * [`env::CoreEnv`] — one environment of any kind of [`env::GymEnv`];
//! * [`env::CoreVectorEnv`] — N of them stepped together (gymnasium's autoreset modes).
//!
//! Adding an environment is one module implementing [`env::GymEnv`] and one line in
//! [`env::factory`].

mod battery;
mod env;
mod error;
mod grid_fns;
mod volt_var;

use pyo3::prelude::*;

/// The module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GridError", m.py().get_type::<error::GridError>())?;
    m.add_class::<env::CoreEnv>()?;
    m.add_class::<env::CoreVectorEnv>()?;
    m.add_function(wrap_pyfunction!(grid_fns::powerflow, m)?)?;
    m.add_function(wrap_pyfunction!(grid_fns::opf, m)?)?;
    m.add("KINDS", env::KINDS.to_vec())?;
    Ok(())
}
