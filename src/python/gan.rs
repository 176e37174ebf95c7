//! `train`, `IkModel` and `Solutions` (mirrors `gan/` and `solver.rs`).

use super::config::PyTrainConfig;
use super::conv::{batch, out_shape, to_array};
use super::dataset::PyDataset;
use super::errors::IntoPy;
use super::robot::PyRobot;
use crate::gan::{self, EpochReport, IkModel};
use crate::solver::{solve, Refine, Solutions, SolveConfig};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// A trained generator with its robot and history.
#[pyclass(name = "IkModel", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyIkModel {
    pub inner: IkModel,
}

fn fmt_secs(s: f64) -> String {
    if !s.is_finite() {
        return "?".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

/// A one-line progress bar on stderr, redrawn at most every 0.2 s.
pub struct Bar {
    last: Option<Instant>,
}

impl Bar {
    pub fn new() -> Self {
        Bar { last: None }
    }
    pub fn draw(&mut self, r: &EpochReport) {
        let now = Instant::now();
        let done = r.epoch >= r.epochs;
        if !done && self.last.is_some_and(|t| now.duration_since(t).as_secs_f64() < 0.2) {
            return;
        }
        self.last = Some(now);
        let frac = r.epoch as f64 / r.epochs.max(1) as f64;
        let w = 24;
        let fill = (frac * w as f64).round() as usize;
        let eta =
            if r.epoch > 0 { r.elapsed / r.epoch as f64 * (r.epochs - r.epoch) as f64 } else { f64::NAN };
        let mut e = std::io::stderr();
        let _ = write!(
            e,
            "\r[{}{}] epoch {}/{}  D {:.3}  G {:.3}  val {:.2} mm  {} elapsed, ETA {}   ",
            "#".repeat(fill),
            "-".repeat(w - fill),
            r.epoch,
            r.epochs,
            r.d_loss,
            r.g_loss,
            r.val_error * 1e3,
            fmt_secs(r.elapsed),
            fmt_secs(eta)
        );
        if done {
            let _ = writeln!(e);
        }
        let _ = e.flush();
    }
}

/// Trains a model on `dataset` for `robot`. The GIL is released while training; `progress`
/// draws a bar on stderr; `callback(report: dict) -> bool | None` runs after each epoch
/// (return False to stop). Ctrl-C stops training and raises KeyboardInterrupt. With
/// `checkpoint` (a path), training writes that file every `checkpoint_every` epochs (0 = at
/// the end) and when stopped, atomically; it resumes from it if and only if `resume=True`
/// (the CLI's rule, `gan::train_resumable`): resuming needs the file, and an existing file
/// without `resume` is a ModelFileError naming it.
#[pyfunction]
#[pyo3(signature = (robot, dataset, config=None, progress=true, callback=None, checkpoint=None, checkpoint_every=0, resume=false))]
#[allow(clippy::too_many_arguments)] // the Python signature
pub fn train(
    py: Python<'_>,
    robot: &PyRobot,
    dataset: &PyDataset,
    config: Option<&PyTrainConfig>,
    progress: bool,
    callback: Option<Py<PyAny>>,
    checkpoint: Option<PathBuf>,
    checkpoint_every: usize,
    resume: bool,
) -> PyResult<PyIkModel> {
    let cfg = config.map(|c| c.inner.clone()).unwrap_or_default();
    let (r, d) = (&robot.inner, &dataset.inner);
    let mut pending: Option<PyErr> = None;
    let mut bar = Bar::new();
    let result = py.detach(|| {
        let mut report = |rep: &EpochReport| {
            if progress {
                bar.draw(rep);
            }
            Python::attach(|py| {
                if let Err(e) = py.check_signals() {
                    pending = Some(e);
                    return false;
                }
                if let Some(cb) = &callback {
                    let dict = PyDict::new(py);
                    let _ = dict.set_item("epoch", rep.epoch);
                    let _ = dict.set_item("epochs", rep.epochs);
                    let _ = dict.set_item("d_loss", rep.d_loss);
                    let _ = dict.set_item("g_loss", rep.g_loss);
                    let _ = dict.set_item("val_error", rep.val_error);
                    let _ = dict.set_item("elapsed", rep.elapsed);
                    match cb.call1(py, (dict,)) {
                        Ok(v) => {
                            if v.bind(py).extract::<bool>().ok() == Some(false) {
                                return false;
                            }
                        }
                        Err(e) => {
                            pending = Some(e);
                            return false;
                        }
                    }
                }
                true
            })
        };
        match &checkpoint {
            Some(path) => {
                let plan = gan::Checkpointing { path, every: checkpoint_every, resume };
                gan::train_resumable(r, d, &cfg, &plan, &mut report).map(|(m, _)| m)
            }
            None => gan::train(r, d, &cfg, &mut report),
        }
    });
    if let Some(e) = pending {
        return Err(e);
    }
    Ok(PyIkModel { inner: result.py()? })
}

/// Distinct IK solutions of a batch of targets.
#[pyclass(name = "Solutions", module = "ganpso_rs._core")]
pub struct PySolutions {
    inner: Solutions,
    single: bool,
}

impl PySolutions {
    fn shape(&self, rest: &[usize]) -> Vec<usize> {
        let mut s = if self.single { vec![] } else { vec![self.inner.n] };
        s.push(self.inner.k);
        s.extend_from_slice(rest);
        s
    }
}

#[pymethods]
impl PySolutions {
    /// Joint solutions (N, k, dof); NaN rows where fewer than k distinct solutions exist.
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.q.clone(), &self.shape(&[self.inner.dof]))
    }
    /// Position errors (N, k) in metres (NaN for absent rows).
    #[getter]
    fn position_error<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.error.clone(), &self.shape(&[]))
    }
    /// Whether each row collides (N, k).
    #[getter]
    fn collision<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.collision.clone(), &self.shape(&[]))
    }
    /// Valid rows: error ≤ tol and collision-free (N, k).
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.valid.clone(), &self.shape(&[]))
    }
    /// Whether each target got at least one valid solution (N,).
    #[getter]
    fn reachable<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        if self.single {
            return Ok(pyo3::types::PyBool::new(py, self.inner.reachable[0]).to_owned().into_any());
        }
        to_array(py, self.inner.reachable.clone(), &[self.inner.n])
    }
    /// Number of valid solutions per target (N,).
    #[getter]
    fn count<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let k = self.inner.k;
        let c: Vec<i64> =
            self.inner.valid.chunks(k).map(|v| v.iter().filter(|b| **b).count() as i64).collect();
        if self.single {
            return Ok(pyo3::types::PyInt::new(py, c[0]).into_any());
        }
        to_array(py, c, &[self.inner.n])
    }
    /// Swarm evaluations spent.
    #[getter]
    fn evaluations(&self) -> usize {
        self.inner.evaluations
    }
    fn __repr__(&self) -> String {
        let valid = self.inner.valid.iter().filter(|v| **v).count();
        format!("Solutions(targets={}, k={}, valid={valid})", self.inner.n, self.inner.k)
    }
}

#[pymethods]
impl PyIkModel {
    /// Raw generator samples (no refinement): x (N, 3) → (N, n_samples, dof).
    #[pyo3(signature = (x, n_samples=1, seed=0))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        n_samples: usize,
        seed: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let b = batch(x, "x", 3)?;
        let m = &self.inner;
        let out = py.detach(|| m.predict(&b.data, n_samples, seed)).py()?;
        to_array(py, out, &out_shape(&b, &[n_samples, m.dof()]))
    }

    /// Distinct collision-free solutions: x (N, 3) → Solutions with q (N, k, dof).
    /// refine="pso" refines generator samples by the swarm + polish and returns only valid
    /// solutions; "none" returns raw samples, flagged. An unreachable target is reported by
    /// `reachable`, not raised; NaN targets raise.
    #[pyo3(signature = (x, n_solutions=8, refine="pso", seed=0, candidates=0, tol=1e-6, distinct=0.1, explore=8))]
    fn solve(
        &self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        n_solutions: usize,
        refine: &str,
        seed: u64,
        candidates: usize,
        tol: f64,
        distinct: f64,
        explore: usize,
    ) -> PyResult<PySolutions> {
        let refine: Refine = refine.parse().py()?;
        let b = batch(x, "x", 3)?;
        let cfg = SolveConfig {
            n_solutions,
            refine,
            candidates,
            seed,
            tol,
            distinct,
            explore,
            ..SolveConfig::default()
        };
        let m = &self.inner;
        let sol = py.detach(|| solve(m, &b.data, &cfg)).py()?;
        Ok(PySolutions { inner: sol, single: b.single })
    }

    /// A continuous, collision-free joint trajectory along a Cartesian path (T, 3): dict with
    /// q (T, dof), qdot (T, dof) from eq. 24, position_error (T,), collision (T,), switches
    /// (waypoint indices where the branch had to change) and max_step (rad).
    #[pyo3(signature = (path, dt=0.01, max_step=0.2, tol=1e-6, seed=0))]
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
        path: &Bound<'py, PyAny>,
        dt: f64,
        max_step: f64,
        tol: f64,
        seed: u64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (p, t_n) = super::conv::rows(path, "path", 3)?;
        let cfg = crate::trajectory::TrajectoryConfig { dt, max_step, tol, seed };
        let m = &self.inner;
        let tr = py.detach(|| crate::trajectory::trajectory(m, &p, &cfg)).py()?;
        let d = m.dof();
        let out = PyDict::new(py);
        out.set_item("q", to_array(py, tr.q, &[t_n, d])?)?;
        out.set_item("qdot", to_array(py, tr.qdot, &[t_n, d])?)?;
        out.set_item("position_error", to_array(py, tr.error, &[t_n])?)?;
        out.set_item("collision", to_array(py, tr.collision, &[t_n])?)?;
        out.set_item("switches", tr.switches)?;
        out.set_item("max_step", tr.max_step)?;
        Ok(out)
    }

    /// Per-epoch training history: dict of numpy arrays (d_loss, g_loss, val_error,
    /// val_error_median, refined_error in metres, time in seconds).
    #[getter]
    fn history<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let h = &self.inner.history;
        let d = PyDict::new(py);
        for (k, v) in [
            ("d_loss", &h.d_loss),
            ("g_loss", &h.g_loss),
            ("val_error", &h.val_error),
            ("val_error_median", &h.val_error_median),
            ("refined_error", &h.refined_error),
            ("time", &h.time),
        ] {
            d.set_item(k, to_array(py, v.clone(), &[v.len()])?)?;
        }
        Ok(d)
    }
    #[getter]
    fn robot(&self) -> PyRobot {
        PyRobot { inner: self.inner.robot.clone() }
    }
    #[getter]
    fn config(&self) -> PyTrainConfig {
        PyTrainConfig { inner: self.inner.config.clone() }
    }
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    /// Saves weights (safetensors) and metadata (robot, config, history), atomically.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let m = &self.inner;
        py.detach(|| gan::save(m, None, &path)).py()
    }
    /// Loads a model file written by `save` (or a CLI checkpoint).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let (m, _) = py.detach(|| gan::load(&path)).py()?;
        Ok(PyIkModel { inner: m })
    }
    fn __repr__(&self) -> String {
        format!(
            "IkModel(robot={:?}, mode={:?}, epochs_trained={})",
            self.inner.robot.name(),
            self.inner.config.mode.name(),
            self.inner.history.val_error.len()
        )
    }
}
