//! The `ganpso` console script and the run-config schema, bound: parse, call `crate::cli`,
//! convert.

use crate::cli::{run, Hooks, Outcome, RunConfig, SweepFile};
use pyo3::prelude::*;
use std::path::PathBuf;

/// Runs the `ganpso` command line `argv` (without the program name) with the GIL released;
/// Ctrl-C (Python's signal check, polled by the caller, sets the cancel flag the long loops
/// read; training saves its checkpoint first) raises KeyboardInterrupt, which
/// `ganpso_rs.cli.main` turns into status 130. Returns
/// the exit status, or `(command, args)` for a command implemented in Python (`reproduce`,
/// `sweep`), which `ganpso_rs.cli.main` then runs. Errors print as `error: ...`, status 2.
#[pyfunction]
pub fn cli_main(py: Python<'_>, argv: Vec<String>) -> PyResult<Py<PyAny>> {
    let hooks = Hooks { stop: Box::new(crate::cancel::requested) };
    let res = super::signals::interruptible(py, false, || run(argv, &hooks))?;
    let value = match res {
        Ok(Outcome::Exit(code)) => code.into_pyobject(py)?.into_any().unbind(),
        Ok(Outcome::Python { command, args }) => (command, args).into_pyobject(py)?.into_any().unbind(),
        Err(e) => {
            eprintln!("error: {e}");
            2u8.into_pyobject(py)?.into_any().unbind()
        }
    };
    Ok(value)
}

fn to_dict<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let s = serde_json::to_string(v).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (s,))
}

/// The defaults of the run-config schema (robot, dataset, train, eval) as a dict.
#[pyfunction]
pub fn run_config_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_dict(py, &RunConfig::default())
}

/// A run-config TOML file, validated, as a dict; errors name the key and the file.
#[pyfunction]
pub fn load_run_config(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    to_dict(py, &RunConfig::load(&path)?)
}

/// A sweep TOML file (a run config plus `[[trial]]` tables) as `{"run": ..., "trials": [...]}`.
#[pyfunction]
pub fn load_sweep_file(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyAny>> {
    to_dict(py, &SweepFile::load(&path)?)
}

/// Adds this file's functions to `_core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(cli_main, m)?)?;
    m.add_function(wrap_pyfunction!(run_config_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(load_run_config, m)?)?;
    m.add_function(wrap_pyfunction!(load_sweep_file, m)?)?;
    Ok(())
}
