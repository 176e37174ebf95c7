//! `Dataset` and `generate_dataset` (mirrors `dataset/`).

use super::conv::to_array;
use super::errors::IntoPy;
use super::robot::PyRobot;
use crate::dataset::Dataset;
use pyo3::prelude::*;
use std::path::PathBuf;

/// Joint configurations `q` (N, dof) and their end-effector positions `x` (N, 3).
#[pyclass(name = "Dataset", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyDataset {
    pub inner: Dataset,
}

#[pymethods]
impl PyDataset {
    /// A dataset from arrays q (N, dof) and x (N, 3) for `robot`.
    #[new]
    fn new(robot: &PyRobot, q: &Bound<'_, PyAny>, x: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (q, _) = super::conv::rows(q, "q", robot.inner.dof())?;
        let (x, _) = super::conv::rows(x, "x", 3)?;
        Ok(PyDataset { inner: Dataset::from_arrays(&robot.inner, q, x).py()? })
    }
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.q.clone(), &[self.inner.len(), self.inner.dof])
    }
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.x.clone(), &[self.inner.len(), 3])
    }
    #[getter]
    fn robot(&self) -> String {
        self.inner.robot.clone()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }
    #[getter]
    fn collision_free(&self) -> bool {
        self.inner.collision_free
    }
    fn __len__(&self) -> usize {
        self.inner.len()
    }
    /// Splits into (train, val, test) by fractions.
    #[pyo3(signature = (train=0.8, val=0.1))]
    fn split(&self, train: f64, val: f64) -> PyResult<(PyDataset, PyDataset, PyDataset)> {
        let (a, b, c) = self.inner.split(train, val).py()?;
        Ok((PyDataset { inner: a }, PyDataset { inner: b }, PyDataset { inner: c }))
    }
    /// Saves as .npz (arrays q, x, meta), atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let d = &self.inner;
        py.detach(|| d.save(&path)).py()
    }
    /// Loads a .npz written by `save`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(PyDataset { inner: py.detach(|| Dataset::load(&path)).py()? })
    }
    /// Rebuilds a dataset from its parts (used by pickle).
    #[staticmethod]
    fn _from_parts(
        robot: String,
        q: &Bound<'_, PyAny>,
        x: &Bound<'_, PyAny>,
        dof: usize,
        seed: u64,
        collision_free: bool,
    ) -> PyResult<Self> {
        let (q, n) = super::conv::rows(q, "q", dof)?;
        let (x, nx) = super::conv::rows(x, "x", 3)?;
        if n != nx {
            return Err(super::errors::to_pyerr(crate::Error::shape(
                "x",
                format!("({n}, 3) to match q"),
                format!("({nx}, 3)"),
            )));
        }
        crate::error::ensure_finite("q", &q).py()?;
        crate::error::ensure_finite("x", &x).py()?;
        Ok(PyDataset { inner: Dataset { robot, dof, q, x, seed, collision_free } })
    }
    /// Pickle support (datasets travel to Ray workers with their seed and robot name).
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyAny>, (String, Bound<'py, PyAny>, Bound<'py, PyAny>, usize, u64, bool))> {
        let f = py.get_type::<Self>().getattr("_from_parts")?;
        let d = &self.inner;
        Ok((f, (d.robot.clone(), self.q(py)?, self.x(py)?, d.dof, d.seed, d.collision_free)))
    }
    fn __repr__(&self) -> String {
        format!("Dataset(robot={:?}, n={}, dof={})", self.inner.robot, self.inner.len(), self.inner.dof)
    }
}

/// `n` samples of `robot`, uniform over its joint box; with `collision_free`, colliding
/// configurations are rejected and redrawn. Same seed → same dataset on any thread count.
#[pyfunction]
#[pyo3(signature = (robot, n, seed=0, collision_free=true))]
pub fn generate_dataset(
    py: Python<'_>,
    robot: &PyRobot,
    n: usize,
    seed: u64,
    collision_free: bool,
) -> PyResult<PyDataset> {
    let r = &robot.inner;
    Ok(PyDataset { inner: py.detach(|| Dataset::generate(r, n, seed, collision_free)).py()? })
}
