//! numpy ↔ core conversions with exact shape checks. Inputs are converted with
//! `numpy.ascontiguousarray(obj, dtype=float64)`, so lists and other dtypes work too.

use super::errors::to_pyerr;
use crate::Error;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// A row-major batch copied out of a numpy array.
pub struct Batch {
    pub data: Vec<f64>,
    pub n: usize,
    /// The input was a single row (1-D); outputs drop the batch axis.
    pub single: bool,
}

/// Any array-like → contiguous float64 numpy array.
pub fn as_f64<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let arr = np.call_method1("ascontiguousarray", (obj, "float64")).map_err(|e| {
        to_pyerr(Error::invalid(what, format!("cannot be converted to a float64 array: {e}")))
    })?;
    arr.cast_into::<PyArrayDyn<f64>>().map_err(PyErr::from)
}

fn shape_str(s: &[usize]) -> String {
    match s.len() {
        1 => format!("({},)", s[0]),
        _ => format!("({})", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// Reads `(N, width)` or `(width,)`; checks shape and finiteness, naming `what`.
pub fn batch(obj: &Bound<'_, PyAny>, what: &str, width: usize) -> PyResult<Batch> {
    let arr = as_f64(obj, what)?;
    let shape = arr.shape().to_vec();
    let (n, single) = match shape.as_slice() {
        [w] if *w == width => (1, true),
        [n, w] if *w == width => (*n, false),
        _ => {
            return Err(to_pyerr(Error::shape(
                what,
                format!("(N, {width}) or ({width},)"),
                shape_str(&shape),
            )));
        }
    };
    let data = arr.readonly().as_slice().map_err(PyErr::from)?.to_vec();
    crate::error::ensure_finite(what, &data).map_err(to_pyerr)?;
    Ok(Batch { data, n, single })
}

/// Reads an exact shape (e.g. (4, 4)); checks finiteness.
pub fn exact(obj: &Bound<'_, PyAny>, what: &str, shape: &[usize]) -> PyResult<Vec<f64>> {
    let arr = as_f64(obj, what)?;
    if arr.shape() != shape {
        return Err(to_pyerr(Error::shape(what, shape_str(shape), shape_str(arr.shape()))));
    }
    let data = arr.readonly().as_slice().map_err(PyErr::from)?.to_vec();
    crate::error::ensure_finite(what, &data).map_err(to_pyerr)?;
    Ok(data)
}

/// Reads a 2-D array with a fixed number of columns and any number of rows ≥ 1.
pub fn rows(obj: &Bound<'_, PyAny>, what: &str, width: usize) -> PyResult<(Vec<f64>, usize)> {
    let arr = as_f64(obj, what)?;
    let shape = arr.shape().to_vec();
    match shape.as_slice() {
        [n, w] if *w == width && *n >= 1 => {}
        _ => {
            return Err(to_pyerr(Error::shape(what, format!("(n, {width}) with n >= 1"), shape_str(&shape))))
        }
    }
    let data = arr.readonly().as_slice().map_err(PyErr::from)?.to_vec();
    Ok((data, shape[0]))
}

/// A flat vector → numpy array of `shape`.
pub fn to_array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = PyArray1::from_vec(py, data);
    Ok(a.reshape(shape.to_vec())?.into_any())
}

/// Output shape for a batch: `[n, rest..]`, or `rest` alone for a single input row.
pub fn out_shape(b: &Batch, rest: &[usize]) -> Vec<usize> {
    let mut s = Vec::with_capacity(rest.len() + 1);
    if !b.single {
        s.push(b.n);
    }
    s.extend_from_slice(rest);
    s
}
