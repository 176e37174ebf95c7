//! `TrainConfig` and `PsoConfig`: thin wrappers over the core serde structs. Keyword
//! arguments are merged into the defaults through JSON, so unknown keys and wrong types are
//! reported by the core's own validation (as ConfigError naming the key).

use super::errors::{to_pyerr, IntoPy};
use crate::gan::TrainConfig;
use crate::pso::PsoConfig;
use crate::Error;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

fn merge(base: &mut Value, patch: Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                match b.get_mut(&k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, p) => *b = p,
    }
}

/// Python value → JSON (through the json module; config objects become their dicts).
fn to_json(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    let py = obj.py();
    let json = py.import("json")?;
    let default =
        pyo3::types::PyCFunction::new_closure(py, None, None, |args, _kw| -> PyResult<Py<PyAny>> {
            let o = args.get_item(0)?;
            if let Ok(c) = o.extract::<PyRef<'_, PyPsoConfig>>() {
                return c.to_dict(o.py()).map(|d| d.unbind());
            }
            if let Ok(c) = o.extract::<PyRef<'_, PyTrainConfig>>() {
                return c.to_dict(o.py()).map(|d| d.unbind());
            }
            if let Ok(v) = o.call_method0("tolist") {
                return Ok(v.unbind());
            }
            Err(to_pyerr(Error::Config {
                key: "?".into(),
                reason: format!("value {o} is not JSON-serialisable"),
            }))
        })?;
    let kw = PyDict::new(py);
    kw.set_item("default", default)?;
    let s: String = json.call_method("dumps", (obj,), Some(&kw))?.extract()?;
    serde_json::from_str(&s).map_err(|e| to_pyerr(Error::Config { key: "?".into(), reason: e.to_string() }))
}

fn from_json_py<'py>(py: Python<'py>, v: &impl Serialize) -> PyResult<Bound<'py, PyAny>> {
    let s = serde_json::to_string(v).map_err(|e| to_pyerr(Error::invalid("config", e.to_string())))?;
    py.import("json")?.call_method1("loads", (s,))
}

/// A value from JSON; a parse error is a ConfigError naming `what`.
pub(super) fn parse_json<T: DeserializeOwned>(s: &str, what: &str) -> PyResult<T> {
    serde_json::from_str(s).map_err(|e| to_pyerr(Error::Config { key: what.into(), reason: e.to_string() }))
}

fn unknown_key(msg: &str) -> String {
    // serde says: unknown field `x`, expected one of ...
    msg.split('`').nth(1).unwrap_or("?").to_string()
}

/// Builds a config from defaults + keyword overrides.
fn build<T: Serialize + DeserializeOwned>(
    default: &T,
    kwargs: Option<&Bound<'_, PyDict>>,
    rename: &[(&str, &str)],
) -> PyResult<T> {
    let mut base = serde_json::to_value(default).expect("config serialises");
    if let Some(kw) = kwargs {
        let mut patch = to_json(kw.as_any())?;
        if let Value::Object(map) = &mut patch {
            for (from, to) in rename {
                if let Some(v) = map.remove(*from) {
                    let mut nested = Value::Object(Default::default());
                    let mut cur = &mut nested;
                    let parts: Vec<&str> = to.split('.').collect();
                    for (i, p) in parts.iter().enumerate() {
                        let obj = cur.as_object_mut().unwrap();
                        if i + 1 == parts.len() {
                            obj.insert(p.to_string(), v.clone());
                            break;
                        }
                        obj.insert(p.to_string(), Value::Object(Default::default()));
                        cur = obj.get_mut(*p).unwrap();
                    }
                    merge(&mut base, nested);
                }
            }
        }
        merge(&mut base, patch);
    }
    let full: Result<T, _> = serde_json::from_value(base.clone());
    full.map_err(|e| {
        let msg = e.to_string();
        let key = if msg.contains("unknown field") {
            unknown_key(&msg)
        } else {
            // Name the offending key: the first top-level field whose value alone fails.
            let clean = serde_json::to_value(default).expect("config serialises");
            let mut culprit = "?".to_string();
            if let Value::Object(map) = &base {
                for (k, v) in map {
                    let mut trial = clean.clone();
                    if let Value::Object(t) = &mut trial {
                        t.insert(k.clone(), v.clone());
                    }
                    if serde_json::from_value::<T>(trial).is_err() {
                        culprit = k.clone();
                        break;
                    }
                }
            }
            culprit
        };
        to_pyerr(Error::Config { key, reason: msg })
    })
}

/// Training configuration. Defaults: the paper's GAN-PSO (Table 2, Algorithm 1: 3×64,
/// LeakyReLU 0.1, 50 particles, 5 000 epochs) plus this project's mode codes with
/// winner-takes-all and the FK-consistency term; `codes=0, wta_weight=0, fk_weight=0,
/// pull_weight=10, refine_fraction=1` is the published recipe (configs/paper.toml).
/// Keywords: epochs, batch_size, seed, hidden, leaky_slope, lr, lr_d, beta1, noise_dim,
/// codes, wta_weight, d_steps, mode ("gan" | "gan-pso"), adv_weight, fk_weight, pull_weight, d_sees_refined,
/// refine_fraction, refine (dict), pso (PsoConfig or dict; the refinement swarm),
/// val_fraction, val_samples, grad_clip.
#[pyclass(name = "TrainConfig", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyTrainConfig {
    pub inner: TrainConfig,
}

#[pymethods]
impl PyTrainConfig {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: TrainConfig = build(&TrainConfig::default(), kwargs, &[("pso", "refine.pso")])?;
        inner.validate().py()?;
        Ok(PyTrainConfig { inner })
    }
    /// The config as a plain dict (JSON types).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json_py(py, &self.inner)
    }
    /// A copy with some fields changed.
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: TrainConfig = build(&self.inner, kwargs, &[("pso", "refine.pso")])?;
        inner.validate().py()?;
        Ok(PyTrainConfig { inner })
    }
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        if name == "pso" {
            return Ok(Bound::new(py, PyPsoConfig { inner: self.inner.refine.pso.clone() })?.into_any());
        }
        let d = self.to_dict(py)?;
        d.get_item(name).map_err(|_| {
            pyo3::exceptions::PyAttributeError::new_err(format!("TrainConfig has no field {name:?}"))
        })
    }
    fn __repr__(&self) -> String {
        format!("TrainConfig({})", serde_json::to_string(&self.inner).unwrap_or_default())
    }
    /// Rebuilds a config from its JSON (used by pickle).
    #[staticmethod]
    fn _from_json(s: &str) -> PyResult<Self> {
        let inner: TrainConfig = parse_json(s, "TrainConfig JSON")?;
        inner.validate().py()?;
        Ok(PyTrainConfig { inner })
    }
    /// Pickle support (configs travel to Ray workers).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = py.get_type::<Self>().getattr("_from_json")?;
        Ok((f, (serde_json::to_string(&self.inner).unwrap_or_default(),)))
    }
    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}

/// Particle-swarm settings (paper eqs. 35–36 with inertia): particles, iterations, inertia,
/// c_p, c_g, velocity_clamp, tol, patience, target_cost, seed.
#[pyclass(name = "PsoConfig", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyPsoConfig {
    pub inner: PsoConfig,
}

#[pymethods]
impl PyPsoConfig {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: PsoConfig = build(&PsoConfig::default(), kwargs, &[])?;
        inner.validate().py()?;
        Ok(PyPsoConfig { inner })
    }
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json_py(py, &self.inner)
    }
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner: PsoConfig = build(&self.inner, kwargs, &[])?;
        inner.validate().py()?;
        Ok(PyPsoConfig { inner })
    }
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        let d = self.to_dict(py)?;
        d.get_item(name).map_err(|_| {
            pyo3::exceptions::PyAttributeError::new_err(format!("PsoConfig has no field {name:?}"))
        })
    }
    fn __repr__(&self) -> String {
        format!("PsoConfig({})", serde_json::to_string(&self.inner).unwrap_or_default())
    }
    /// Rebuilds a config from its JSON (used by pickle).
    #[staticmethod]
    fn _from_json(s: &str) -> PyResult<Self> {
        let inner: PsoConfig = parse_json(s, "PsoConfig JSON")?;
        inner.validate().py()?;
        Ok(PyPsoConfig { inner })
    }
    /// Pickle support (configs travel to Ray workers).
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let f = py.get_type::<Self>().getattr("_from_json")?;
        Ok((f, (serde_json::to_string(&self.inner).unwrap_or_default(),)))
    }
    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}
