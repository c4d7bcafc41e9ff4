//! `limbtrack._core.Tracker`: one stream's tracker, one call at a time, the GIL released while
//! the core runs; its settings are read once ([`crate::settings`]) and its state crosses as a
//! dict ([`crate::state`]).

use crate::convert::{float_array, recording, rows, Row};
use crate::errors::{guarded, input_error, panic_error, refusal};
use crate::model::PyModel;
use crate::{settings, state};
use limbtrack_core::layout::csv_order;
use limbtrack_core::measurement::MeasurementModel;
use limbtrack_core::tracker::replay::{Ready, Smoothing};
use limbtrack_core::tracker::{Outputs, Tracker};
use limbtrack_core::Error;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Mutex, MutexGuard, TryLockError};

/// A re-acquisition as Python sees it: the sample, its time, the gap before it, the joints.
type ReacquisitionItem = (usize, f64, f64, Vec<String>);

/// A streaming estimator over a model; `run` processes a batch and continues the state.
#[pyclass(name = "Tracker", module = "limbtrack._core", frozen)]
pub(crate) struct PyTracker {
    /// What changes call by call, one call at a time: a call from a second thread while one
    /// runs (with the GIL released) is told so in a sentence, where a plain pyclass's borrow
    /// would say only "Already borrowed".
    cell: Mutex<TrackerCell>,
    /// What the tracker was made from, for pickling.
    model: Py<PyModel>,
    algorithm: String,
    params: Option<Py<PyDict>>,
}

struct TrackerCell {
    inner: Tracker,
    /// A panic left the core's state undefined; the tracker refuses further work.
    broken: bool,
    /// Smoothed estimates made final before a refused sample, returned by the next call.
    held: Option<Ready>,
}

impl PyTracker {
    fn cell(&self) -> PyResult<MutexGuard<'_, TrackerCell>> {
        match self.cell.try_lock() {
            Ok(cell) => Ok(cell),
            Err(TryLockError::WouldBlock) => Err(PyRuntimeError::new_err(
                "this Tracker is in use by another thread: it carries one stream's state and takes one call at a \
                 time; give each thread a Tracker of its own (copy.deepcopy(tracker), or a new one), or wait for \
                 the other call to return",
            )),
            Err(TryLockError::Poisoned(poisoned)) => {
                let mut cell = poisoned.into_inner();
                cell.broken = true;
                Ok(cell)
            }
        }
    }
}

impl TrackerCell {
    fn usable(&self) -> PyResult<()> {
        if self.broken {
            return Err(PyValueError::new_err(
                "this tracker stopped at an internal error and its state is undefined; make a new one",
            ));
        }
        Ok(())
    }

    /// `run` (given the samples) or `finish` of a smoothing tracker: the estimates made final,
    /// with those held since a refused sample first.
    fn smoothed<'py>(
        &mut self,
        py: Python<'py>,
        samples: Option<(&[f64], &[f64])>,
        covariance: bool,
        rejected: bool,
        bias: bool,
        base: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let wanted = Ready::wanting(covariance, rejected, bias, base);
        let mut ready = match self.held.take() {
            Some(held)
                if (held.cov.is_some(), held.rejected.is_some(), held.bias.is_some(), held.base.is_some())
                    != (covariance, rejected, bias, base) =>
            {
                self.held = Some(held);
                return Err(input_error(
                    "estimates held since a refused sample were made with other outputs (covariance, rejected, bias, base); ask for those again".into(),
                ));
            }
            Some(held) => held,
            None => wanted,
        };
        let inner = &mut self.inner;
        let outcome = py.detach(|| {
            catch_unwind(AssertUnwindSafe(|| match samples {
                Some((t, z)) => inner.run_smoothed(t, z, &mut ready),
                None => inner.finish(&mut ready),
            }))
        });
        if matches!(&outcome, Ok(Err(_))) && ready.rows > 0 {
            self.held = Some(std::mem::take(&mut ready));
        }
        self.settle(py, outcome)?;
        self.estimates(py, ready)
    }

    /// Estimates as the tuple `run` returns.
    fn estimates<'py>(&self, py: Python<'py>, out: Ready) -> PyResult<Bound<'py, PyTuple>> {
        let chain = &self.inner.model().chain;
        let (n3, channels, b3) = (3 * chain.n_joints(), chain.measurement_dim() / 3, 3 * self.inner.n_biases());
        let count = out.rows;
        let mut items = vec![rows(py, out.mean, n3)?.into_any(), rows(py, out.std, n3)?.into_any()];
        if let Some(cov) = out.cov {
            items.push(cov.into_pyarray(py).reshape([count, n3, n3])?.into_any());
        }
        if let Some(flags) = out.rejected {
            items.push(flags.into_pyarray(py).reshape([count, channels])?.into_any());
        }
        if let Some(biases) = out.bias {
            items.push(biases.into_pyarray(py).reshape([count, b3])?.into_any());
        }
        if let Some((mean, std)) = out.base {
            let width = self.inner.base_dim();
            items.push(mean.into_pyarray(py).reshape([count, width])?.into_any());
            items.push(std.into_pyarray(py).reshape([count, width])?.into_any());
        }
        PyTuple::new(py, items)
    }

    /// The result of a core call: a sample the core refused becomes a TrackingError carrying
    /// its index, a panic poisons the tracker.
    fn settle(&mut self, py: Python<'_>, outcome: std::thread::Result<Result<(), Error>>) -> PyResult<()> {
        match outcome {
            Ok(Ok(())) => Ok(()),
            // The samples before the refused one stay processed, so it is the next.
            Ok(Err(e)) => Err(refusal(py, e, self.inner.samples_seen())?),
            Err(payload) => {
                self.broken = true;
                Err(panic_error(payload))
            }
        }
    }
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (model, algorithm = "s2s1s2", params = None))]
    fn new(model: &Bound<'_, PyModel>, algorithm: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let inner_model = model.get().inner.clone();
        let settings = settings::settings(params, inner_model.chain.n_joints())?;
        let inner = guarded(|| Tracker::with_settings(inner_model, algorithm, &settings))?;
        Ok(PyTracker {
            cell: Mutex::new(TrackerCell { inner, broken: false, held: None }),
            model: model.clone().unbind(),
            algorithm: algorithm.to_string(),
            params: params.map(|p| p.copy()).transpose()?.map(Bound::unbind),
        })
    }

    /// Processes t (N,) and z (N, m); returns mean and std, each (N, 3 n_joints), CSV layout,
    /// then with `covariance=True` the full covariances (N, 3 n_joints, 3 n_joints), then with
    /// `rejected=True` the per-channel rejection flags (N, m / 3) as booleans, then with
    /// `bias=True` the estimated gyroscope biases (N, 3 b) of the sensors with a bias state,
    /// then with `base=True` the mean and std of a free base's state, each (N, 9) in the
    /// order of BASE_COLUMNS ((N, 0) on a fixed base).
    /// A smoothing tracker returns the rows of the samples whose estimates are final instead.
    #[pyo3(signature = (t, z, covariance = false, rejected = false, bias = false, base = false))]
    #[allow(clippy::too_many_arguments)]
    fn run<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyAny>,
        z: &Bound<'py, PyAny>,
        covariance: bool,
        rejected: bool,
        bias: bool,
        base: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let mut cell = self.cell()?;
        cell.usable()?;
        let m = cell.inner.model().chain.measurement_dim();
        let n3 = 3 * cell.inner.model().chain.n_joints();
        let (t, z) = recording(t, z, m)?;
        if cell.inner.smoothing() != Smoothing::Off {
            return cell.smoothed(py, Some((&t, &z)), covariance, rejected, bias, base);
        }
        let (b3, base_dim) = (3 * cell.inner.n_biases(), cell.inner.base_dim());
        let count = t.len();
        let mut out = Ready {
            rows: count,
            mean: vec![0.0; count * n3],
            std: vec![0.0; count * n3],
            cov: covariance.then(|| vec![0.0; count * n3 * n3]),
            rejected: rejected.then(|| vec![false; count * m / 3]),
            bias: bias.then(|| vec![0.0; count * b3]),
            base: base.then(|| (vec![0.0; count * base_dim], vec![0.0; count * base_dim])),
        };
        let inner = &mut cell.inner;
        let outcome = py.detach(|| {
            catch_unwind(AssertUnwindSafe(|| {
                let Ready { mean, std, cov, rejected, bias, base, .. } = &mut out;
                let outputs = Outputs {
                    mean,
                    std,
                    cov: cov.as_deref_mut(),
                    rejected: rejected.as_deref_mut(),
                    bias: bias.as_deref_mut(),
                    base: base.as_mut().map(|(mean, std)| (mean.as_mut_slice(), std.as_mut_slice())),
                };
                inner.run(&t, &z, Some(outputs))
            }))
        });
        cell.settle(py, outcome)?;
        cell.estimates(py, out)
    }

    /// The estimates of a smoothing tracker not yet returned by `run`, as `run` returns them:
    /// with a lag, from the readings up to the last sample; with `smooth`, every sample's,
    /// from the whole recording. The next `run` starts a new smoothing from the filter's state.
    #[pyo3(signature = (covariance = false, rejected = false, bias = false, base = false))]
    fn finish<'py>(
        &self,
        py: Python<'py>,
        covariance: bool,
        rejected: bool,
        bias: bool,
        base: bool,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let mut cell = self.cell()?;
        cell.usable()?;
        if cell.inner.smoothing() == Smoothing::Off {
            return Err(input_error(
                "finish ends a smoothing; this tracker does not smooth (params 'smooth' or 'lag')".into(),
            ));
        }
        cell.smoothed(py, None, covariance, rejected, bias, base)
    }

    /// Processes one sample; returns mean and std, each (3 n_joints,), CSV layout.
    fn step<'py>(&self, py: Python<'py>, t: f64, z: &Bound<'py, PyAny>) -> PyResult<(Row<'py>, Row<'py>)> {
        let mut cell = self.cell()?;
        cell.usable()?;
        if cell.inner.smoothing() != Smoothing::Off {
            return Err(input_error(
                "step returns each sample's filtered estimate; a smoothing tracker (params 'smooth' or 'lag') reports through run and finish".into(),
            ));
        }
        let z: PyReadonlyArray1<f64> = float_array(z, "z", "a 1-D array (m,) of readings")?.extract()?;
        let z = z.as_slice()?;
        let mut result = (Vec::new(), Vec::new());
        let outcome = catch_unwind(AssertUnwindSafe(|| cell.inner.step(t, z).map(|r| result = r)));
        cell.settle(py, outcome)?;
        Ok((result.0.into_pyarray(py), result.1.into_pyarray(py)))
    }

    /// Current mean (3 n_joints,), CSV layout; None before the first sample.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray1<f64>>>> {
        let cell = self.cell()?;
        let Some(state) = cell.inner.state() else { return Ok(None) };
        let order = csv_order(cell.inner.model().chain.n_joints());
        Ok(Some(order.iter().map(|&i| state.mean[i]).collect::<Vec<_>>().into_pyarray(py)))
    }

    /// Current covariance (3n, 3n), CSV layout; None before the first sample.
    #[getter]
    fn covariance<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let cell = self.cell()?;
        let Some(state) = cell.inner.state() else { return Ok(None) };
        let order = csv_order(cell.inner.model().chain.n_joints());
        let data = order.iter().flat_map(|&i| order.iter().map(move |&j| state.cov[(i, j)])).collect();
        rows(py, data, order.len()).map(Some)
    }

    #[getter]
    fn time(&self) -> PyResult<Option<f64>> {
        let cell = self.cell()?;
        Ok(cell.inner.time())
    }

    /// Everything the tracker carries from sample to sample, as a dict of plain values and
    /// arrays (it pickles): a tracker made alike that is given it by `set_state` continues
    /// bit for bit as this one would.
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let cell = self.cell()?;
        cell.usable()?;
        let state = guarded(|| cell.inner.export_state())?;
        state::to_dict(py, &state)
    }

    /// Continues from a state of `get_state`, taken from a tracker made with the same model,
    /// algorithm and parameters.
    fn set_state(&self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        let mut cell = self.cell()?;
        cell.usable()?;
        let state = state::from_dict(state)?;
        guarded(|| cell.inner.import_state(&state))
    }

    /// Pickles as what it was made from, and its state.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let params = self.params.as_ref().map(|p| p.clone_ref(py));
        let args = (self.model.clone_ref(py), self.algorithm.clone(), params).into_pyobject(py)?;
        PyTuple::new(py, [py.get_type::<PyTracker>().into_any(), args.into_any(), self.get_state(py)?.into_any()])
    }

    fn __setstate__(&self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        self.set_state(state)
    }

    /// The probability with which the innovation gate passes a consistent reading of a
    /// modality it tests; None without a gate.
    #[getter]
    fn gate_probability(&self) -> PyResult<Option<f64>> {
        let cell = self.cell()?;
        Ok(cell.inner.gate_probability())
    }

    #[getter]
    fn samples_seen(&self) -> PyResult<usize> {
        let cell = self.cell()?;
        Ok(cell.inner.samples_seen())
    }

    /// Whether the base's translation is estimated (the model's `[base] free`, or the
    /// parameter `free_base`): then `run(base=True)` gives it.
    #[getter]
    fn free_base(&self) -> PyResult<bool> {
        let cell = self.cell()?;
        Ok(cell.inner.free_base())
    }

    /// Per joint, the white-jerk density (rad^2/s^5) the tracker drives it with.
    #[getter]
    fn jerk_density(&self) -> PyResult<Vec<f64>> {
        let cell = self.cell()?;
        Ok(cell.inner.jerk_density().to_vec())
    }

    /// Per joint, the white-jerk density (rad^2/s^5) that the last whole recording's smoothed
    /// trajectory makes most likely, given the densities it was tracked with (one M-step of
    /// expectation maximization); None before a whole recording is smoothed, and for a
    /// joint no step carried.
    fn jerk_density_estimate(&self) -> PyResult<Option<Vec<Option<f64>>>> {
        let cell = self.cell()?;
        Ok(cell.inner.jerk_density_estimate())
    }

    /// Re-acquisitions since the last call, as (sample index, t, gap since the previous
    /// sample, names of the joints re-fitted): where a pause in the time stamps or a dropout
    /// had left joints less certain than a fresh fit of the posture, which replaced them.
    fn take_reacquisitions(&self) -> PyResult<Vec<ReacquisitionItem>> {
        let mut cell = self.cell()?;
        let names: Vec<String> = cell.inner.model().chain.joints.iter().map(|j| j.name.clone()).collect();
        Ok(cell
            .inner
            .take_reacquisitions()
            .into_iter()
            .map(|r| (r.index, r.t, r.gap, r.joints.iter().map(|&j| names[j].clone()).collect()))
            .collect())
    }

    /// Readings left out of the updates since the tracker was made, per channel that lost
    /// any: (channel, e.g. "forearm_mag", missing, disturbed, gated).
    fn left_out(&self) -> PyResult<Vec<(String, u64, u64, u64)>> {
        let cell = self.cell()?;
        let chain = &cell.inner.model().chain;
        let channels =
            chain.sensors.iter().flat_map(|s| s.channels.iter().map(move |c| format!("{}_{}", s.name, c.name())));
        Ok(channels
            .zip(cell.inner.left_out())
            .filter(|(_, n)| n.missing + n.disturbed + n.gated > 0)
            .map(|(name, n)| (name, n.missing, n.disturbed, n.gated))
            .collect())
    }
}
