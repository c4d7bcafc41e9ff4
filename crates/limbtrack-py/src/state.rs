//! A tracker's state as the dict `get_state` gives and `set_state` takes: plain values and
//! arrays that pickle. Its keys are a saved file's format: states saved by older versions,
//! without the keys added since, still load.

use crate::convert::{float_array, rows};
use crate::errors::input_error;
use limbtrack_core::estimators::heading::{FieldCandidate, FieldReference};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::tracker::{FilterState, TrackerState};
use nalgebra::{DMatrix, DVector};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A magnetometer's field candidate in a state dict: the field, the readings, the seconds.
type CandidateItem = ([f64; 3], u64, f64);

pub(crate) fn to_dict<'py>(py: Python<'py>, state: &TrackerState) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("samples_seen", state.samples_seen)?;
    // A filter whose first sample failed has no clock yet: the dict leaves it out, and the
    // tracker it is loaded into fits its start afresh.
    match state.filter.as_ref().and_then(|f| Some((&f.moment, f.time?, f.start_time?))) {
        None => out.set_item("filter", py.None())?,
        Some((moment, time, start_time)) => {
            let filter = PyDict::new(py);
            filter.set_item("mean", moment.mean.as_slice().to_vec().into_pyarray(py))?;
            let dim = moment.mean.len();
            // Row-major, as numpy reads it; nalgebra keeps columns.
            let cov = (0..dim).flat_map(|r| (0..dim).map(move |c| moment.cov[(r, c)])).collect();
            filter.set_item("covariance", rows(py, cov, dim)?)?;
            filter.set_item("time", time)?;
            filter.set_item("start_time", start_time)?;
            out.set_item("filter", filter)?;
        }
    }
    out.set_item("fruitless", state.fruitless.clone())?;
    let fields = state.field_references.as_deref();
    out.set_item("field_references", fields.map(|all| all.iter().map(|f| f.field).collect::<Vec<_>>()))?;
    out.set_item("field_reference_variances", fields.map(|all| all.iter().map(|f| f.variance).collect::<Vec<_>>()))?;
    let candidates =
        fields.map(|all| all.iter().map(|f| f.candidate.map(|c| (c.field, c.count, c.duration))).collect::<Vec<_>>());
    out.set_item("field_candidates", candidates)?;
    Ok(out)
}

pub(crate) fn from_dict(state: &Bound<'_, PyDict>) -> PyResult<TrackerState> {
    fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        d.get_item(key)?.ok_or_else(|| input_error(format!("tracker state: no '{key}'; give a dict from get_state")))
    }
    let samples_seen: usize = item(state, "samples_seen")?.extract()?;
    let filter = item(state, "filter")?;
    let filter = if filter.is_none() {
        None
    } else {
        let filter = filter
            .cast_into::<PyDict>()
            .map_err(|_| input_error("tracker state: 'filter' must be a dict or None".into()))?;
        let mean: PyReadonlyArray1<f64> = float_array(&item(&filter, "mean")?, "mean", "a 1-D array")?.extract()?;
        let cov: PyReadonlyArray2<f64> =
            float_array(&item(&filter, "covariance")?, "covariance", "a 2-D array")?.extract()?;
        let cov = cov.as_array();
        Some(FilterState {
            moment: Moment::new(
                DVector::from_column_slice(mean.as_slice()?),
                DMatrix::from_fn(cov.nrows(), cov.ncols(), |r, c| cov[(r, c)]),
            ),
            time: Some(item(&filter, "time")?.extract()?),
            start_time: Some(item(&filter, "start_time")?.extract()?),
        })
    };
    let fruitless: Option<(Vec<usize>, Vec<bool>)> = item(state, "fruitless")?.extract()?;
    // Absent from states of trackers that read magnetometers as vectors, older ones too.
    let field_references: Option<Vec<Option<[f64; 3]>>> = match state.get_item("field_references")? {
        Some(v) => v.extract()?,
        None => None,
    };
    // Absent from states saved before the references' variances were kept.
    let field_reference_variances: Option<Vec<Option<f64>>> = match state.get_item("field_reference_variances")? {
        Some(v) => v.extract()?,
        None => None,
    };
    // Absent from states saved before the field candidates were kept.
    let field_candidates: Option<Vec<Option<CandidateItem>>> = match state.get_item("field_candidates")? {
        Some(v) => v.extract()?,
        None => None,
    };
    let field_references = match field_references {
        None => None,
        Some(references) => {
            let count = references.len();
            let variances = field_reference_variances.as_ref().map_or(count, Vec::len);
            let candidates = field_candidates.as_ref().map_or(count, Vec::len);
            if variances != count || candidates != count {
                return Err(input_error(format!(
                    "tracker state: {count} field references, with {variances} variances and {candidates} candidates"
                )));
            }
            // A list left out of a state saved before it was kept: no variance (the tracker
            // counts the reference as measured by one reading) and no candidate.
            let variances = field_reference_variances.unwrap_or_else(|| vec![None; count]);
            let candidates = field_candidates.unwrap_or_else(|| vec![None; count]);
            let fields = references.into_iter().zip(variances).zip(candidates).map(|((field, variance), candidate)| {
                let candidate = candidate.map(|(field, count, duration)| FieldCandidate { field, count, duration });
                FieldReference { field, variance, candidate }
            });
            Some(fields.collect())
        }
    };
    Ok(TrackerState { samples_seen, filter, fruitless, field_references })
}
