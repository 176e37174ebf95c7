//! `pso_minimize` (mirrors `pso/`): a Python callable scoring the whole swarm, or a
//! built-in objective by name that runs without Python.

use super::config::PyPsoConfig;
use super::conv::{as_f64, to_array};
use super::errors::{to_pyerr, IntoPy};
use crate::pso::{minimize, BatchFn, Bounds, Builtin, PsoConfig};
use crate::Error;
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

fn bounds_of(obj: &Bound<'_, PyAny>) -> PyResult<Bounds> {
    // A tuple is (lower, upper); anything else is an array (d, 2) of [lower, upper] rows.
    if let Ok(t) = obj.cast::<pyo3::types::PyTuple>() {
        if t.len() != 2 {
            return Err(to_pyerr(Error::shape(
                "bounds",
                "a (lower, upper) tuple",
                format!("a tuple of {}", t.len()),
            )));
        }
        let lo =
            as_f64(&t.get_item(0)?, "bounds lower")?.readonly().as_slice().map_err(PyErr::from)?.to_vec();
        let hi =
            as_f64(&t.get_item(1)?, "bounds upper")?.readonly().as_slice().map_err(PyErr::from)?.to_vec();
        return Bounds::new(lo, hi).py();
    }
    let arr = as_f64(obj, "bounds")?;
    let shape = arr.shape().to_vec();
    if shape.len() != 2 || shape[1] != 2 {
        return Err(to_pyerr(Error::shape(
            "bounds",
            "(d, 2) [lower, upper] rows or a (lower, upper) tuple",
            format!("{shape:?}"),
        )));
    }
    let v = arr.readonly().as_slice().map_err(PyErr::from)?.to_vec();
    let (lo, hi): (Vec<f64>, Vec<f64>) = v.chunks_exact(2).map(|c| (c[0], c[1])).unzip();
    Bounds::new(lo, hi).py()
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
    init: Option<&Bound<'py, PyAny>>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let bounds = bounds_of(bounds)?;
    let d = bounds.dim();
    let base = config.map(|c| c.inner.clone()).unwrap_or_default();
    let cfg: PsoConfig = match kwargs {
        Some(kw) if !kw.is_empty() => {
            let c = Bound::new(py, PyPsoConfig { inner: base })?;
            c.call_method("replace", (), Some(kw))?.extract::<PyPsoConfig>()?.inner
        }
        _ => base,
    };
    let init: Option<Vec<f64>> = match init {
        Some(i) if !i.is_none() => {
            let a = as_f64(i, "init")?;
            let v = a.readonly().as_slice().map_err(PyErr::from)?.to_vec();
            if v.len() % d != 0 {
                return Err(to_pyerr(Error::shape("init", format!("(k, {d})"), format!("{:?}", a.shape()))));
            }
            Some(v)
        }
        _ => None,
    };
    let res = if let Ok(name) = f.extract::<String>() {
        let obj = Builtin::from_name(&name).py()?;
        py.detach(|| minimize(&obj, &bounds, &cfg, init.as_deref())).py()?
    } else {
        if !f.is_callable() {
            return Err(to_pyerr(Error::invalid(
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
                    let r = as_f64(r.bind(py), "objective result")?;
                    if r.shape() != [p] {
                        return Err(to_pyerr(Error::shape(
                            "objective result",
                            format!("({p},)"),
                            format!("{:?}", r.shape()),
                        )));
                    }
                    Ok(r.readonly().as_slice().map_err(PyErr::from)?.to_vec())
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
        let r = py.detach(|| minimize(&obj, &bounds, &cfg, init.as_deref()));
        if let Some(e) = raised.lock().unwrap().take() {
            return Err(e);
        }
        r.py()?
    };
    let out = PyDict::new(py);
    out.set_item("x", to_array(py, res.best_x.clone(), &[d])?)?;
    out.set_item("cost", res.best_cost)?;
    out.set_item("history", to_array(py, res.history.clone(), &[res.history.len()])?)?;
    out.set_item("iterations", res.iterations)?;
    out.set_item("evaluations", res.evaluations)?;
    out.set_item("converged", res.converged)?;
    Ok(out)
}

/// The paper's Algorithm 2: tunes the learning rate and hidden width of `config` by a swarm
/// whose particles are short trainings (run in parallel, GIL released). Returns a dict:
/// best {lr, width, val_error (m)}, trials (list of those), history (best per iteration).
#[pyfunction]
#[pyo3(signature = (robot, dataset, config=None, particles=8, iterations=4, epochs=20, lr_min=1e-4, lr_max=1e-2, width_min=16, width_max=256, seed=0))]
pub fn tune<'py>(
    py: Python<'py>,
    robot: &super::robot::PyRobot,
    dataset: &super::dataset::PyDataset,
    config: Option<&super::config::PyTrainConfig>,
    particles: usize,
    iterations: usize,
    epochs: usize,
    lr_min: f64,
    lr_max: f64,
    width_min: usize,
    width_max: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let base = config.map(|c| c.inner.clone()).unwrap_or_default();
    let cfg = crate::pso::TuneConfig {
        pso: PsoConfig { particles, iterations, seed, ..PsoConfig::default() },
        epochs,
        lr_min,
        lr_max,
        width_min,
        width_max,
    };
    cfg.pso.validate().py()?;
    let (r, d) = (&robot.inner, &dataset.inner);
    let res = py.detach(|| crate::pso::tune(r, d, &base, &cfg)).py()?;
    let trial = |t: &crate::pso::Trial| -> PyResult<Bound<'py, PyDict>> {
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
