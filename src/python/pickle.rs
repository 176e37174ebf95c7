//! One pickling pattern for every class (tokenizers' serde → state pattern): the state is
//! the core object's JSON; `__reduce__` returns `(cls._from_state, (json,))`, so classes
//! travel to Ray workers unchanged and are re-validated on arrival.

use crate::{Error, Result};
use pyo3::prelude::*;
use pyo3::PyClass;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// A class whose inner core object round-trips through JSON.
pub trait Pickle: Sized {
    /// What the state is called in errors.
    const WHAT: &'static str;
    type State: Serialize + DeserializeOwned;
    fn state(&self) -> Self::State;
    /// Rebuilds (and validates) the object from its state.
    fn restore(state: Self::State) -> Result<Self>;
}

/// `__reduce__`: `(cls._from_state, (json,))`.
pub fn reduce<'py, T: Pickle + PyClass>(slf: &Bound<'py, T>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
    let json =
        serde_json::to_string(&slf.borrow().state()).map_err(|e| Error::invalid(T::WHAT, e.to_string()))?;
    Ok((slf.py().get_type::<T>().getattr("_from_state")?, (json,)))
}

/// `_from_state`: the object of a `__reduce__` state; a bad state is a ConfigError.
pub fn from_state<T: Pickle>(json: &str) -> PyResult<T> {
    let state = serde_json::from_str(json)
        .map_err(|e| Error::Config { key: format!("{} state", T::WHAT), reason: e.to_string() })?;
    Ok(T::restore(state)?)
}
