//! PyO3 bindings (feature `python`): convert, call the core, convert. No logic lives here.

mod cli;
mod config;
mod conv;
mod dataset;
mod errors;
mod evaluate;
mod gan;
mod metrics;
mod pickle;
mod pso;
mod robot;
mod signals;

use pyo3::prelude::*;

/// Threads of the pool ganpso_rs computes on (rayon's global pool: all cores unless
/// RAYON_NUM_THREADS is set before the first parallel call, as the Ray backends do).
#[pyfunction]
fn num_threads() -> usize {
    rayon::current_num_threads()
}

/// Sets the memory budget (bytes, > 0) one request may use; larger requests raise
/// ResourceLimitError before allocating. Default: half the physical memory, or the
/// environment variable GANPSO_MEMORY_BUDGET.
#[pyfunction]
fn set_memory_budget(bytes: u64) -> PyResult<()> {
    Ok(crate::limits::set_memory_budget(bytes)?)
}

/// The current memory budget (bytes).
#[pyfunction]
fn memory_budget() -> u64 {
    crate::limits::memory_budget()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<dataset::PyDataset>()?;
    m.add_class::<config::PyTrainConfig>()?;
    m.add_class::<config::PyPsoConfig>()?;
    m.add_class::<gan::PyIkModel>()?;
    m.add_class::<gan::PySolutions>()?;
    m.add_function(wrap_pyfunction!(dataset::generate_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(gan::train, m)?)?;
    m.add_function(wrap_pyfunction!(pso::pso_minimize, m)?)?;
    m.add_function(wrap_pyfunction!(pso::tune, m)?)?;
    m.add_class::<pso::PySwarm>()?;
    m.add_function(wrap_pyfunction!(num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(set_memory_budget, m)?)?;
    m.add_function(wrap_pyfunction!(memory_budget, m)?)?;
    m.add_function(wrap_pyfunction!(pso::tune_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(pso::tune_decode, m)?)?;
    m.add_function(wrap_pyfunction!(pso::tune_trial, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::error_stats, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::grmse_percent, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::branch_coverage, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::mmd2, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::ur_branch_coverage, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::centroid_gap, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::collision_rate, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    cli::register(m)?;
    Ok(())
}
