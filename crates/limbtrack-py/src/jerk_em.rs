//! `limbtrack._core.estimate_jerk_density`: the rounds of expectation maximization of the
//! jerk densities over a whole recording, the GIL released but while a round is reported.

use crate::convert::recording;
use crate::errors::{panic_error, refusal};
use crate::model::PyModel;
use crate::settings;
use limbtrack_core::measurement::MeasurementModel;
use limbtrack_core::tracker::{estimate_jerk_density as estimate, Stopped};
use limbtrack_core::Error;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Each joint's white-jerk density (rad^2/s^5) after `rounds` rounds of expectation
/// maximization over the recording t (N,), z (N, m), each round's tracker made as
/// `Tracker(model, algorithm, params)` with `smooth` set. `progress`, when given, is called
/// with the number of rounds done after each; an exception it raises stops the rounds.
#[pyfunction]
#[pyo3(signature = (model, algorithm, params, t, z, rounds, progress = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn estimate_jerk_density(
    py: Python<'_>,
    model: &PyModel,
    algorithm: &str,
    params: Option<&Bound<'_, PyDict>>,
    t: &Bound<'_, PyAny>,
    z: &Bound<'_, PyAny>,
    rounds: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<Vec<f64>> {
    let inner = model.inner.clone();
    let settings = settings::settings(params, inner.chain.n_joints())?;
    let (t, z) = recording(t, z, inner.chain.measurement_dim())?;
    // What the progress callback raised, to raise in its place.
    let mut raised: Option<PyErr> = None;
    let round_done = |done: usize| -> Result<(), Error> {
        Python::attach(|py| {
            // Ctrl-C between rounds is the user's: it stops them.
            let outcome = py.check_signals().and_then(|()| match &progress {
                Some(progress) => progress.call1(py, (done,)).map(drop),
                None => Ok(()),
            });
            outcome.map_err(|e| {
                raised = Some(e);
                Error::Input("the rounds were stopped".into())
            })
        })
    };
    let outcome = py.detach(|| {
        catch_unwind(AssertUnwindSafe(|| estimate(inner, algorithm, &settings, &t, &z, rounds, round_done)))
    });
    match outcome {
        Ok(Ok(densities)) => Ok(densities),
        Ok(Err(Stopped { error, samples_seen })) => match raised {
            Some(e) => Err(e),
            None => Err(refusal(py, error, samples_seen)?),
        },
        Err(payload) => Err(panic_error(payload)),
    }
}
