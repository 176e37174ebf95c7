//! Metric functions (mirrors `gan/metrics.rs`).

use super::conv::Array;
use super::robot::PyRobot;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// q of shape (N, k, dof) or (N, dof) as rows.
fn q_rows(q: Array, dof: usize) -> crate::Result<Vec<f64>> {
    if q.shape.last() != Some(&dof) {
        return Err(crate::Error::shape(
            "q",
            format!("(N, k, {dof}) or (N, {dof})"),
            format!("{:?}", q.shape),
        ));
    }
    Ok(q.data)
}

/// Statistics of position errors (metres): dict with count, mean, median, p95, max, rmse.
/// Errors must be finite and >= 0 (InvalidValueError naming the entry); with `skip_nan`,
/// NaN entries (absent solution rows) are left out and `count` says how many were kept.
#[pyfunction]
#[pyo3(signature = (errors, skip_nan=false))]
pub fn error_stats<'py>(py: Python<'py>, errors: Vec<f64>, skip_nan: bool) -> PyResult<Bound<'py, PyDict>> {
    crate::metrics::check_errors(&errors, skip_nan)?;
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

/// GRMSE % = 100 · RMSE(errors) / reach; errors as for `error_stats`, reach finite and > 0.
#[pyfunction]
#[pyo3(signature = (errors, reach, skip_nan=false))]
pub fn grmse_percent(errors: Vec<f64>, reach: f64, skip_nan: bool) -> PyResult<f64> {
    crate::metrics::check_errors(&errors, skip_nan)?;
    crate::metrics::check_reach(reach)?;
    if errors.iter().all(|e| e.is_nan()) {
        return Err(crate::Error::invalid("errors", "no error to summarise").into());
    }
    Ok(crate::metrics::grmse_percent(&errors, reach))
}

/// Branch coverage of paper-arm solutions q (N, k, 3) for targets x (N, 3).
#[pyfunction]
#[pyo3(signature = (robot, x, q, tol_q=0.1, tol_x=1e-3))]
pub fn branch_coverage(robot: &PyRobot, x: Array, q: Array, tol_q: f64, tol_x: f64) -> PyResult<f64> {
    let (x, _) = x.rows("x", 3)?;
    let q = q_rows(q, robot.inner.dof())?;
    Ok(crate::metrics::branch_coverage(&robot.inner, &x, &q, tol_q, tol_x)?)
}

/// Distance (m) between the centroid of FK(q) and the centroid of the targets (paper Fig. 7):
/// x (N, 3), q (N, k, dof) or (N, dof) for the same N (NaN rows skipped).
#[pyfunction]
pub fn centroid_gap(robot: &PyRobot, x: Array, q: Array) -> PyResult<f64> {
    let (x, n) = x.rows("x", 3)?;
    if q.shape.len() < 2 || q.shape[0] != n {
        let d = robot.inner.dof();
        return Err(crate::Error::shape(
            "q",
            format!("({n}, k, {d}) or ({n}, {d}) like x"),
            format!("{:?}", q.shape),
        )
        .into());
    }
    let q = q_rows(q, robot.inner.dof())?;
    Ok(crate::metrics::checked_centroid_gap(&robot.inner, &x, &q)?)
}

/// Fraction of (non-NaN) configurations in collision.
#[pyfunction]
pub fn collision_rate(robot: &PyRobot, q: Array) -> PyResult<f64> {
    let q = q_rows(q, robot.inner.dof())?;
    Ok(crate::metrics::collision_rate(&robot.inner, &q))
}

/// Squared MMD (unbiased) between joint sets a (M, dof) and b (N, dof), Gaussian kernel of
/// width `sigma` rad on wrapped joint differences.
#[pyfunction]
#[pyo3(signature = (a, b, sigma=0.5))]
pub fn mmd2(a: Array, b: Array, sigma: f64) -> PyResult<f64> {
    let d = a.shape.last().copied().unwrap_or(0);
    let (a, _) = a.rows("a", d)?;
    let (b, _) = b.rows("b", d)?;
    Ok(crate::metrics::mmd2(&a, &b, d, sigma)?)
}

/// Branch coverage of a UR-structured robot: share of each pose's collision-free closed-form
/// branches (mod 2π) that the solutions q (N, k, 6) land on; poses (N, 4, 4) or (N, 7). With
/// `merge` > 0, branches closer than `merge` count as one (use the solve's `distinct`).
#[pyfunction]
#[pyo3(signature = (robot, poses, q, tol_q=1e-3, merge=0.0))]
pub fn ur_branch_coverage(
    robot: &PyRobot,
    poses: super::conv::Targets,
    q: Array,
    tol_q: f64,
    merge: f64,
) -> PyResult<f64> {
    let super::conv::Targets::Poses { poses, .. } = poses else {
        return Err(crate::Error::shape("poses", "(N, 4, 4) or (N, 7)", "(N, 3) positions").into());
    };
    let q = q_rows(q, robot.inner.dof())?;
    if !(tol_q.is_finite() && tol_q > 0.0 && merge.is_finite() && merge >= 0.0) {
        return Err(
            crate::Error::invalid("tol_q/merge", "tol_q must be finite > 0 and merge finite >= 0").into()
        );
    }
    Ok(crate::metrics::ur_branch_coverage(&robot.inner, &poses, &q, tol_q, merge)?)
}
