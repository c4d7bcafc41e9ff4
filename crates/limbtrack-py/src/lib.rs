//! Thin Python bindings of limbtrack-core: convert arrays, map errors, nothing else.

use limbtrack_core::estimators::gating::Gating;
use limbtrack_core::estimators::heading::{FieldCandidate, DEFAULT_FIELD_TIME_CONSTANT};
use limbtrack_core::estimators::process::DEFAULT_BASE;
use limbtrack_core::estimators::{Algorithm, Reapply, DEFAULT_GATE_WARMUP, DEFAULT_GYR_BIAS_WALK};
use limbtrack_core::kinematics::{Channel, JointState};
use limbtrack_core::layout::csv_order;
use limbtrack_core::measurement::MeasurementModel;
use limbtrack_core::model::{base_state_columns, BUILTIN_MODELS};
use limbtrack_core::simulate::{
    simulate as simulate_core, BaseMotion, GyroBias, MagDistortion, MagDisturbance, MountWobble, Scenario,
    SimulationParams,
};
use limbtrack_core::tracker::replay::{segment_within, Ready, Smoothing, DEFAULT_SMOOTH_MEMORY};
use limbtrack_core::tracker::{
    FilterState, Init, InitStd, Magnetometer, Outputs, Tracker, TrackerState, BASE_DIM, DEFAULT_BIAS_STD,
    DEFAULT_INIT_WINDOW, MAX_START_SAMPLES,
};
use limbtrack_core::{imu, Error, FilterParams, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};

type Row<'py> = Bound<'py, PyArray1<f64>>;

/// A magnetometer's field candidate in a state dict: the field, the readings, the seconds.
type CandidateItem = ([f64; 3], u64, f64);

pyo3::create_exception!(
    _core,
    TrackingError,
    PyValueError,
    "A sample the tracker could not process; `sample` is its 0-based index since the tracker's first."
);

fn value_error(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

thread_local! {
    /// Where the last panic on this thread happened, for the error that replaces it.
    static PANIC_LOCATION: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Runs a core call, turning a panic into the library's error: a panic is a bug, but a
/// Python caller (and the command line, which reports ValueError in one line) must get an
/// exception it handles, not a PanicException that no `except Exception` catches.
fn guarded<T>(call: impl FnOnce() -> Result<T, Error>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(call)) {
        Ok(result) => result.map_err(value_error),
        Err(payload) => Err(panic_error(payload)),
    }
}

fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    let location = PANIC_LOCATION.with(|l| l.borrow_mut().take()).map(|l| format!(" at {l}")).unwrap_or_default();
    PyValueError::new_err(format!(
        "internal error in limbtrack's core{location}: {message}; this is a bug: please report it with the \
         model and the recording that caused it"
    ))
}

/// Keeps the panic's location for [`panic_error`] instead of printing it: the error carries
/// it. RUST_BACKTRACE set keeps Rust's own report as well.
fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let location = info.location().map(|l| format!("{}:{}", l.file(), l.line()));
        PANIC_LOCATION.with(|l| *l.borrow_mut() = location);
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            default(info);
        }
    }));
}

/// `value` as a C-contiguous float64 array (ints and lists converted), or a TypeError naming
/// the parameter.
fn float_array<'py>(value: &Bound<'py, PyAny>, name: &str, shape: &str) -> PyResult<Bound<'py, PyAny>> {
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

fn input_error(message: String) -> PyErr {
    PyValueError::new_err(message)
}

/// A kinematic chain with its sensors, gravity, field and default noise.
#[pyclass(name = "Model", module = "limbtrack._core", frozen)]
struct PyModel {
    inner: Arc<Model>,
}

impl PyModel {
    fn sensor(&self, name: &str) -> PyResult<usize> {
        self.inner.chain.sensor_index(name).ok_or_else(|| {
            input_error(format!(
                "model '{}' has no sensor '{name}' (sensors: {})",
                self.inner.name(),
                self.sensor_names().join(", ")
            ))
        })
    }

    fn sensor_names(&self) -> Vec<String> {
        self.inner.chain.sensors.iter().map(|s| s.name.clone()).collect()
    }
}

#[pymethods]
impl PyModel {
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(PyModel { inner: Arc::new(guarded(|| Model::builtin(name))?) })
    }

    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        BUILTIN_MODELS.to_vec()
    }

    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Ok(PyModel { inner: Arc::new(guarded(|| Model::from_toml(text))?) })
    }

    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// Pickles as its TOML text, which is the whole model: batch workers and saved trackers
    /// get it back exactly.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        Ok((py.get_type::<PyModel>().getattr("from_toml")?, (self.inner.to_toml(),)))
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    #[getter]
    fn n_joints(&self) -> usize {
        self.inner.chain.n_joints()
    }

    /// Whether the model's base translates (`[base] free = true`).
    #[getter]
    fn free_base(&self) -> bool {
        self.inner.base.is_some()
    }

    /// Names of the joints whose rates turn no sensor (Chain::unobserved_joints).
    #[getter]
    fn unobserved_joints(&self) -> Vec<String> {
        self.inner.chain.unobserved_joints().into_iter().map(|j| self.inner.chain.joints[j].name.clone()).collect()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.chain.joints.iter().map(|j| j.name.clone()).collect()
    }

    #[getter]
    fn joint_labels(&self) -> Vec<String> {
        self.inner.chain.joints.iter().map(|j| j.label.clone()).collect()
    }

    #[getter]
    fn opensim_coordinates(&self) -> Vec<String> {
        self.inner.opensim_coordinates()
    }

    #[getter(sensor_names)]
    fn py_sensor_names(&self) -> Vec<String> {
        self.sensor_names()
    }

    fn channels(&self, sensor: &str) -> PyResult<Vec<&'static str>> {
        let s = self.sensor(sensor)?;
        Ok(self.inner.chain.sensors[s].channels.iter().map(|c| c.name()).collect())
    }

    fn measurement_columns(&self) -> Vec<String> {
        self.inner.measurement_columns()
    }

    fn state_columns(&self) -> Vec<String> {
        self.inner.state_columns()
    }

    fn depends_on(&self, sensor: &str) -> PyResult<Vec<usize>> {
        let s = self.sensor(sensor)?;
        Ok(self.inner.chain.depends_on(s).to_vec())
    }

    /// Noise-free readings for joint states given as (N, n_joints) arrays of q, dq, ddq.
    fn measure<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        ddq: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let chain = &self.inner.chain;
        let n = chain.n_joints();
        let shape = "a 2-D array (N, n_joints)";
        let q: PyReadonlyArray2<f64> = float_array(q, "q", shape)?.extract()?;
        let dq: PyReadonlyArray2<f64> = float_array(dq, "dq", shape)?.extract()?;
        let ddq: PyReadonlyArray2<f64> = float_array(ddq, "ddq", shape)?.extract()?;
        let (q, dq, ddq) = (q.as_array(), dq.as_array(), ddq.as_array());
        for (name, a) in [("q", &q), ("dq", &dq), ("ddq", &ddq)] {
            if a.ncols() != n || a.nrows() != q.nrows() {
                return Err(input_error(format!("{name}: expected shape ({}, {n}), got {:?}", q.nrows(), a.shape())));
            }
        }
        let m = chain.measurement_dim();
        let mut out = vec![0.0; q.nrows() * m];
        guarded(|| {
            for k in 0..q.nrows() {
                for s in 0..chain.n_sensors() {
                    let joints = chain.depends_on(s);
                    let offset = chain.measurement_offset(s);
                    imu::sensor_reading(
                        chain,
                        s,
                        |i| JointState { q: q[(k, joints[i])], dq: dq[(k, joints[i])], ddq: ddq[(k, joints[i])] },
                        &mut out[k * m + offset..k * m + offset + chain.sensor_dim(s)],
                    );
                }
            }
            Ok(())
        })?;
        rows(py, out, m)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(name={:?}, joints={:?}, sensors={:?})",
            self.inner.name(),
            self.joint_names(),
            self.sensor_names()
        )
    }
}

fn rows<'py>(py: Python<'py>, data: Vec<f64>, width: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let count = data.len().checked_div(width).unwrap_or(0);
    data.into_pyarray(py).reshape([count, width])
}

fn reject_unknown(options: Option<&Bound<'_, PyDict>>, known: &[&str], what: &str) -> PyResult<()> {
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

fn get<'py, T: for<'a> FromPyObject<'a, 'py>>(options: Option<&Bound<'py, PyDict>>, key: &str) -> PyResult<Option<T>> {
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

const TRACKER_PARAMS: [&str; 30] = [
    "x0",
    "smooth",
    "lag",
    "smooth_memory",
    "free_base",
    "base_excursion",
    "base_acceleration",
    "magnetometer",
    "field_time_constant",
    "latency",
    "gate_modalities",
    "gyr_bias_walk",
    "gyr_bias_std",
    "gate",
    "gate_warmup",
    "missing",
    "process_noise",
    "gyr_noise",
    "acc_noise",
    "mag_noise",
    "sensor_noise",
    "alpha",
    "beta",
    "kappa",
    "linearization_error",
    "schedule",
    "reapply",
    "init",
    "init_window",
    "init_std",
];

fn tracker_params(model: &Model, params: Option<&Bound<'_, PyDict>>) -> PyResult<FilterParams> {
    let mut filter = FilterParams::from_model(model);
    let n = model.chain.n_joints();
    if let Some(v) = params.and_then(|p| p.get_item("process_noise").ok().flatten()).filter(|v| !v.is_none()) {
        filter.jerk_psd = match v.extract::<f64>() {
            Ok(x) => vec![x; n],
            Err(_) => v.extract::<Vec<f64>>().map_err(|_| {
                input_error(format!("parameter 'process_noise': expected a number or a list of {n} numbers"))
            })?,
        };
    }
    let channel_override =
        [get::<f64>(params, "gyr_noise")?, get::<f64>(params, "acc_noise")?, get::<f64>(params, "mag_noise")?];
    let per_sensor: Option<Bound<'_, PyDict>> = get(params, "sensor_noise")?;
    for (s, sensor) in model.chain.sensors.iter().enumerate() {
        let own: Option<Bound<'_, PyDict>> = match &per_sensor {
            Some(d) => d.get_item(&sensor.name)?.map(|v| v.cast_into::<PyDict>()).transpose().map_err(|_| {
                input_error(format!("parameter 'sensor_noise': entry '{}' must be a dict", sensor.name))
            })?,
            None => None,
        };
        for (c, channel) in sensor.channels.iter().enumerate() {
            let k = Channel::ALL.iter().position(|a| a == channel).unwrap_or(0);
            let value = match get::<f64>(own.as_ref(), channel.name())? {
                Some(v) => Some(v),
                None => channel_override[k],
            };
            if let Some(v) = value {
                for axis in 0..3 {
                    filter.measurement_std[s][3 * c + axis] = v;
                }
            }
        }
    }
    if let Some(d) = &per_sensor {
        for key in d.keys() {
            let key: String = key.extract()?;
            if model.chain.sensor_index(&key).is_none() {
                return Err(input_error(format!("parameter 'sensor_noise': the model has no sensor '{key}'")));
            }
        }
    }
    if let Some(v) = get(params, "alpha")? {
        filter.ut.alpha = v;
    }
    if let Some(v) = get(params, "beta")? {
        filter.ut.beta = v;
    }
    if let Some(v) = get(params, "kappa")? {
        filter.ut.kappa = v;
    }
    if let Some(v) = get(params, "linearization_error")? {
        filter.linearization_error = v;
    }
    // Bias states are on unless the walk is 0, which gives the seed paper's model.
    let walk = get::<f64>(params, "gyr_bias_walk")?.unwrap_or(DEFAULT_GYR_BIAS_WALK);
    if !(walk.is_finite() && walk >= 0.0) {
        return Err(input_error(format!(
            "parameter 'gyr_bias_walk': expected a random walk >= 0 rad/s/sqrt(s) (0: no bias states), got {walk}"
        )));
    }
    filter.set_gyr_bias_walk(model, walk);
    // The model file says whether its base is free; a setting may free a fixed one or fix a
    // free one, and size the motion.
    let free = get::<bool>(params, "free_base")?.unwrap_or(model.base.is_some());
    filter.base = free.then(|| model.base.unwrap_or(DEFAULT_BASE));
    let (excursion, acceleration) = (get::<f64>(params, "base_excursion")?, get::<f64>(params, "base_acceleration")?);
    if let Some(base) = &mut filter.base {
        base.excursion = excursion.unwrap_or(base.excursion);
        base.acceleration = acceleration.unwrap_or(base.acceleration);
        base.validate().map_err(|e| input_error(format!("parameters 'base_excursion', 'base_acceleration': {e}")))?;
    } else if excursion.is_some() || acceleration.is_some() {
        return Err(input_error(
            "parameters 'base_excursion' and 'base_acceleration' size a free base's motion; the model's base is fixed (set free_base=True)".into(),
        ));
    }
    if let Some(probability) = get::<f64>(params, "gate")? {
        let warmup = get::<f64>(params, "gate_warmup")?.unwrap_or(DEFAULT_GATE_WARMUP);
        let mut gating = Gating::with_probability(probability, warmup).map_err(value_error)?;
        if let Some(names) = get::<Vec<String>>(params, "gate_modalities")? {
            gating.modalities = [false; 3];
            for name in names {
                let c = Channel::parse(&name).ok_or_else(|| {
                    input_error(format!("parameter 'gate_modalities': '{name}' is not gyr, acc or mag"))
                })?;
                gating.modalities[Channel::ALL.iter().position(|a| *a == c).unwrap_or(0)] = true;
            }
        }
        filter.gating = Some(gating);
    }
    Ok(filter)
}

/// The smoothing that the parameters `smooth`, `lag` and `smooth_memory` ask for, for a state
/// of dimension `dim`.
fn smoothing(params: Option<&Bound<'_, PyDict>>, dim: usize) -> PyResult<Smoothing> {
    let smooth = get::<bool>(params, "smooth")?.unwrap_or(false);
    let lag = get::<f64>(params, "lag")?;
    let memory = get::<f64>(params, "smooth_memory")?;
    if let Some(lag) = lag.filter(|l| !(l.is_finite() && *l >= 0.0)) {
        return Err(input_error(format!("parameter 'lag': expected a time >= 0 s (0: no smoothing), got {lag}")));
    }
    if let Some(megabytes) = memory.filter(|m| !(m.is_finite() && *m > 0.0)) {
        return Err(input_error(format!("parameter 'smooth_memory': expected a size > 0 MB, got {megabytes}")));
    }
    let lag = lag.filter(|l| *l > 0.0);
    let bytes = memory.map_or(DEFAULT_SMOOTH_MEMORY, |megabytes| megabytes * 1e6);
    match (smooth, lag) {
        (true, Some(lag)) => Err(input_error(format!(
            "parameters 'smooth' and 'lag': smooth=True uses the whole recording for every estimate, a lag of {lag} s \
             the readings that far after it; give one of them"
        ))),
        (false, None) if memory.is_some() => Err(input_error(
            "parameter 'smooth_memory' sizes what smooth=True or a lag keeps of the recording; set one with it".into(),
        )),
        (true, None) => Ok(Smoothing::Whole { segment: segment_within(bytes, dim) }),
        (false, Some(lag)) => Ok(Smoothing::Lag { lag, memory: bytes }),
        (false, None) => Ok(Smoothing::Off),
    }
}

/// A streaming estimator over a model; `run` processes a batch and continues the state.
#[pyclass(name = "Tracker", module = "limbtrack._core", frozen)]
struct PyTracker {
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
            Ok(Err(
                e @ (Error::NotFinite { .. }
                | Error::NonIncreasingTime { .. }
                | Error::TimeGap { .. }
                | Error::NotPositiveDefinite { .. }),
            )) => {
                let err = TrackingError::new_err(e.to_string());
                // The samples before the refused one stay processed, so it is the next.
                err.value(py).setattr("sample", self.inner.samples_seen())?;
                Err(err)
            }
            Ok(Err(e)) => Err(value_error(e)),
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
        reject_unknown(params, &TRACKER_PARAMS, "parameter")?;
        let inner_model = model.get().inner.clone();
        let filter = tracker_params(&inner_model, params)?;
        let schedule: Option<Vec<String>> = get(params, "schedule")?;
        let reapply = match get::<String>(params, "reapply")?.as_deref() {
            None => None,
            Some("add") => Some(Reapply::Add),
            Some("replace") => Some(Reapply::Replace),
            Some(other) => {
                return Err(input_error(format!("parameter 'reapply': '{other}' is not 'add' or 'replace'")))
            }
        };
        let algorithm_name = algorithm.to_string();
        let algorithm = guarded(|| Algorithm::named(algorithm, &inner_model.chain, schedule.as_deref(), reapply))?;
        let n = inner_model.chain.n_joints();
        let window = get::<f64>(params, "init_window")?.unwrap_or(DEFAULT_INIT_WINDOW);
        let init = match get::<String>(params, "init")?.as_deref() {
            None | Some("samples") => Init::FromSamples { window },
            Some("zero") => Init::Zero,
            Some("state") => {
                let x0: Vec<f64> = get(params, "x0")?
                    .ok_or_else(|| input_error("parameter 'init' is 'state' but no 'x0' is given".to_string()))?;
                if x0.len() != 3 * n {
                    return Err(input_error(format!("parameter 'x0': expected {} values, got {}", 3 * n, x0.len())));
                }
                let mut blocks = DVector::zeros(3 * n);
                for (k, i) in csv_order(n).into_iter().enumerate() {
                    blocks[i] = x0[k];
                }
                Init::State(blocks)
            }
            Some(other) => {
                return Err(input_error(format!("parameter 'init': '{other}' is not 'samples', 'zero' or 'state'")))
            }
        };
        let mut init_std = get::<[f64; 3]>(params, "init_std")?
            .map(|[q, dq, ddq]| InitStd { q, dq, ddq, bias: DEFAULT_BIAS_STD })
            .unwrap_or_else(|| init.default_std());
        if let Some(bias) = get::<f64>(params, "gyr_bias_std")? {
            init_std.bias = bias;
        }
        let init_std = Some(init_std);
        let mut inner = guarded(|| Tracker::new(inner_model, algorithm, filter, init, init_std))?;
        match get::<String>(params, "missing")?.as_deref() {
            None | Some("error") => {}
            Some("skip") => inner.set_skip_missing(true),
            Some(other) => return Err(input_error(format!("parameter 'missing': '{other}' is not 'error' or 'skip'"))),
        }
        match get::<String>(params, "magnetometer")?.as_deref() {
            None | Some("vector") => {}
            Some("heading") => {
                let field_time_constant =
                    get::<f64>(params, "field_time_constant")?.unwrap_or(DEFAULT_FIELD_TIME_CONSTANT);
                inner.set_magnetometer(Magnetometer::Heading { field_time_constant }).map_err(value_error)?
            }
            Some(other) => {
                return Err(input_error(format!("parameter 'magnetometer': '{other}' is not 'vector' or 'heading'")))
            }
        }
        if let Some(latency) = get::<f64>(params, "latency")? {
            inner.set_latency(latency).map_err(|e| input_error(format!("parameter 'latency': {e}")))?;
        }
        inner.set_smoothing(smoothing(params, inner.state_dim())?).map_err(value_error)?;
        Ok(PyTracker {
            cell: Mutex::new(TrackerCell { inner, broken: false, held: None }),
            model: model.clone().unbind(),
            algorithm: algorithm_name,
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
        let t: PyReadonlyArray1<f64> = float_array(t, "t", "a 1-D array (N,) of times")?.extract()?;
        let z: PyReadonlyArray2<f64> = float_array(z, "z", "a 2-D array (N, m) of readings")?.extract()?;
        let m = cell.inner.model().chain.measurement_dim();
        let n3 = 3 * cell.inner.model().chain.n_joints();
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
        let z: Vec<f64> = z_view.iter().copied().collect();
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
        let out = PyDict::new(py);
        out.set_item("samples_seen", state.samples_seen)?;
        match &state.filter {
            None => out.set_item("filter", py.None())?,
            Some(f) => {
                let filter = PyDict::new(py);
                filter.set_item("mean", f.mean.as_slice().to_vec().into_pyarray(py))?;
                let dim = f.mean.len();
                // Row-major, as numpy reads it; nalgebra keeps columns.
                let cov = (0..dim).flat_map(|r| (0..dim).map(move |c| f.cov[(r, c)])).collect();
                filter.set_item("covariance", rows(py, cov, dim)?)?;
                filter.set_item("time", f.time)?;
                filter.set_item("start_time", f.start_time)?;
                out.set_item("filter", filter)?;
            }
        }
        out.set_item("fruitless", state.fruitless.clone())?;
        out.set_item("field_references", state.field_references.clone())?;
        out.set_item("field_reference_variances", state.field_reference_variances.clone())?;
        let candidates = state
            .field_candidates
            .as_ref()
            .map(|all| all.iter().map(|c| c.map(|c| (c.field, c.count, c.duration))).collect::<Vec<_>>());
        out.set_item("field_candidates", candidates)?;
        Ok(out)
    }

    /// Continues from a state of `get_state`, taken from a tracker made with the same model,
    /// algorithm and parameters.
    fn set_state(&self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        let mut cell = self.cell()?;
        cell.usable()?;
        fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
            d.get_item(key)?
                .ok_or_else(|| input_error(format!("tracker state: no '{key}'; give a dict from get_state")))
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
                mean: DVector::from_column_slice(mean.as_slice()?),
                cov: DMatrix::from_fn(cov.nrows(), cov.ncols(), |r, c| cov[(r, c)]),
                time: item(&filter, "time")?.extract()?,
                start_time: item(&filter, "start_time")?.extract()?,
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
        let field_candidates = field_candidates.map(|all| {
            all.into_iter()
                .map(|c| c.map(|(field, count, duration)| FieldCandidate { field, count, duration }))
                .collect()
        });
        let state = TrackerState {
            samples_seen,
            filter,
            fruitless,
            field_references,
            field_reference_variances,
            field_candidates,
        };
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
    fn take_reacquisitions(&self) -> PyResult<Vec<(usize, f64, f64, Vec<String>)>> {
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

const SIMULATION_OPTIONS: [&str; 13] = [
    "gamma",
    "gyr_noise",
    "acc_noise",
    "mag_noise",
    "gyr_bias",
    "pose",
    "bandwidth",
    "mag_soft_iron",
    "mag_hard_iron",
    "sensor_fields",
    "mag_disturbances",
    "base_motion",
    "mount_wobble",
];

/// The CSV lines of `t` (N,) and the 2-D `blocks` (N, k) side by side, one row per sample,
/// doubles as `limbtrack_core::text` writes them; the formatting runs without the GIL.
#[pyfunction]
#[pyo3(signature = (t, *blocks))]
fn csv_rows<'py>(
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

/// Simulates a recording; returns t (N,), z (N, m) and truth (N, 3 n_joints), then with
/// `base=True` the base's true state (N, 9) in the order of BASE_COLUMNS, (N, 0) without a
/// base motion.
#[pyfunction]
#[pyo3(signature = (model, scenario = "paper", duration = 60.0, rate_hz = 100.0, seed = 0, options = None, time_jitter = 0.0, base = false))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    model: &PyModel,
    scenario: &str,
    duration: f64,
    rate_hz: f64,
    seed: u64,
    options: Option<&Bound<'py, PyDict>>,
    time_jitter: f64,
    base: bool,
) -> PyResult<Bound<'py, PyTuple>> {
    reject_unknown(options, &SIMULATION_OPTIONS, "simulation option")?;
    let scenario = match scenario {
        "paper" => Scenario::Paper { gamma: get(options, "gamma")?.unwrap_or(0.5) },
        "static" => {
            Scenario::Static { pose: get(options, "pose")?.unwrap_or_else(|| vec![0.0; model.inner.chain.n_joints()]) }
        }
        "functional" => Scenario::Functional,
        "random" => Scenario::Random { bandwidth: get(options, "bandwidth")?.unwrap_or(0.5) },
        other => {
            return Err(input_error(format!(
                "unknown scenario '{other}'; choose one of {}",
                limbtrack_core::simulate::SCENARIOS.join(", ")
            )))
        }
    };
    let gyr_bias = match options.and_then(|o| o.get_item("gyr_bias").ok().flatten()).filter(|v| !v.is_none()) {
        None => GyroBias::None,
        Some(v) => match v.extract::<f64>() {
            Ok(std) => GyroBias::Random { std },
            Err(_) => GyroBias::Fixed(v.extract::<[f64; 3]>().map_err(|_| {
                input_error("simulation option 'gyr_bias': expected a standard deviation or 3 values [rad/s]".into())
            })?),
        },
    };
    let soft: Option<[[f64; 3]; 3]> = get(options, "mag_soft_iron")?;
    let hard: Option<[f64; 3]> = get(options, "mag_hard_iron")?;
    let mag_distortion = (soft.is_some() || hard.is_some()).then(|| MagDistortion {
        soft_iron: soft.map_or_else(Matrix3::identity, |m| Matrix3::from_fn(|r, c| m[r][c])),
        hard_iron: Vector3::from(hard.unwrap_or([0.0; 3])),
    });
    let sensor_fields: Vec<[f64; 3]> = get(options, "sensor_fields")?.unwrap_or_default();
    let disturbances: Vec<(String, f64, f64, [f64; 3])> = get(options, "mag_disturbances")?.unwrap_or_default();
    let mag_disturbances = disturbances
        .into_iter()
        .map(|(sensor, start, end, field)| {
            let sensor = model.sensor(&sensor)?;
            Ok(MagDisturbance { sensor, start, end, field: Vector3::from(field) })
        })
        .collect::<PyResult<_>>()?;
    let params = SimulationParams {
        duration,
        rate_hz,
        seed,
        noise: [get(options, "gyr_noise")?, get(options, "acc_noise")?, get(options, "mag_noise")?],
        gyr_bias,
        time_jitter,
        mag_distortion,
        sensor_fields: sensor_fields.into_iter().map(Vector3::from).collect(),
        mag_disturbances,
        base_motion: get::<[f64; 2]>(options, "base_motion")?
            .map(|[amplitude, bandwidth]| BaseMotion { amplitude, bandwidth }),
        mount_wobble: get::<[f64; 2]>(options, "mount_wobble")?
            .map(|[amplitude, bandwidth]| MountWobble { amplitude, bandwidth }),
    };
    let inner = model.inner.clone();
    let sim = py.detach(|| guarded(|| simulate_core(&inner, &scenario, &params)))?;
    let m = inner.chain.measurement_dim();
    let n3 = 3 * inner.chain.n_joints();
    let count = sim.t.len();
    let mut items =
        vec![sim.t.into_pyarray(py).into_any(), rows(py, sim.z, m)?.into_any(), rows(py, sim.truth, n3)?.into_any()];
    if base {
        let width = if sim.base.is_empty() { 0 } else { BASE_DIM };
        items.push(sim.base.into_pyarray(py).reshape([count, width])?.into_any());
    }
    PyTuple::new(py, items)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add_class::<PyTracker>()?;
    m.add("TrackingError", m.py().get_type::<TrackingError>())?;
    install_panic_hook();
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(csv_rows, m)?)?;
    m.add("ALGORITHMS", limbtrack_core::estimators::ALGORITHMS.to_vec())?;
    m.add("SCENARIOS", limbtrack_core::simulate::SCENARIOS.to_vec())?;
    m.add("DEFAULT_INIT_WINDOW", DEFAULT_INIT_WINDOW)?;
    m.add("MAX_START_SAMPLES", MAX_START_SAMPLES)?;
    m.add("BASE_COLUMNS", base_state_columns())?;
    Ok(())
}
