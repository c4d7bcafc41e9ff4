//! `limbtrack._core.csv_rows`: CSV lines formatted by the core, without the GIL.

use crate::convert::float_array;
use crate::errors::input_error;
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

/// The CSV lines of `t` (N,) and the 2-D `blocks` (N, k) side by side, one row per sample,
/// doubles as `limbtrack_core::text` writes them; the formatting runs without the GIL.
#[pyfunction]
#[pyo3(signature = (t, *blocks))]
pub(crate) fn csv_rows<'py>(
    py: Python<'py>,
    t: &Bound<'py, PyAny>,
    blocks: &Bound<'py, PyTuple>,
) -> PyResult<Bound<'py, PyBytes>> {
    let t: PyReadonlyArray1<f64> = float_array(t, "t", "a 1-D array (N,) of times")?.extract()?;
    let rows = t.as_array().len();
    let blocks: Vec<PyReadonlyArray2<f64>> = blocks
        .iter()
        .enumerate()
        .map(|(i, b)| float_array(&b, &format!("blocks[{i}]"), "a 2-D array (N, k)")?.extract())
        .collect::<PyResult<_>>()?;
    let mut parts = vec![(t.as_slice()?, 1)];
    for (i, b) in blocks.iter().enumerate() {
        let (n, k) = b.as_array().dim();
        if n != rows {
            return Err(input_error(format!("blocks[{i}]: {n} rows where t has {rows}")));
        }
        parts.push((b.as_slice()?, k));
    }
    let text = py.detach(|| {
        let mut out = Vec::with_capacity(rows * parts.iter().map(|&(_, k)| 20 * k).sum::<usize>());
        limbtrack_core::text::push_rows(&mut out, rows, &parts);
        out
    });
    Ok(PyBytes::new(py, &text))
}
