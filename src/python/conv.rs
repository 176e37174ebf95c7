//! numpy ↔ core conversions: typed `FromPyObject` arguments (rapier's `conv.rs` pattern).
//! Inputs go through `numpy.require(obj, float64, ("C", "A"))` (C order, aligned), so lists and other dtypes
//! work too; shape errors name the argument and are raised as `ShapeError`.

use crate::kinematics::Frame;
use crate::{Error, Result};
use nalgebra::Vector3;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

fn shape_str(s: &[usize]) -> String {
    match s.len() {
        1 => format!("({},)", s[0]),
        _ => format!("({})", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// Any array-like argument as float64 values and its shape, not yet checked.
pub struct Array {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

impl<'a, 'py> FromPyObject<'a, 'py> for Array {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        // An array's size is checked before anything is copied: a broadcast view takes no
        // memory, its float64 copy (and this crate's) would (the conversion holds both).
        if let Ok(arr) = obj.cast::<numpy::PyUntypedArray>() {
            crate::limits::check_bytes("array", crate::limits::bytes_of(&[arr.len(), 2], 8))?;
        }
        // Fast path: a C-ordered float64 ndarray is read as it is (no dtype probe, no numpy
        // calls: this is most of a single-pose solve's binding cost). A Fortran-ordered one
        // is contiguous too, but its buffer is not in row-major order: it goes the slow way.
        if let Ok(arr) = obj.cast::<PyArrayDyn<f64>>() {
            if arr.is_c_contiguous() {
                if let Ok(ro) = arr.try_readonly() {
                    if let Ok(v) = ro.as_slice() {
                        return Ok(Array { data: v.to_vec(), shape: arr.shape().to_vec() });
                    }
                }
            }
        }
        let np = obj.py().import("numpy")?;
        // numpy casts datetime64/timedelta64 to float64 (seconds, days, ...): not a length or
        // an angle, so refused rather than silently read as one.
        if let Ok(kind) = obj.getattr("dtype").and_then(|d| d.getattr("kind")) {
            if let Ok(k) = kind.extract::<String>() {
                if k == "M" || k == "m" {
                    return Err(
                        Error::invalid("array", "datetime64/timedelta64 values are not numbers").into()
                    );
                }
            }
        }
        // Complex input: only a zero imaginary part may be dropped (issue 14: never silently).
        let real;
        let obj = if np.call_method1("iscomplexobj", (obj,))?.is_truthy()? {
            if np.call_method1("any", (np.call_method1("imag", (obj,))?,))?.is_truthy()? {
                return Err(Error::invalid("array", "complex values with a non-zero imaginary part").into());
            }
            real = np.call_method1("real", (obj,))?;
            real.as_borrowed()
        } else {
            obj
        };
        // `require` with C order and alignment: `ascontiguousarray` returns a misaligned
        // C-ordered buffer (one cut from bytes at an odd offset) as it is, and it cannot be
        // read as f64 values in place.
        let arr = np
            .call_method1("require", (obj, "float64", ("C", "A")))
            .map_err(|e| Error::invalid("array", format!("cannot be converted to a float64 array: {e}")))?
            .cast_into::<PyArrayDyn<f64>>()?;
        let data = arr.readonly().as_slice()?.to_vec();
        Ok(Array { data, shape: arr.shape().to_vec() })
    }
}

/// A row-major batch: `(N, width)`, or one `(width,)` row.
pub struct Batch {
    pub data: Vec<f64>,
    pub n: usize,
    /// The input was a single row (1-D); outputs drop the batch axis.
    pub single: bool,
}

impl Array {
    /// `(N, width)` or `(width,)` of finite values, naming `what`.
    pub fn batch(self, what: &str, width: usize) -> Result<Batch> {
        let (n, single) = match self.shape.as_slice() {
            [w] if *w == width => (1, true),
            [n, w] if *w == width => (*n, false),
            s => return Err(Error::shape(what, format!("(N, {width}) or ({width},)"), shape_str(s))),
        };
        crate::error::ensure_finite(what, &self.data)?;
        Ok(Batch { data: self.data, n, single })
    }
    /// `(n, width)` with n ≥ 1 (finiteness is left to the core); returns (values, n).
    pub fn rows(self, what: &str, width: usize) -> Result<(Vec<f64>, usize)> {
        match self.shape.as_slice() {
            [n, w] if *w == width && *n >= 1 => Ok((self.data, *n)),
            s => Err(Error::shape(what, format!("(n, {width}) with n >= 1"), shape_str(s))),
        }
    }
    /// Exactly `shape`, finite.
    pub fn exact(self, what: &str, shape: &[usize]) -> Result<Vec<f64>> {
        if self.shape != shape {
            return Err(Error::shape(what, shape_str(shape), shape_str(&self.shape)));
        }
        crate::error::ensure_finite(what, &self.data)?;
        Ok(self.data)
    }
    /// Exactly `shape`, any values (NaN allowed).
    pub fn exact_raw(self, what: &str, shape: &[usize]) -> Result<Vec<f64>> {
        if self.shape != shape {
            return Err(Error::shape(what, shape_str(shape), shape_str(&self.shape)));
        }
        Ok(self.data)
    }
    /// A rigid 4×4 frame.
    pub fn frame(self, what: &str) -> Result<Frame> {
        Frame::from_row_major(what, &self.exact(what, &[4, 4])?)
    }
}

/// Targets `x`: `(N, 3)` or one `(3,)` position (m).
pub struct Positions(pub Batch);

impl<'a, 'py> FromPyObject<'a, 'py> for Positions {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        Ok(Positions(obj.extract::<Array>()?.batch("x", 3)?))
    }
}

/// Targets: positions `(N, 3)`, homogeneous poses `(N, 4, 4)` or position + quaternion
/// `(N, 7)` = (x, y, z, qx, qy, qz, qw) (scalar last, as scipy and ROS; normalised); a single
/// target drops the batch axis. Rotations must be orthonormal within 1e-6; errors name the row.
pub enum Targets {
    Positions(Batch),
    Poses { poses: Vec<Frame>, single: bool },
}

impl Targets {
    /// (number of targets, single)
    pub fn len_single(&self) -> (usize, bool) {
        match self {
            Targets::Positions(b) => (b.n, b.single),
            Targets::Poses { poses, single } => (poses.len(), *single),
        }
    }
}

impl<'a, 'py> FromPyObject<'a, 'py> for Targets {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let a = obj.extract::<Array>()?;
        let (n, width, single) = match a.shape.as_slice() {
            [3] | [_, 3] => return Ok(Targets::Positions(a.batch("x", 3)?)),
            [4, 4] => (1, 16, true),
            [n, 4, 4] => (*n, 16, false),
            [7] => (1, 7, true),
            [n, 7] => (*n, 7, false),
            s => {
                return Err(Error::shape(
                    "targets",
                    "(N, 3) positions, (N, 4, 4) poses or (N, 7) position + quaternion",
                    shape_str(s),
                )
                .into())
            }
        };
        crate::limits::check_count("targets", n, crate::limits::MAX_TARGETS)?;
        crate::limits::check_bytes("targets", crate::limits::bytes_of(&[n], std::mem::size_of::<Frame>()))?;
        let poses = a
            .data
            .chunks_exact(width)
            .take(n)
            .enumerate()
            .map(|(i, row)| {
                let read = |what: &str| {
                    if width == 16 {
                        crate::kinematics::pose_from_matrix(what, row)
                    } else {
                        crate::kinematics::pose_from_quaternion(what, row)
                    }
                };
                // The row's name is formatted only for the error (a single-pose solve's
                // binding cost is a few µs).
                read("target row").or_else(|_| read(&format!("target row {i}")))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Targets::Poses { poses, single })
    }
}

/// One point or vector `(3,)`.
pub struct Vec3(pub Vector3<f64>);

impl<'a, 'py> FromPyObject<'a, 'py> for Vec3 {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let v = obj.extract::<Array>()?.exact("vector", &[3])?;
        Ok(Vec3(Vector3::new(v[0], v[1], v[2])))
    }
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

/// A serde value → Python objects (through the json module).
pub fn to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let s = serde_json::to_string(v).map_err(|e| Error::invalid("value", e.to_string()))?;
    py.import("json")?.call_method1("loads", (s,))
}

/// A non-negative integer argument: a negative or too large value is InvalidValueError
/// (PyO3 alone raises OverflowError); the traceback's note names the argument. Wrong types
/// stay TypeError.
fn non_negative<'py, T>(obj: &Bound<'py, PyAny>) -> PyResult<T>
where
    T: for<'a> FromPyObject<'a, 'py, Error = PyErr>,
{
    // Fast path: an int in range (no comparison object); a negative, a too large or a
    // non-integer value falls through to the checks that name what was wrong.
    if let Ok(v) = obj.extract::<T>() {
        return Ok(v);
    }
    if obj.lt(0).unwrap_or(false) {
        return Err(Error::invalid("integer argument", format!("must be >= 0, got {}", obj.repr()?)).into());
    }
    obj.extract::<T>().map_err(|e| {
        if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(obj.py()) {
            let v = obj.repr().map(|r| r.to_string()).unwrap_or_default();
            Error::invalid("integer argument", format!("{v} is too large (at most 2**64 - 1)")).into()
        } else {
            e
        }
    })
}

/// A count argument (`#[pyo3(from_py_with = count)]`): see [`non_negative`].
pub fn count(obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    non_negative(obj)
}

/// A sequence of counts (`#[pyo3(from_py_with = counts)]`, e.g. layer widths): each as
/// [`count`]; a string is a TypeError, not a sequence of characters.
pub fn counts(obj: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(pyo3::exceptions::PyTypeError::new_err("expected a sequence of integers, got a str"));
    }
    obj.try_iter()?.map(|v| count(&v?)).collect()
}

/// A seed argument (`#[pyo3(from_py_with = seed)]`): see [`non_negative`].
pub fn seed(obj: &Bound<'_, PyAny>) -> PyResult<u64> {
    non_negative(obj)
}
