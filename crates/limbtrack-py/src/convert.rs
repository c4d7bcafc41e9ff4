//! Arrays across the boundary: what Python passes in becomes contiguous float64 whatever it
//! was, and what leaves is a numpy array of rows; an options dict's values are read by key,
//! None as absent, a value of the wrong kind refused with the key's name.

use crate::errors::input_error;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) type Row<'py> = Bound<'py, PyArray1<f64>>;

/// `value` as a C-contiguous float64 array (ints and lists converted), or a TypeError naming
/// the parameter.
pub(crate) fn float_array<'py>(value: &Bound<'py, PyAny>, name: &str, shape: &str) -> PyResult<Bound<'py, PyAny>> {
    let py = value.py();
    let described = || {
        let kind = value.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
        let dtype = value.getattr("dtype").map(|d| format!(" of dtype {d}")).unwrap_or_default();
        format!("{kind}{dtype}")
    };
    // Contiguous and aligned: arrays that arrive in a message (a Dask worker's arguments)
    // can start at any byte, and a slice of them could not be read in place.
    let array = py.import("numpy")?.call_method1("require", (value, "float64", ("C", "A"))).map_err(|e| {
        // A signal that arrives during the conversion (Ctrl-C) is the user's, not a bad
        // argument: it goes on as it came.
        if !e.is_instance_of::<pyo3::exceptions::PyException>(py) {
            return e;
        }
        PyTypeError::new_err(format!("parameter '{name}': expected {shape}, got {}: {e}", described()))
    })?;
    let ndim: usize = array.getattr("ndim")?.extract()?;
    let want = if shape.starts_with("a 1-D") { 1 } else { 2 };
    if ndim != want {
        let got: Vec<usize> = array.getattr("shape")?.extract()?;
        return Err(PyTypeError::new_err(format!("parameter '{name}': expected {shape}, got shape {got:?}")));
    }
    Ok(array)
}

/// Times `t` (N,) and readings `z` (N, m) as the core takes them: the times, and the readings
/// row after row.
pub(crate) fn recording(t: &Bound<'_, PyAny>, z: &Bound<'_, PyAny>, m: usize) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let t: PyReadonlyArray1<f64> = float_array(t, "t", "a 1-D array (N,) of times")?.extract()?;
    let z: PyReadonlyArray2<f64> = float_array(z, "z", "a 2-D array (N, m) of readings")?.extract()?;
    let t = t.as_slice().map_err(|_| input_error("t must be a contiguous array".into()))?.to_vec();
    let z_view = z.as_array();
    if z_view.ncols() != m || z_view.nrows() != t.len() {
        return Err(input_error(format!(
            "z: expected shape ({}, {m}), got ({}, {})",
            t.len(),
            z_view.nrows(),
            z_view.ncols()
        )));
    }
    Ok((t, z_view.iter().copied().collect()))
}

pub(crate) fn rows<'py>(py: Python<'py>, data: Vec<f64>, width: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let count = data.len().checked_div(width).unwrap_or(0);
    data.into_pyarray(py).reshape([count, width])
}

pub(crate) fn reject_unknown(options: Option<&Bound<'_, PyDict>>, known: &[&str], what: &str) -> PyResult<()> {
    if let Some(options) = options {
        for key in options.keys() {
            let key: String = key.extract()?;
            if !known.contains(&key.as_str()) {
                return Err(input_error(format!("unknown {what} '{key}'; known: {}", known.join(", "))));
            }
        }
    }
    Ok(())
}

pub(crate) fn get<'py, T: for<'a> FromPyObject<'a, 'py>>(
    options: Option<&Bound<'py, PyDict>>,
    key: &str,
) -> PyResult<Option<T>> {
    let Some(options) = options else { return Ok(None) };
    match options.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| {
            let e: PyErr = e.into();
            input_error(format!("parameter '{key}': {e}"))
        }),
    }
}
