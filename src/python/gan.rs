//! `train`, `IkModel` and `Solutions` (mirrors `gan/` and `solver.rs`).

use super::config::PyTrainConfig;
use super::conv::{to_array, Targets};
use super::dataset::PyDataset;
use super::robot::PyRobot;
use super::signals::interruptible;

/// `targets × max(n_solutions, 8)` up to which `solve` runs inline (see there).
const SMALL_SOLVE: usize = 1024;
use crate::gan::{self, EpochReport, IkModel};
use crate::solver::{solve, Refine, Solutions, SolveConfig};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A trained generator with its robot and history.
#[pyclass(name = "IkModel", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyIkModel {
    pub inner: IkModel,
}

/// A `tqdm` bar on stderr fed by the per-epoch reports (created at the first report, so a
/// resumed run starts at its epoch).
struct Progress {
    bar: Option<Py<PyAny>>,
}

impl Progress {
    fn update(&mut self, py: Python<'_>, r: &EpochReport) -> PyResult<()> {
        let bar = match &self.bar {
            Some(b) => b.bind(py).clone(),
            None => {
                let kw = PyDict::new(py);
                kw.set_item("total", r.epochs)?;
                kw.set_item("initial", r.epoch.saturating_sub(1))?;
                kw.set_item("unit", "epoch")?;
                kw.set_item("file", py.import("sys")?.getattr("stderr")?)?;
                let b = py.import("tqdm.auto")?.getattr("tqdm")?.call((), Some(&kw))?;
                self.bar = Some(b.clone().unbind());
                b
            }
        };
        let post = PyDict::new(py);
        post.set_item("D", format!("{:.3}", r.d_loss))?;
        post.set_item("G", format!("{:.3}", r.g_loss))?;
        post.set_item("val_mm", format!("{:.2}", r.val_error * 1e3))?;
        let kw = PyDict::new(py);
        kw.set_item("refresh", false)?;
        bar.call_method("set_postfix", (post,), Some(&kw))?;
        let done: usize = bar.getattr("n")?.extract()?;
        bar.call_method1("update", (r.epoch.saturating_sub(done),))?;
        Ok(())
    }
    fn close(&mut self, py: Python<'_>) -> PyResult<()> {
        match self.bar.take() {
            Some(b) => b.call_method0(py, "close").map(|_| ()),
            None => Ok(()),
        }
    }
}

/// The report as the dict `callback` receives.
fn report_dict<'py>(py: Python<'py>, rep: &EpochReport) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("epoch", rep.epoch)?;
    dict.set_item("epochs", rep.epochs)?;
    dict.set_item("d_loss", rep.d_loss)?;
    dict.set_item("g_loss", rep.g_loss)?;
    dict.set_item("val_error", rep.val_error)?;
    dict.set_item("elapsed", rep.elapsed)?;
    Ok(dict)
}

/// One epoch seen from Python: the bar, the callback. `Ok(false)` stops training.
fn on_epoch(
    py: Python<'_>,
    rep: &EpochReport,
    bar: Option<&mut Progress>,
    cb: Option<&Py<PyAny>>,
) -> PyResult<bool> {
    if let Some(bar) = bar {
        bar.update(py, rep)?;
    }
    match cb {
        Some(cb) => {
            Ok(cb.call1(py, (report_dict(py, rep)?,))?.bind(py).extract::<bool>().ok() != Some(false))
        }
        None => Ok(true),
    }
}

/// Trains a model on `dataset` for `robot`. The GIL is released while training; `progress`
/// shows a `tqdm` bar on stderr; `callback(report: dict) -> bool | None` runs after each epoch
/// (return False to stop). Ctrl-C stops training within a minibatch and raises
/// KeyboardInterrupt (with `checkpoint`, the last whole epoch is saved first). With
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
    #[pyo3(from_py_with = super::conv::count)] checkpoint_every: usize,
    resume: bool,
) -> PyResult<PyIkModel> {
    if let Some(cb) = &callback {
        if !cb.bind(py).is_callable() {
            let got = cb.bind(py).get_type().name()?.to_string();
            let why = format!("must be a callable (report: dict) -> bool | None, got {got}");
            return Err(crate::Error::invalid("callback", why).into());
        }
    }
    let cfg = config.map(|c| c.inner.clone()).unwrap_or_default();
    let (r, d) = (&robot.inner, &dataset.inner);
    let mut pending: Option<PyErr> = None;
    let mut bar = progress.then_some(Progress { bar: None });
    let result = interruptible(py, false, || {
        let mut report = |rep: &EpochReport| {
            Python::attach(|py| match on_epoch(py, rep, bar.as_mut(), callback.as_ref()) {
                Ok(go) => go,
                Err(e) => {
                    pending = Some(e);
                    false
                }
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
    if let Some(b) = bar.as_mut() {
        b.close(py)?;
    }
    if let Some(e) = pending {
        return Err(e);
    }
    Ok(PyIkModel { inner: result?? })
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
    /// Orientation errors (N, k) in radians for pose targets (NaN for position targets and
    /// absent rows).
    #[getter]
    fn orientation_error<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_array(py, self.inner.rot_error.clone(), &self.shape(&[]))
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
    /// Cost evaluations of the particle swarms the solve ran, over all targets: the swarm
    /// refinement of position targets; for pose targets only the last-resort swarm (0 when
    /// the Levenberg–Marquardt polish solved every target, which it usually does).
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
        x: Targets,
        #[pyo3(from_py_with = super::conv::count)] n_samples: usize,
        #[pyo3(from_py_with = super::conv::seed)] seed: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.inner;
        let (n, single) = x.len_single();
        let small = n.saturating_mul(n_samples) <= 4096;
        let out = interruptible(py, small, || match &x {
            Targets::Positions(b) => m.predict(&b.data, n_samples, seed),
            Targets::Poses { poses, .. } => m.predict_poses(poses, n_samples, seed),
        })??;
        let mut shape = if single { vec![] } else { vec![n] };
        shape.extend([n_samples, m.dof()]);
        to_array(py, out, &shape)
    }

    /// Distinct collision-free solutions: targets → Solutions with q (N, k, dof). Targets are
    /// positions (N, 3), or for a pose model poses (N, 4, 4) / position + quaternion (N, 7).
    /// refine="pso" refines generator samples by the swarm + polish and returns only valid
    /// solutions; "none" returns raw samples, flagged. Pose targets: a Levenberg–Marquardt
    /// polish seeded by `seeds` ("generator", or the ablations "uniform" / "zero"), valid
    /// within `tol` m and `tol_rot` rad. `distinct` (rad, largest wrapped joint difference):
    /// None = 0.1, or 1e-3 for refined pose targets of an arm of at most 6 joints (isolated
    /// roots; raw samples, `refine="none"`, keep 0.1).
    /// An unreachable target is reported by `reachable`,
    /// not raised; NaN targets raise.
    #[pyo3(signature = (x, n_solutions=8, refine="pso", seed=0, candidates=0, tol=1e-6, distinct=None, explore=8, tol_rot=1e-6, seeds="generator"))]
    #[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
    fn solve(
        &self,
        py: Python<'_>,
        x: Targets,
        #[pyo3(from_py_with = super::conv::count)] n_solutions: usize,
        refine: &str,
        #[pyo3(from_py_with = super::conv::seed)] seed: u64,
        #[pyo3(from_py_with = super::conv::count)] candidates: usize,
        tol: f64,
        distinct: Option<f64>,
        #[pyo3(from_py_with = super::conv::count)] explore: usize,
        tol_rot: f64,
        seeds: &str,
    ) -> PyResult<PySolutions> {
        let refine: Refine = refine.parse()?;
        let seeds: crate::solver::Seeds = seeds.parse()?;
        let (n, single) = x.len_single();
        let cfg = SolveConfig {
            n_solutions,
            refine,
            candidates,
            seed,
            tol,
            distinct,
            explore,
            tol_rot,
            seeds,
            ..SolveConfig::default()
        };
        let m = &self.inner;
        // A few targets run on this thread: a worker thread and its wake-up would cost more
        // than the work (tens of µs per target), whose bounded search ends well within the
        // Ctrl-C latency.
        let small = n.saturating_mul(n_solutions.max(8).saturating_add(candidates)) <= SMALL_SOLVE;
        let sol = interruptible(py, small, || match &x {
            Targets::Positions(b) => solve(m, &b.data, &cfg),
            Targets::Poses { poses, .. } => crate::solver::solve_poses(m, poses, &cfg),
        })??;
        Ok(PySolutions { inner: sol, single })
    }

    /// A continuous, collision-free joint trajectory along a Cartesian path: positions (T, 3),
    /// or for a pose model poses (T, 4, 4) / position + quaternion (T, 7). Dict with q (T, dof),
    /// qdot (T, dof) from eq. 24 (of the path's linear velocity, or of its twist along poses),
    /// position_error (T,), orientation_error (T,; NaN along positions), collision (T,),
    /// switches (waypoint indices where the branch had to change) and max_step (rad).
    #[pyo3(signature = (path, dt=0.01, max_step=0.2, tol=1e-6, seed=0, tol_rot=1e-6))]
    #[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
        path: Targets,
        dt: f64,
        max_step: f64,
        tol: f64,
        #[pyo3(from_py_with = super::conv::seed)] seed: u64,
        tol_rot: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (t_n, _) = path.len_single();
        let cfg = crate::trajectory::TrajectoryConfig { dt, max_step, tol, tol_rot, seed };
        let m = &self.inner;
        let tr = interruptible(py, false, || match &path {
            Targets::Positions(b) => crate::trajectory::trajectory(m, &b.data, &cfg),
            Targets::Poses { poses, .. } => {
                m.expect_target(crate::gan::Target::Pose)?;
                crate::trajectory::trajectory_poses(m, poses, &cfg)
            }
        })??;
        let d = m.dof();
        let out = PyDict::new(py);
        out.set_item("q", to_array(py, tr.q, &[t_n, d])?)?;
        out.set_item("qdot", to_array(py, tr.qdot, &[t_n, d])?)?;
        out.set_item("position_error", to_array(py, tr.error, &[t_n])?)?;
        out.set_item("orientation_error", to_array(py, tr.rot_error, &[t_n])?)?;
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
    /// With `order_codes` (TrainConfig): the training-time number of each code, best first
    /// (code k of `predict` / `solve` was code `code_order[k]` in training); [] if the codes
    /// were not reordered.
    #[getter]
    fn code_order(&self) -> Vec<usize> {
        self.inner.history.code_order.clone()
    }
    /// With `order_codes`: each code's median raw position error (m) on the targets it was
    /// ranked on, in the model's code order (ascending); empty if not reordered.
    #[getter]
    fn code_error_median<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = &self.inner.history.code_error_median;
        to_array(py, v.clone(), &[v.len()])
    }
    /// A copy of the model's robot (each access makes one): changing it does not change the
    /// model — pass it to `with_robot` for that.
    #[getter]
    fn robot(&self) -> PyRobot {
        PyRobot { inner: self.inner.robot.clone() }
    }
    /// This model with `robot`'s collision scene (link radii, allowed pairs, ground,
    /// obstacles): solve and trajectory then avoid it. The kinematics must be the model's
    /// own (InvalidValueError naming what differs). The model itself is unchanged.
    fn with_robot(&self, robot: &PyRobot) -> PyResult<PyIkModel> {
        Ok(PyIkModel { inner: self.inner.with_robot(&robot.inner)? })
    }
    /// This model with its mode codes renumbered best first, as training with
    /// `order_codes=True` ends (for a model trained without it): the codes are ranked by their
    /// median raw position error on 2 000 reachable targets of the config's seed and the
    /// generator's weights permuted, so code 0 (what `predict(x, 1)` returns) is the most
    /// accurate; `code_order` then says which training code each one was. The model itself is
    /// unchanged. InvalidValueError for a model with fewer than 2 codes.
    fn with_codes_ordered(&self, py: Python<'_>) -> PyResult<PyIkModel> {
        let mut m = self.inner.clone();
        interruptible(py, false, || gan::order_codes(&mut m))??;
        Ok(PyIkModel { inner: m })
    }
    /// This pose model with a correction pass fitted to its generator on `dataset` (its
    /// training split, as `train` splits it): `hidden` widths, `epochs` epochs of Adam at `lr`
    /// decayed by `lr_decay` per epoch (TrainConfig's correct_hidden, correct_epochs,
    /// correct_lr, correct_lr_decay, which the returned model's config carries; training
    /// with them set does this at the end of the run). The pass moves each decoded sample by
    /// a joint change computed from the target, the sample and the sample's FK residual; the
    /// fit's collision term counts clearances below `margin` (m, correct_margin);
    /// `predict` then returns the corrected samples (a sample keeps its first-pass value
    /// where the pass would raise its pose error or bring it into contact); the solver
    /// keeps seeding from the first pass. Ctrl-C raises KeyboardInterrupt.
    /// The model itself is unchanged.
    #[pyo3(signature = (dataset, hidden=vec![128, 128], epochs=25, lr=1e-3, lr_decay=0.9, margin=0.005))]
    #[allow(clippy::too_many_arguments)] // the Python signature
    fn with_correction(
        &self,
        py: Python<'_>,
        dataset: &PyDataset,
        #[pyo3(from_py_with = super::conv::counts)] hidden: Vec<usize>,
        #[pyo3(from_py_with = super::conv::count)] epochs: usize,
        lr: f64,
        lr_decay: f64,
        margin: f64,
    ) -> PyResult<PyIkModel> {
        let mut m = self.inner.clone();
        m.config.correct_margin = margin;
        m.config.correct_hidden = hidden;
        m.config.correct_epochs = epochs;
        m.config.correct_lr = lr;
        m.config.correct_lr_decay = lr_decay;
        let d = &dataset.inner;
        interruptible(py, false, || gan::fit_correction(&mut m, d))??;
        Ok(PyIkModel { inner: m })
    }
    /// With the correction pass: the median raw position error (m) of its fit's validation
    /// samples before the fit (entry 0: the first pass alone) and after each epoch; empty
    /// without the pass.
    #[getter]
    fn correct_val_error_median<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = &self.inner.history.correct_val_error_median;
        to_array(py, v.clone(), &[v.len()])
    }
    /// With the correction pass: its fit's mean loss in each epoch (the FK term's pose error
    /// of the moved samples plus the collision term); empty without the pass.
    #[getter]
    fn correct_loss<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = &self.inner.history.correct_loss;
        to_array(py, v.clone(), &[v.len()])
    }
    /// "position" or "pose": what the model's targets are.
    #[getter]
    fn target(&self) -> &'static str {
        self.inner.target().name()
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
        Ok(py.detach(|| gan::save(m, None, &path))?)
    }
    /// Loads a model file written by `save` (or a CLI checkpoint).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let (m, _) = py.detach(|| gan::load(&path))?;
        Ok(PyIkModel { inner: m })
    }
    /// A model shipped in the package (`python/ganpso_rs/models/NAME-pose.safetensors`, pose
    /// targets), trained by `ganpso train --config configs/NAME-pose.toml` from its seed.
    #[staticmethod]
    fn pretrained(py: Python<'_>, name: &str) -> PyResult<Self> {
        let file: PathBuf = py.import("ganpso_rs")?.getattr("__file__")?.extract()?;
        let dir = file.parent().map(|p| p.join("models")).unwrap_or_default();
        let path = dir.join(format!("{name}-pose.safetensors"));
        if !path.is_file() {
            let mut names: Vec<String> = std::fs::read_dir(&dir)
                .map(|rd| {
                    rd.filter_map(|e| {
                        e.ok()?.file_name().to_str()?.strip_suffix("-pose.safetensors").map(str::to_string)
                    })
                    .collect()
                })
                .unwrap_or_default();
            names.sort();
            return Err(crate::Error::invalid(
                "pretrained",
                format!("no shipped model {name:?}; shipped: {names:?}"),
            )
            .into());
        }
        Self::load(py, path)
    }
    /// Pickling: the state is the model file's bytes (re-validated and checksummed on arrival).
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, pyo3::types::PyBytes>,))> {
        let py = slf.py();
        let bytes = gan::to_bytes(&slf.borrow().inner)?;
        Ok((py.get_type::<Self>().getattr("_from_bytes")?, (pyo3::types::PyBytes::new(py, &bytes),)))
    }
    #[staticmethod]
    fn _from_bytes(py: Python<'_>, data: Vec<u8>) -> PyResult<Self> {
        Ok(PyIkModel { inner: py.detach(|| gan::from_bytes(&data))? })
    }
    fn __copy__(&self) -> Self {
        PyIkModel { inner: self.inner.clone() }
    }
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        PyIkModel { inner: self.inner.clone() }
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
