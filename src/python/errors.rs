//! Maps [`crate::Error`] variants to the Python exception tree defined in
//! `ganpso_rs/errors.py` (Python classes, so they can also subclass ValueError / OSError).
//! `impl From<Error> for PyErr` lets every binding end in a plain `?` (polars' pattern).

use crate::Error;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyModule, PyType};

fn class_name(e: &Error) -> &'static str {
    match e {
        Error::Shape { .. } => "ShapeError",
        Error::NonFinite { .. } | Error::InvalidValue { .. } | Error::UnknownPreset { .. } => {
            "InvalidValueError"
        }
        Error::JointLimit { .. } => "JointLimitError",
        Error::File { .. } => "ModelFileError",
        Error::Io { .. } => "GanpsoIOError",
        Error::Config { .. } => "ConfigError",
        Error::Convergence { .. } => "ConvergenceError",
        Error::Callback(_) => "CallbackError",
        Error::Resource { .. } => "ResourceLimitError",
        Error::Cancelled { .. } => "KeyboardInterrupt", // raised as the built-in (below)
    }
}

/// `ganpso_rs.errors`, imported once.
static ERRORS: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        if matches!(e, Error::Cancelled { .. }) {
            return PyKeyboardInterrupt::new_err(e.to_string());
        }
        Python::attach(|py| {
            let msg = e.to_string();
            let cls = ERRORS
                .get_or_try_init(py, || py.import("ganpso_rs.errors").map(Bound::unbind))
                .and_then(|m| Ok(m.bind(py).getattr(class_name(&e))?.cast_into::<PyType>()?));
            match cls {
                Ok(cls) => PyErr::from_type(cls, msg),
                Err(_) => PyRuntimeError::new_err(msg),
            }
        })
    }
}
