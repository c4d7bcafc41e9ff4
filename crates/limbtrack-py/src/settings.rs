//! A tracker's `params` dict, read once into the core's typed [`Settings`]: here only what
//! reading a Python value needs (its keys, its kinds, the names of its choices); the
//! defaults, and every check of a value against the model, are the core's.

use crate::convert::{get, reject_unknown};
use crate::errors::input_error;
use limbtrack_core::estimators::Reapply;
use limbtrack_core::kinematics::Channel;
use limbtrack_core::tracker::{MagnetometerMode, Missing, PerJoint, Settings, Start};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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

/// The settings `params` gives, for a model of `n_joints` joints (which a wrong
/// `process_noise` is told of).
pub(crate) fn settings(params: Option<&Bound<'_, PyDict>>, n_joints: usize) -> PyResult<Settings> {
    reject_unknown(params, &TRACKER_PARAMS, "parameter")?;
    let process_noise = match params.and_then(|p| p.get_item("process_noise").ok().flatten()).filter(|v| !v.is_none()) {
        None => None,
        Some(v) => Some(match v.extract::<f64>() {
            Ok(x) => PerJoint::All(x),
            Err(_) => PerJoint::Each(v.extract::<Vec<f64>>().map_err(|_| {
                input_error(format!("parameter 'process_noise': expected a number or a list of {n_joints} numbers"))
            })?),
        }),
    };
    let sensor_noise = match get::<Bound<'_, PyDict>>(params, "sensor_noise")? {
        None => None,
        Some(d) => Some(
            d.iter()
                .map(|(key, value)| {
                    let name: String = key.extract()?;
                    let own = value
                        .cast_into::<PyDict>()
                        .map_err(|_| input_error(format!("parameter 'sensor_noise': entry '{name}' must be a dict")))?;
                    let mut std = [None; 3];
                    for (k, channel) in Channel::ALL.iter().enumerate() {
                        std[k] = get::<f64>(Some(&own), channel.name())?;
                    }
                    Ok((name, std))
                })
                .collect::<PyResult<Vec<_>>>()?,
        ),
    };
    let gate_modalities = match get::<Vec<String>>(params, "gate_modalities")? {
        None => None,
        Some(names) => Some(
            names
                .iter()
                .map(|name| {
                    Channel::parse(name).ok_or_else(|| {
                        input_error(format!("parameter 'gate_modalities': '{name}' is not gyr, acc or mag"))
                    })
                })
                .collect::<PyResult<Vec<_>>>()?,
        ),
    };
    let reapply = choice(params, "reapply", &[("add", Reapply::Add), ("replace", Reapply::Replace)])?;
    let init = choice(params, "init", &[("samples", Start::Samples), ("zero", Start::Zero), ("state", Start::State)])?;
    let missing = choice(params, "missing", &[("error", Missing::Error), ("skip", Missing::Skip)])?;
    let magnetometer = choice(
        params,
        "magnetometer",
        &[("vector", MagnetometerMode::Vector), ("heading", MagnetometerMode::Heading)],
    )?;
    let mut settings = Settings {
        process_noise,
        sensor_noise,
        gate_modalities,
        reapply,
        init,
        missing,
        magnetometer,
        ..Settings::default()
    };
    // Each of these is the value of the key of its name, as it is.
    macro_rules! read {
        ($($field:ident),*) => {
            $(settings.$field = get(params, stringify!($field))?;)*
        };
    }
    read!(
        gyr_noise,
        acc_noise,
        mag_noise,
        alpha,
        beta,
        kappa,
        linearization_error,
        gyr_bias_walk,
        gyr_bias_std,
        free_base,
        base_excursion,
        base_acceleration,
        gate,
        gate_warmup,
        schedule,
        init_window,
        x0,
        init_std,
        field_time_constant,
        latency,
        smooth,
        lag,
        smooth_memory
    );
    Ok(settings)
}

/// The choice named by `key`, one of `choices` by name.
fn choice<T: Copy>(params: Option<&Bound<'_, PyDict>>, key: &str, choices: &[(&str, T)]) -> PyResult<Option<T>> {
    let Some(name) = get::<String>(params, key)? else { return Ok(None) };
    if let Some((_, value)) = choices.iter().find(|(n, _)| *n == name) {
        return Ok(Some(*value));
    }
    let names: Vec<String> = choices.iter().map(|(n, _)| format!("'{n}'")).collect();
    let (last, rest) = names.split_last().expect("choices are given");
    Err(input_error(format!("parameter '{key}': '{name}' is not {} or {last}", rest.join(", "))))
}
