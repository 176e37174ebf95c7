//! `TrainConfig` and `PsoConfig`: thin wrappers over the core serde structs. Keyword
//! arguments are the struct's own field names, set one by one onto the current values
//! (nested dicts merge into nested structs), so unknown keys and wrong types are reported
//! by serde as a ConfigError naming the key; ranges are checked by the core's `validate`.

use super::pickle::{self, Pickle};
use crate::gan::{Mode, TrainConfig};
use crate::pso::PsoConfig;
use crate::Error;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};

/// Merges `patch` into `base`: objects key by key, anything else replaced.
fn merge(base: &mut Value, patch: Value) {
    match (base, patch) {
        (Value::Object(b), Value::Object(p)) => {
            for (k, v) in p {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, p) => *b = p,
    }
}

/// A keyword value as JSON: config objects become their dicts, numpy values their lists.
fn to_json(key: &str, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    let obj = if let Ok(c) = obj.extract::<PyRef<'_, PyPsoConfig>>() {
        return Ok(serde_json::to_value(&c.inner).expect("config serialises"));
    } else if let Ok(v) = obj.call_method0("tolist") {
        v
    } else {
        obj.clone()
    };
    let s: String = obj
        .py()
        .import("json")?
        .call_method1("dumps", (obj,))
        .map_err(|e| Error::Config {
            key: key.into(),
            reason: format!("value is not JSON-serialisable: {e}"),
        })?
        .extract()?;
    // json.dumps writes NaN / Infinity, which are not JSON: the value must be finite.
    let v: Value = serde_json::from_str(&s)
        .map_err(|_| Error::Config { key: key.into(), reason: format!("must be finite, got {s}") })?;
    match big_integer(&s) {
        Some(n) => {
            Err(Error::Config { key: key.into(), reason: format!("{n} is too large (at most 2**64 - 1)") }
                .into())
        }
        None => Ok(v),
    }
}

/// An integer literal of the JSON text `s` that does not fit in 64 bits (serde_json would read
/// it as a float and report "floating point"), if any; string contents are skipped.
fn big_integer(s: &str) -> Option<&str> {
    let b = s.as_bytes();
    let (mut i, mut in_str) = (0, false);
    while i < b.len() {
        let c = b[i];
        if in_str {
            i += if c == b'\\' { 2 } else { 1 };
            in_str &= c != b'"';
            continue;
        }
        if c == b'"' {
            in_str = true;
        } else if c == b'-' || c.is_ascii_digit() {
            let end = (i..b.len()).find(|&j| !matches!(b[j], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E'));
            let tok = &s[i..end.unwrap_or(b.len())];
            if tok.bytes().all(|c| c == b'-' || c.is_ascii_digit())
                && tok.parse::<i64>().is_err()
                && tok.parse::<u64>().is_err()
            {
                return Some(tok);
            }
            i += tok.len();
            continue;
        }
        i += 1;
    }
    None
}

/// `base` with each keyword set, in order; the first key serde rejects is named.
fn with_kwargs<T: Serialize + DeserializeOwned + Clone>(
    base: &T,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<T> {
    let Some(kw) = kwargs else { return Ok(base.clone()) };
    let mut cur = serde_json::to_value(base).expect("config serialises");
    for (k, v) in kw.iter() {
        let key: String = k.extract()?;
        let mut patch = Map::new();
        patch.insert(key.clone(), to_json(&key, &v)?);
        merge(&mut cur, Value::Object(patch));
        serde_json::from_value::<T>(cur.clone())
            .map_err(|e| Error::Config { key: key.clone(), reason: e.to_string() })?;
    }
    Ok(serde_json::from_value(cur).expect("checked above"))
}

/// Training configuration. Defaults: the paper's GAN-PSO (Table 2, Algorithm 1: 3×64,
/// LeakyReLU 0.1, 50 particles, 5 000 epochs) plus this project's mode codes with
/// winner-takes-all and the FK-consistency term; `TrainConfig.paper()` is the published recipe
/// (configs/paper.toml). Keywords are the fields: epochs, batch_size, seed, hidden,
/// leaky_slope, generator_activation ("leaky_relu" | "tanh": the generator's hidden layers;
/// tanh is Xavier-initialised; the discriminator keeps LeakyReLU), lr, lr_d, beta1,
/// noise_dim, codes, wta_weight, d_steps, mode ("gan" |
/// "gan-pso"), adv_weight, fk_weight, pull_weight, newton_weight (pull towards one
/// Gauss–Newton step on each row's own FK residual), d_sees_refined, refine_fraction, refine
/// (dict; `refine.pso` is the refinement swarm), val_fraction, val_samples, grad_clip, target
/// ("position" | "pose"), rot_weight (pose: orientation part of the FK term), rot_columns
/// (pose: 2 or 3 columns of R in the generator's input), canonical_yaw (the generator sees
/// the target turned about the base z axis into the half-plane y = 0 and predicts joint 1
/// relative to the target's azimuth; needs joint 1 to turn about that axis) / azimuth_input
/// (with it, (cos φ, sin φ) as inputs too: joint-1 limits narrower than a turn),
/// canonical_roll (pose: the hand's rotation turned about the last joint's axis onto a
/// reference fixed by where that axis points, the last joint predicted relative to the
/// target's roll) / roll_input (with it, (cos β, sin β) as inputs too), lr_decay,
/// collision_weight / collision_margin (self-collision term of generated rows),
/// late_collision_epochs / late_collision_weight (the last epochs train that term at the
/// late weight),
/// limit_weight (squared angle of generated rows outside the joint limits),
/// finetune_epochs / finetune_lr / finetune_wta_weight / finetune_newton_weight /
/// finetune_beta1 (the last epochs train on accuracy: no adversarial term, Adam restarted,
/// with β1 = finetune_beta1 if given), anneal_epochs (the last epochs ramp the learning
/// rates down linearly, to 1/(anneal_epochs + 1) of the schedule's in the last),
/// wta_free_epochs (the last fine-tuning epochs without the winner-takes-all pull),
/// expert_epochs (the last epochs train one generator network per code, each begun as a
/// copy of the shared one; needs codes >= 2), order_codes (at the end of training, renumber
/// the codes best first by their median raw position error: `predict(x, 1)` then samples
/// the most accurate code; the weights are permuted, not changed), wrist_input (pose: the
/// shoulder-to-wrist vector, its length and its direction in the hand's frame as seven more
/// generator inputs), lead_hidden (pose: a two-stage generator — a lead network of these
/// widths gives the last joint first, then the main network the others given where that
/// angle puts the last joint's parent link; empty: one stage), ema_decay (the fine-tuning
/// phase averages the generator's weights, `avg = d⁴·avg + (1 − d⁴)·w` every fourth step (a
/// per-step decay d), and a finished run ends on the average; 0 = off) — and `pso` (PsoConfig or
/// dict), short for
/// `refine={"pso": ...}`.
#[pyclass(name = "TrainConfig", module = "ganpso_rs._core", from_py_object)]
#[derive(Clone)]
pub struct PyTrainConfig {
    pub inner: TrainConfig,
}

impl PyTrainConfig {
    fn build(base: &TrainConfig, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let kwargs = match kwargs {
            Some(kw) if kw.contains("pso")? => {
                // `pso` is the one shorthand: it names the nested `refine.pso` field.
                let kw = kw.copy()?;
                let refine = PyDict::new(kw.py());
                let pso = kw.as_any().get_item("pso")?;
                let pso = match pso.extract::<PyRef<'_, PyPsoConfig>>() {
                    Ok(c) => c.to_dict(kw.py())?,
                    Err(_) => pso,
                };
                refine.set_item("pso", pso)?;
                kw.del_item("pso")?;
                kw.set_item("refine", refine)?;
                Some(kw)
            }
            other => other.cloned(),
        };
        let inner: TrainConfig = with_kwargs(base, kwargs.as_ref())?;
        inner.validate()?;
        Ok(PyTrainConfig { inner })
    }
}

impl Pickle for PyTrainConfig {
    const WHAT: &'static str = "TrainConfig";
    type State = TrainConfig;
    fn state(&self) -> TrainConfig {
        self.inner.clone()
    }
    fn restore(inner: TrainConfig) -> crate::Result<Self> {
        inner.validate()?;
        Ok(PyTrainConfig { inner })
    }
}

#[pymethods]
impl PyTrainConfig {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::build(&TrainConfig::default(), kwargs)
    }
    /// The paper's recipe as published (`mode` "gan-pso" or "gan"): noise-only generator, no
    /// FK-consistency term, no mode codes, pull weight 10, every row refined.
    #[staticmethod]
    #[pyo3(signature = (mode="gan-pso"))]
    fn paper(mode: &str) -> PyResult<Self> {
        let mode: Mode = mode.parse()?;
        Ok(PyTrainConfig { inner: TrainConfig::paper(mode) })
    }
    /// The config as a plain dict (JSON types).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        super::conv::to_py(py, &self.inner)
    }
    /// A copy with some fields changed.
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::build(&self.inner, kwargs)
    }
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        if name == "pso" {
            return Ok(Bound::new(py, PyPsoConfig { inner: self.inner.refine.pso.clone() })?.into_any());
        }
        self.to_dict(py)?.get_item(name).map_err(|_| {
            pyo3::exceptions::PyAttributeError::new_err(format!("TrainConfig has no field {name:?}"))
        })
    }
    fn __repr__(&self) -> String {
        format!("TrainConfig({})", serde_json::to_string(&self.inner).unwrap_or_default())
    }
    /// Pickle support (configs travel to Ray workers).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        pickle::reduce(slf)
    }
    #[staticmethod]
    fn _from_state(json: &str) -> PyResult<Self> {
        pickle::from_state(json)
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

impl Pickle for PyPsoConfig {
    const WHAT: &'static str = "PsoConfig";
    type State = PsoConfig;
    fn state(&self) -> PsoConfig {
        self.inner.clone()
    }
    fn restore(inner: PsoConfig) -> crate::Result<Self> {
        inner.validate()?;
        Ok(PyPsoConfig { inner })
    }
}

impl PyPsoConfig {
    /// `base` with keyword overrides, validated.
    pub fn build(base: &PsoConfig, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<PsoConfig> {
        let inner: PsoConfig = with_kwargs(base, kwargs)?;
        inner.validate()?;
        Ok(inner)
    }
}

#[pymethods]
impl PyPsoConfig {
    #[new]
    #[pyo3(signature = (**kwargs))]
    fn new(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(PyPsoConfig { inner: Self::build(&PsoConfig::default(), kwargs)? })
    }
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        super::conv::to_py(py, &self.inner)
    }
    #[pyo3(signature = (**kwargs))]
    fn replace(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(PyPsoConfig { inner: Self::build(&self.inner, kwargs)? })
    }
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        self.to_dict(py)?.get_item(name).map_err(|_| {
            pyo3::exceptions::PyAttributeError::new_err(format!("PsoConfig has no field {name:?}"))
        })
    }
    fn __repr__(&self) -> String {
        format!("PsoConfig({})", serde_json::to_string(&self.inner).unwrap_or_default())
    }
    /// Pickle support (configs travel to Ray workers).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        pickle::reduce(slf)
    }
    #[staticmethod]
    fn _from_state(json: &str) -> PyResult<Self> {
        pickle::from_state(json)
    }
    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }
}
