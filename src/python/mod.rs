//! PyO3 bindings (feature `python`): convert, call the core, convert. No logic lives here.

mod conv;
mod dataset;
mod errors;
mod robot;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<robot::PyRobot>()?;
    m.add_class::<dataset::PyDataset>()?;
    m.add_function(wrap_pyfunction!(dataset::generate_dataset, m)?)?;
    Ok(())
}
