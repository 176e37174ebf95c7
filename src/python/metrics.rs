//! Metric functions (mirrors `gan/metrics.rs`).

use super::conv::rows;
use super::errors::IntoPy;
use super::robot::PyRobot;
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Flattens q of shape (N, k, dof) or (N, dof) to rows.
fn q_rows(q: &Bound<'_, PyAny>, dof: usize) -> PyResult<Vec<f64>> {
    let a = super::conv::as_f64(q, "q")?;
    if a.shape().last() != Some(&dof) {
        return Err(super::errors::to_pyerr(crate::Error::shape(
            "q",
            format!("(N, k, {dof}) or (N, {dof})"),
            format!("{:?}", a.shape()),
        )));
    }
    Ok(a.readonly().as_slice().map_err(PyErr::from)?.to_vec())
}

/// Statistics of position errors (metres): dict with count, mean, median, p95, max, rmse.
#[pyfunction]
pub fn error_stats<'py>(py: Python<'py>, errors: Vec<f64>) -> PyResult<Bound<'py, PyDict>> {
    let s = crate::metrics::error_stats(&errors);
    let d = PyDict::new(py);
    d.set_item("count", s.count)?;
    d.set_item("mean", s.mean)?;
    d.set_item("median", s.median)?;
    d.set_item("p95", s.p95)?;
    d.set_item("max", s.max)?;
    d.set_item("rmse", s.rmse)?;
    Ok(d)
}

/// GRMSE % = 100 · RMSE(errors) / reach.
#[pyfunction]
pub fn grmse_percent(errors: Vec<f64>, reach: f64) -> f64 {
    crate::metrics::grmse_percent(&errors, reach)
}

/// Branch coverage of paper-arm solutions q (N, k, 3) for targets x (N, 3).
#[pyfunction]
#[pyo3(signature = (robot, x, q, tol_q=0.1, tol_x=1e-3))]
pub fn branch_coverage(
    robot: &PyRobot,
    x: &Bound<'_, PyAny>,
    q: &Bound<'_, PyAny>,
    tol_q: f64,
    tol_x: f64,
) -> PyResult<f64> {
    let (x, _) = rows(x, "x", 3)?;
    let q = q_rows(q, robot.inner.dof())?;
    crate::metrics::branch_coverage(&robot.inner, &x, &q, tol_q, tol_x).py()
}

/// Distance (m) between the centroid of FK(q) and the centroid of the targets (paper Fig. 7).
#[pyfunction]
pub fn centroid_gap(robot: &PyRobot, x: &Bound<'_, PyAny>, q: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (x, _) = rows(x, "x", 3)?;
    let q = q_rows(q, robot.inner.dof())?;
    Ok(crate::metrics::centroid_gap(&robot.inner, &x, &q))
}

/// Fraction of (non-NaN) configurations in collision.
#[pyfunction]
pub fn collision_rate(robot: &PyRobot, q: &Bound<'_, PyAny>) -> PyResult<f64> {
    let q = q_rows(q, robot.inner.dof())?;
    Ok(crate::metrics::collision_rate(&robot.inner, &q))
}
