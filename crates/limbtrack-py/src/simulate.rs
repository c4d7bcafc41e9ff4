//! `limbtrack._core.simulate`: a simulated recording of a model, its options read once.

use crate::convert::{get, reject_unknown, rows};
use crate::errors::{guarded, input_error, value_error};
use crate::model::{mountings_dict, PyModel};
use limbtrack_core::measurement::MeasurementModel;
use limbtrack_core::simulate::{
    simulate as simulate_core, BaseMotion, GyroBias, MagDistortion, MagDisturbance, MagneticDipole, MountWobble,
    MountingError, Scenario, SimulationParams,
};
use limbtrack_core::tracker::BASE_DIM;
use nalgebra::{Matrix3, Vector3};
use numpy::{IntoPyArray, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

const SIMULATION_OPTIONS: [&str; 15] = [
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
    "magnetic_dipoles",
    "base_motion",
    "mount_wobble",
    "mounting_error",
];

/// Simulates a recording; returns t (N,), z (N, m) and truth (N, 3 n_joints), then with
/// `base=True` the base's true state (N, 9) in the order of BASE_COLUMNS, (N, 0) without a
/// base motion, then with `mountings=True` where each sensor sat, as Model.mountings gives
/// them.
#[pyfunction]
#[pyo3(signature = (model, scenario = "paper", duration = 60.0, rate_hz = 100.0, seed = 0, options = None, time_jitter = 0.0, base = false, mountings = false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    model: &PyModel,
    scenario: &str,
    duration: f64,
    rate_hz: f64,
    seed: u64,
    options: Option<&Bound<'py, PyDict>>,
    time_jitter: f64,
    base: bool,
    mountings: bool,
) -> PyResult<Bound<'py, PyTuple>> {
    reject_unknown(options, &SIMULATION_OPTIONS, "simulation option")?;
    let (gamma, pose, bandwidth) = (get(options, "gamma")?, get(options, "pose")?, get(options, "bandwidth")?);
    let n = model.inner.chain.n_joints();
    let scenario = Scenario::named(scenario, gamma, pose, bandwidth, n).map_err(value_error)?;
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
    let dipoles: Vec<([f64; 3], [f64; 3])> = get(options, "magnetic_dipoles")?.unwrap_or_default();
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
        magnetic_dipoles: dipoles
            .into_iter()
            .map(|(position, moment)| MagneticDipole {
                position: Vector3::from(position),
                moment: Vector3::from(moment),
            })
            .collect(),
        base_motion: get::<[f64; 2]>(options, "base_motion")?
            .map(|[amplitude, bandwidth]| BaseMotion { amplitude, bandwidth }),
        mount_wobble: get::<[f64; 2]>(options, "mount_wobble")?
            .map(|[amplitude, bandwidth]| MountWobble { amplitude, bandwidth }),
        mounting_error: get::<[f64; 2]>(options, "mounting_error")?
            .map(|[angle, offset]| MountingError { angle, offset }),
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
    if mountings {
        items.push(mountings_dict(py, &inner, &sim.mountings)?.into_any());
    }
    PyTuple::new(py, items)
}
