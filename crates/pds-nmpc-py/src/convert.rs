//! Python arguments to flat Rust buffers and back.
//!
//! Arrays: anything `numpy.asarray(x, dtype=float64)` accepts (float64 arrays of any memory
//! layout are read in place, without that call), except `None`, strings and complex arrays
//! (`TypeError`); numpy's errors (ragged lists) keep their type (`ValueError` / `TypeError`) and
//! get the argument's name in front. Shapes are checked
//! here with messages that say what was expected.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict, PyString};

use crate::core::Points;

/// `x` as a float64 array: itself if it is one, else `numpy.asarray(x, dtype=numpy.float64)`.
/// What is not an array of real numbers is a `TypeError` naming the argument: `None` (which
/// numpy would take for NaN), a string, and complex, string or object arrays whose elements are
/// not numbers.
fn float_array<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let py = obj.py();
    let type_error =
        |what: String| PyTypeError::new_err(format!("{name} must be an array of real numbers, got {what}"));
    let type_name =
        |o: &Bound<'_, PyAny>| o.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string());
    if obj.is_none() {
        return Err(type_error("None".into()));
    }
    if obj.is_instance_of::<PyString>() || obj.is_instance_of::<PyBytes>() {
        return Err(type_error(type_name(obj)));
    }
    let numpy = py.import("numpy")?;
    if obj.is_instance(&numpy.getattr("ndarray")?)? {
        // Complex numbers would lose their imaginary part, strings and dates be parsed.
        let kind: String = obj.getattr("dtype")?.getattr("kind")?.extract()?;
        if !matches!(kind.as_str(), "f" | "i" | "u" | "b" | "O") {
            let dtype = obj.getattr("dtype")?.str()?.to_string();
            return Err(type_error(format!("an array of dtype {dtype}")));
        }
    }
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", numpy.getattr("float64")?)?;
    let converted = numpy.call_method("asarray", (obj,), Some(&kwargs)).map_err(|e| {
        let msg = format!("{name}: {}", e.value(py));
        if e.is_instance_of::<PyTypeError>(py) {
            PyTypeError::new_err(msg)
        } else if e.is_instance_of::<PyValueError>(py) {
            PyValueError::new_err(msg)
        } else {
            e
        }
    })?;
    converted
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|_| PyTypeError::new_err(format!("{name}: could not be converted to a float64 array")))
}

/// The shape and the coordinates (logical row-major order, whatever the strides) of `obj`.
fn read(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let array = float_array(obj, name)?;
    let ro = array
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{name}: cannot read the array: {e}")))?;
    let view = ro.as_array();
    Ok((view.shape().to_vec(), view.iter().copied().collect()))
}

/// A `(count, dim)` array of points.
pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Points> {
    let (shape, data) = read(obj, name)?;
    match shape.as_slice() {
        [count, dim] => Ok(Points { data, count: *count, dim: *dim }),
        [n] => Err(PyValueError::new_err(format!(
            "{name} must be a 2-D array of shape (count, dim), got shape ({n},); \
             for one-dimensional points use x.reshape(-1, 1)"
        ))),
        _ => Err(PyValueError::new_err(format!(
            "{name} must be a 2-D array of shape (count, dim), got shape {}",
            shape_text(&shape)
        ))),
    }
}

/// A 1-D array (weights, a mean).
pub fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let (shape, data) = read(obj, name)?;
    if shape.len() == 1 {
        Ok(data)
    } else {
        Err(PyValueError::new_err(format!("{name} must be a 1-D array, got shape {}", shape_text(&shape))))
    }
}

/// A covariance: `(dim, dim)` or `(dim,)` variances, for a mean of length `dim`.
pub fn covariance(obj: &Bound<'_, PyAny>, dim: usize) -> PyResult<crate::core::Covariance> {
    let (shape, data) = read(obj, "cov")?;
    match shape.as_slice() {
        [r, c] if *r == dim && *c == dim => Ok(crate::core::Covariance::Full(data)),
        [n] if *n == dim => Ok(crate::core::Covariance::Diagonal(data)),
        _ => Err(PyValueError::new_err(format!(
            "cov must have shape ({dim}, {dim}) or ({dim},) for a mean of length {dim}, got shape {}",
            shape_text(&shape)
        ))),
    }
}

/// A count: a Python integer (or anything with `__index__`, e.g. numpy integers), not a bool.
/// Negative and huge values are a `ValueError`; zero is left to the library to reject with its
/// own message.
pub fn count(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    if obj.is_instance_of::<PyBool>() {
        return Err(PyTypeError::new_err(format!("{name} must be an integer, got bool")));
    }
    let index = obj.py().import("operator")?.call_method1("index", (obj,)).map_err(|_| {
        let type_name = obj.get_type().name().map_or_else(|_| "?".to_string(), |n| n.to_string());
        PyTypeError::new_err(format!("{name} must be an integer, got {type_name}"))
    })?;
    let value: i128 =
        index.extract().map_err(|_| PyValueError::new_err(format!("{name} = {index} is out of range")))?;
    if value < 0 {
        return Err(PyValueError::new_err(format!("{name} must be a non-negative integer, got {value}")));
    }
    usize::try_from(value).map_err(|_| PyValueError::new_err(format!("{name} = {value} is out of range")))
}

/// `points` as a `(count, dim)` float64 array.
pub fn to_array2<'py>(py: Python<'py>, points: Points) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Array2::from_shape_vec((points.count, points.dim), points.data)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PyRuntimeError::new_err(format!("internal error: result shape: {e}")))
}

/// A 1-D float64 array.
pub fn to_array1<'py>(py: Python<'py>, values: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, values)
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(ToString::to_string).collect::<Vec<_>>().join(", ")),
    }
}
