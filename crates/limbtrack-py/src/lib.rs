//! Thin Python bindings of limbtrack-core: convert arrays, map errors, nothing else. One module
//! per exposed class or function; this file only registers them.

mod convert;
mod errors;
mod jerk_em;
mod model;
mod settings;
mod simulate;
mod state;
mod text;
mod tracker;

use limbtrack_core::model::base_state_columns;
use limbtrack_core::tracker::{DEFAULT_INIT_WINDOW, MAX_START_SAMPLES};
use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::PyModel>()?;
    m.add_class::<tracker::PyTracker>()?;
    m.add("TrackingError", m.py().get_type::<errors::TrackingError>())?;
    errors::install_panic_hook();
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(jerk_em::estimate_jerk_density, m)?)?;
    m.add_function(wrap_pyfunction!(text::csv_rows, m)?)?;
    m.add("ALGORITHMS", limbtrack_core::estimators::ALGORITHMS.to_vec())?;
    m.add("SCENARIOS", limbtrack_core::simulate::SCENARIOS.to_vec())?;
    m.add("DEFAULT_INIT_WINDOW", DEFAULT_INIT_WINDOW)?;
    m.add("MAX_START_SAMPLES", MAX_START_SAMPLES)?;
    m.add("BASE_COLUMNS", base_state_columns())?;
    Ok(())
}
