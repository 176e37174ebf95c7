//! `Dataset` and `generate_dataset` (mirrors `dataset/`).

use super::conv::{to_array, Array};
use super::pickle::{self, Pickle};
use super::robot::PyRobot;
use super::signals::interruptible;
use crate::dataset::Dataset;
use pyo3::prelude::*;
use std::path::PathBuf;

/// Joint configurations `q` (N, dof), their end-effector positions `x` (N, 3) and full
/// poses `pose` (N, 4, 4).
#[pyclass(name = "Dataset", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyDataset {
    pub inner: Dataset,
}

impl Pickle for PyDataset {
    const WHAT: &'static str = "Dataset";
    type State = Dataset;
    fn state(&self) -> Dataset {
        self.inner.clone()
    }
    fn restore(d: Dataset) -> crate::Result<Self> {
        Ok(PyDataset { inner: d.validated()? })
    }
}

#[pymethods]
impl PyDataset {
    /// A dataset from arrays q (N, dof) and x (N, 3) for `robot` (the rotations of `pose`
    /// are the FK of q).
    #[new]
    fn new(robot: &PyRobot, q: Array, x: Array) -> PyResult<Self> {
        let (q, _) = q.rows("q", robot.inner.dof())?;
        let (x, _) = x.rows("x", 3)?;
        Ok(PyDataset { inner: Dataset::from_arrays(&robot.inner, q, x)? })
    }
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.q.clone(), &[self.inner.len(), self.inner.dof])
    }
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.x.clone(), &[self.inner.len(), 3])
    }
    /// The end-effector poses (N, 4, 4): rotation from the FK of q, translation `x`.
    /// InvalidValueError when unknown (a file without rotations loaded without its robot).
    #[getter]
    fn pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = &self.inner;
        if !d.has_poses() {
            return Err(crate::Error::invalid(
                "pose",
                format!(
                    "this dataset (robot {:?}) has no rotations: it was read from a file without them and without its robot; pass robot= to Dataset.load",
                    d.robot
                ),
            )
            .into());
        }
        let mut out = vec![0.0; d.len() * 16];
        for (i, m) in out.chunks_exact_mut(16).enumerate() {
            d.pose(i).expect("rotations are known").write_row_major(m);
        }
        to_array(py, out, &[d.len(), 4, 4])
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
        let (a, b, c) = self.inner.split(train, val)?;
        Ok((PyDataset { inner: a }, PyDataset { inner: b }, PyDataset { inner: c }))
    }
    /// Saves as .npz (arrays q, x, rot (N, 3, 3), meta), atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let d = &self.inner;
        Ok(py.detach(|| d.save(&path))?)
    }
    /// Loads a .npz written by `save` (or numpy's with q and x). `robot` (checked against the
    /// file's) gives the rotations of a file without them and verifies stored ones; without
    /// it the preset the file names is used, when it matches.
    #[staticmethod]
    #[pyo3(signature = (path, robot=None))]
    fn load(py: Python<'_>, path: PathBuf, robot: Option<&PyRobot>) -> PyResult<Self> {
        let robot = robot.map(|r| &r.inner);
        Ok(PyDataset { inner: py.detach(|| Dataset::load(&path, robot))? })
    }
    /// Pickle support (datasets travel to Ray workers with their seed and robot name).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        pickle::reduce(slf)
    }
    #[staticmethod]
    fn _from_state(json: &str) -> PyResult<Self> {
        pickle::from_state(json)
    }
    fn __repr__(&self) -> String {
        format!("Dataset(robot={:?}, n={}, dof={})", self.inner.robot, self.inner.len(), self.inner.dof)
    }
}

/// `n` samples of `robot`, uniform over its joint box; with `collision_free`, colliding
/// configurations are rejected and redrawn. Same seed → same dataset on any thread count.
/// Ctrl-C stops it (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (robot, n, seed=0, collision_free=true))]
pub fn generate_dataset(
    py: Python<'_>,
    robot: &PyRobot,
    #[pyo3(from_py_with = super::conv::count)] n: usize,
    #[pyo3(from_py_with = super::conv::seed)] seed: u64,
    collision_free: bool,
) -> PyResult<PyDataset> {
    let r = &robot.inner;
    let ds = interruptible(py, n <= 4096, || Dataset::generate(r, n, seed, collision_free))??;
    Ok(PyDataset { inner: ds })
}
