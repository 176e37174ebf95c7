//! Maps [`crate::Error`] variants to the Python exception tree defined in
//! `ganpso_rs/errors.py` (Python classes, so they can also subclass ValueError / OSError).

use crate::Error;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyType;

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
    }
}

/// Converts a core error to the matching Python exception.
pub fn to_pyerr(e: Error) -> PyErr {
    Python::attach(|py| {
        let msg = e.to_string();
        let cls = py
            .import("ganpso_rs.errors")
            .and_then(|m| m.getattr(class_name(&e)))
            .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
        match cls {
            Ok(cls) => PyErr::from_type(cls, msg),
            Err(_) => PyRuntimeError::new_err(msg),
        }
    })
}

/// `?`-friendly conversion for core results.
pub trait IntoPy<T> {
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for crate::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_pyerr)
    }
}
