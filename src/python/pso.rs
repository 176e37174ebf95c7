//! `pso_minimize` (mirrors `pso/`): a Python callable scoring the whole swarm, or a
//! built-in objective by name that runs without Python.

use super::config::PyPsoConfig;
use super::conv::{to_array, Array};
use super::pickle::{self, Pickle};
use super::signals::interruptible;
use crate::pso::{minimize, BatchFn, Bounds, Builtin, PsoConfig, PsoResult, Swarm};
use crate::tune::TuneConfig;
use crate::Error;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

fn bounds_of(obj: &Bound<'_, PyAny>) -> PyResult<Bounds> {
    // A tuple is (lower, upper); anything else is an array (d, 2) of [lower, upper] rows.
    if let Ok(t) = obj.cast::<pyo3::types::PyTuple>() {
        if t.len() != 2 {
            return Err(
                Error::shape("bounds", "a (lower, upper) tuple", format!("a tuple of {}", t.len())).into()
            );
        }
        let (lo, hi): (Array, Array) = t.extract()?;
        return Ok(Bounds::new(lo.data, hi.data)?);
    }
    let (v, _) = obj.extract::<Array>()?.rows("bounds", 2).map_err(|_| {
        Error::shape("bounds", "(d, 2) [lower, upper] rows or a (lower, upper) tuple", "another shape")
    })?;
    let (lo, hi): (Vec<f64>, Vec<f64>) = v.chunks_exact(2).map(|c| (c[0], c[1])).unzip();
    Ok(Bounds::new(lo, hi)?)
}

/// Minimises `f` over the box `bounds` with a particle swarm.
///
/// `f` is a callable mapping positions (P, d) to costs (P,) — called once per iteration for
/// the whole swarm — or the name of a built-in objective ("sphere", "rosenbrock",
/// "rastrigin"), which runs entirely in Rust. `bounds` is (d, 2) or a (lower, upper) pair.
/// Returns a dict: x, cost, history, iterations, evaluations, converged.
#[pyfunction]
#[pyo3(signature = (f, bounds, config=None, init=None, **kwargs))]
pub fn pso_minimize<'py>(
    py: Python<'py>,
    f: &Bound<'py, PyAny>,
    bounds: &Bound<'py, PyAny>,
    config: Option<&PyPsoConfig>,
    init: Option<Array>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let bounds = bounds_of(bounds)?;
    let d = bounds.dim();
    let cfg = pso_config(config, kwargs)?;
    let init = init_rows(init, d)?;
    let res = if let Ok(name) = f.extract::<String>() {
        let obj = Builtin::from_name(&name)?;
        interruptible(py, false, || minimize(&obj, &bounds, &cfg, init.as_deref()))??
    } else {
        if !f.is_callable() {
            return Err(PyErr::from(Error::invalid(
                "f",
                "must be a callable (P, d) -> (P,) or a built-in name",
            )));
        }
        let raised: Mutex<Option<PyErr>> = Mutex::new(None);
        let func = f.clone().unbind();
        let obj = BatchFn(|x: &[f64], d: usize, out: &mut [f64]| -> crate::Result<()> {
            Python::attach(|py| {
                let p = out.len();
                let call = || -> PyResult<Vec<f64>> {
                    let arr = to_array(py, x.to_vec(), &[p, d])?;
                    let r = func.call1(py, (arr,))?;
                    Ok(r.bind(py).extract::<Array>()?.exact_raw("objective result", &[p])?)
                };
                match call() {
                    Ok(v) => {
                        out.copy_from_slice(&v);
                        Ok(())
                    }
                    Err(e) => {
                        let msg = e.to_string();
                        *raised.lock().unwrap() = Some(e);
                        Err(Error::Callback(msg))
                    }
                }
            })
        });
        let r = interruptible(py, false, || minimize(&obj, &bounds, &cfg, init.as_deref()))?;
        if let Some(e) = raised.lock().unwrap().take() {
            return Err(e);
        }
        r?
    };
    result_dict(py, &res)
}

/// A swarm result as the dict `pso_minimize` returns.
fn result_dict<'py>(py: Python<'py>, res: &PsoResult) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("x", to_array(py, res.best_x.clone(), &[res.best_x.len()])?)?;
    out.set_item("cost", res.best_cost)?;
    out.set_item("history", to_array(py, res.history.clone(), &[res.history.len()])?)?;
    out.set_item("iterations", res.iterations)?;
    out.set_item("evaluations", res.evaluations)?;
    out.set_item("converged", res.converged)?;
    Ok(out)
}

/// `config` with `kwargs` applied (PsoConfig fields).
fn pso_config(config: Option<&PyPsoConfig>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<PsoConfig> {
    let base = config.map(|c| c.inner.clone()).unwrap_or_default();
    match kwargs {
        Some(kw) if !kw.is_empty() => PyPsoConfig::build(&base, Some(kw)),
        _ => Ok(base),
    }
}

/// Optional k×d seed positions.
fn init_rows(init: Option<Array>, d: usize) -> PyResult<Option<Vec<f64>>> {
    match init {
        // (k, d), or one (d,) row; anything else (e.g. (2, 1) for d = 2) is a shape error.
        Some(a) if !matches!(a.shape.as_slice(), [_, w] if *w == d) && a.shape != [d] => {
            Err(Error::shape("init", format!("(k, {d}) or ({d},)"), format!("{:?}", a.shape)).into())
        }
        Some(a) => Ok(Some(a.data)),
        None => Ok(None),
    }
}

/// A particle swarm driven from outside, one batch at a time: `ask()` gives the positions
/// (P, d) to score (None once finished), `tell(costs)` takes their costs (P,) and moves the
/// swarm on. Scoring every batch gives exactly `pso_minimize`'s run for `swarm_index=0`
/// (same seed → same positions). Picklable (`to_json` / `Swarm.from_json`), so a search can
/// stop and resume elsewhere — the Ray Tune searcher (`ganpso_rs.ray_tune`) is built on it.
///
///     >>> import ganpso_rs as gp, numpy as np
///     >>> s = gp.Swarm(([-5.0, -5.0], [5.0, 5.0]), particles=10, iterations=50, seed=1)
///     >>> while (x := s.ask()) is not None:
///     ...     s.tell((x ** 2).sum(axis=1))
///     >>> r = s.result()
///     >>> bool(r["cost"] < 1e-3), r["iterations"]
///     (True, 50)
#[pyclass(name = "Swarm", module = "ganpso_rs._core")]
pub struct PySwarm {
    inner: Swarm,
}

impl Pickle for PySwarm {
    const WHAT: &'static str = "Swarm";
    /// The swarm's own JSON (its `to_json`, +inf costs as null).
    type State = serde_json::Value;
    fn state(&self) -> serde_json::Value {
        serde_json::from_str(&self.inner.to_json()).expect("swarm JSON parses")
    }
    fn restore(state: serde_json::Value) -> crate::Result<Self> {
        Ok(PySwarm { inner: Swarm::from_json(&state.to_string())? })
    }
}

#[pymethods]
impl PySwarm {
    #[new]
    #[pyo3(signature = (bounds, config=None, init=None, swarm_index=0, **kwargs))]
    fn new(
        bounds: &Bound<'_, PyAny>,
        config: Option<&PyPsoConfig>,
        init: Option<Array>,
        #[pyo3(from_py_with = super::conv::seed)] swarm_index: u64,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let bounds = bounds_of(bounds)?;
        let init = init_rows(init, bounds.dim())?;
        let cfg = pso_config(config, kwargs)?;
        Ok(PySwarm { inner: Swarm::new(bounds, cfg, init.as_deref(), swarm_index)? })
    }
    /// The positions (P, d) awaiting costs, or None once the run is finished.
    fn ask<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let (p, d) = (self.inner.particles(), self.inner.dim());
        self.inner.ask().map(|x| to_array(py, x.to_vec(), &[p, d])).transpose()
    }
    /// Costs (P,) of the positions last asked for (NaN counts as +inf).
    fn tell(&mut self, costs: Array) -> PyResult<()> {
        if costs.shape.len() != 1 {
            let (p, got) = (self.inner.particles(), format!("{:?}", costs.shape));
            return Err(Error::shape("costs", format!("({p},)"), got).into());
        }
        Ok(self.inner.tell(&costs.data)?)
    }
    /// Index of the batch `ask()` returns: 0 = initial positions, t = after t updates.
    #[getter]
    fn iteration(&self) -> usize {
        self.inner.iteration()
    }
    #[getter]
    fn finished(&self) -> bool {
        self.inner.is_finished()
    }
    #[getter]
    fn particles(&self) -> usize {
        self.inner.particles()
    }
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    #[getter]
    fn config(&self) -> PyPsoConfig {
        PyPsoConfig { inner: self.inner.config().clone() }
    }
    /// The best so far as `pso_minimize`'s dict (None before the first tell).
    fn result<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner.result().map(|r| result_dict(py, &r)).transpose()
    }
    /// The whole state as JSON (+inf costs as null).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<Self> {
        Ok(PySwarm { inner: Swarm::from_json(s)? })
    }
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        pickle::reduce(slf)
    }
    #[staticmethod]
    fn _from_state(json: &str) -> PyResult<Self> {
        pickle::from_state(json)
    }
    fn __repr__(&self) -> String {
        format!(
            "Swarm(particles={}, dim={}, iteration={}, finished={})",
            self.inner.particles(),
            self.inner.dim(),
            self.inner.iteration(),
            self.inner.is_finished()
        )
    }
}

/// The paper's Algorithm 2: tunes the learning rate and hidden width of `config` by a swarm
/// whose particles are short trainings (run in parallel, GIL released). Returns a dict:
/// best {lr, width, val_error (m)}, trials (list of those), history (best per iteration).
#[pyfunction]
#[pyo3(signature = (robot, dataset, config=None, particles=8, iterations=4, epochs=20, lr_min=1e-4, lr_max=1e-2, width_min=16, width_max=256, seed=0))]
#[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
pub fn tune<'py>(
    py: Python<'py>,
    robot: &super::robot::PyRobot,
    dataset: &super::dataset::PyDataset,
    config: Option<&super::config::PyTrainConfig>,
    #[pyo3(from_py_with = super::conv::count)] particles: usize,
    #[pyo3(from_py_with = super::conv::count)] iterations: usize,
    #[pyo3(from_py_with = super::conv::count)] epochs: usize,
    lr_min: f64,
    lr_max: f64,
    #[pyo3(from_py_with = super::conv::count)] width_min: usize,
    #[pyo3(from_py_with = super::conv::count)] width_max: usize,
    #[pyo3(from_py_with = super::conv::seed)] seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let base = config.map(|c| c.inner.clone()).unwrap_or_default();
    let cfg = crate::tune::TuneConfig {
        pso: PsoConfig { particles, iterations, seed, ..PsoConfig::default() },
        epochs,
        lr_min,
        lr_max,
        width_min,
        width_max,
    };
    cfg.pso.validate()?;
    let (r, d) = (&robot.inner, &dataset.inner);
    let res = interruptible(py, false, || crate::tune::tune(r, d, &base, &cfg))??;
    let trial = |t: &crate::tune::Trial| -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("lr", t.lr)?;
        d.set_item("width", t.width)?;
        d.set_item("val_error", t.val_error)?;
        Ok(d)
    };
    let out = PyDict::new(py);
    out.set_item("best", trial(&res.best)?)?;
    let trials: Vec<_> = res.trials.iter().map(trial).collect::<PyResult<_>>()?;
    out.set_item("trials", trials)?;
    out.set_item("history", to_array(py, res.history.clone(), &[res.history.len()])?)?;
    Ok(out)
}

fn tune_space(lr_min: f64, lr_max: f64, width_min: usize, width_max: usize) -> TuneConfig {
    TuneConfig { lr_min, lr_max, width_min, width_max, ..TuneConfig::default() }
}

/// The tuner's search box: ((log10 lr_min, log2 width_min), (log10 lr_max, log2 width_max)).
#[pyfunction]
#[pyo3(signature = (lr_min=1e-4, lr_max=1e-2, width_min=16, width_max=256))]
pub fn tune_bounds(
    lr_min: f64,
    lr_max: f64,
    #[pyo3(from_py_with = super::conv::count)] width_min: usize,
    #[pyo3(from_py_with = super::conv::count)] width_max: usize,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let b = tune_space(lr_min, lr_max, width_min, width_max).bounds()?;
    Ok((b.lower().to_vec(), b.upper().to_vec()))
}

/// A tuner particle's position (log10 lr, log2 width) as (lr, width), exactly as `tune` reads it.
#[pyfunction]
#[pyo3(signature = (position, lr_min=1e-4, lr_max=1e-2, width_min=16, width_max=256))]
pub fn tune_decode(
    position: Array,
    lr_min: f64,
    lr_max: f64,
    #[pyo3(from_py_with = super::conv::count)] width_min: usize,
    #[pyo3(from_py_with = super::conv::count)] width_max: usize,
) -> PyResult<(f64, usize)> {
    let p = position.exact("position", &[2])?;
    let space = tune_space(lr_min, lr_max, width_min, width_max);
    space.validate()?;
    Ok(space.decode(&p))
}

/// One tuner trial: `config` with learning rate `lr` and hidden width `width`, trained for
/// `epochs` on `dataset`; returns the mean raw validation error (m) — the fitness `tune`
/// gives that particle. GIL released; `threads`: size of the rayon pool it trains in
/// (None = the global pool; the result does not depend on it).
#[pyfunction]
#[pyo3(signature = (robot, dataset, config, lr, width, epochs, threads=None))]
#[allow(clippy::too_many_arguments)] // the keyword arguments are the Python API
pub fn tune_trial(
    py: Python<'_>,
    robot: &super::robot::PyRobot,
    dataset: &super::dataset::PyDataset,
    config: Option<&super::config::PyTrainConfig>,
    lr: f64,
    #[pyo3(from_py_with = super::conv::count)] width: usize,
    #[pyo3(from_py_with = super::conv::count)] epochs: usize,
    threads: Option<usize>,
) -> PyResult<f64> {
    let base = config.map(|c| c.inner.clone()).unwrap_or_default();
    let (r, d) = (&robot.inner, &dataset.inner);
    if epochs == 0 {
        return Err(PyErr::from(Error::Config { key: "epochs".into(), reason: "must be >= 1".into() }));
    }
    d.check_robot(r)?;
    let run = || crate::tune::score_trial(r, d, &base, epochs, lr, width);
    let t = match threads {
        None => interruptible(py, false, run)?,
        Some(0) => return Err(PyErr::from(Error::invalid("threads", "must be >= 1, got 0"))),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| PyErr::from(Error::invalid("threads", e.to_string())))?;
            interruptible(py, false, || pool.install(run))?
        }
    }?;
    Ok(t.val_error)
}
