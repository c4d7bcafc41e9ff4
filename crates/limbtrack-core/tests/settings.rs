//! A tracker made from [`Settings`], as the Python API and the command line make it: left at
//! their defaults, the settings give the tracker the core's defaults describe; and a state a
//! tracker refuses leaves it as it was.

use limbtrack_core::estimators::{Algorithm, DEFAULT_GYR_BIAS_WALK};
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, MagnetometerMode, Outputs, Settings, Tracker, DEFAULT_INIT_WINDOW};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

fn recording(seed: u64) -> (Arc<Model>, Simulation) {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params = SimulationParams { duration: 5.0, seed, ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    (model, sim)
}

fn estimates(tracker: &mut Tracker, sim: &Simulation) -> (Vec<f64>, Vec<f64>) {
    let n = sim.t.len() * 15;
    let (mut mean, mut std) = (vec![0.0; n], vec![0.0; n]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap();
    (mean, std)
}

#[test]
fn default_settings_give_the_core_defaults() {
    let (model, sim) = recording(1);
    let mut from_settings = Tracker::with_settings(model.clone(), "s2s1s2", &Settings::default()).unwrap();
    let mut params = FilterParams::from_model(&model);
    params.set_gyr_bias_walk(&model, DEFAULT_GYR_BIAS_WALK);
    let algorithm = Algorithm::named("s2s1s2", &model.chain, None, None).unwrap();
    let init = Init::FromSamples { window: DEFAULT_INIT_WINDOW };
    let mut by_hand = Tracker::new(model, algorithm, params, init, None).unwrap();
    assert_eq!(estimates(&mut from_settings, &sim), estimates(&mut by_hand, &sim));
}

#[test]
fn a_refused_state_leaves_the_tracker_as_it_was() {
    let settings = Settings { magnetometer: Some(MagnetometerMode::Heading), ..Settings::default() };
    let (model, one) = recording(1);
    let (_, other) = recording(2);
    let mut donor = Tracker::with_settings(model.clone(), "s2s1s2", &settings).unwrap();
    estimates(&mut donor, &one);
    let mut state = donor.export_state().unwrap();
    // References measured on another recording, which a partial import would take.
    let mut tracker = Tracker::with_settings(model, "s2s1s2", &settings).unwrap();
    estimates(&mut tracker, &other);
    let before = tracker.export_state().unwrap();
    assert_ne!(state.field_references, before.field_references);
    state.fruitless = Some((vec![99], vec![true; 6]));
    assert!(tracker.import_state(&state).is_err());
    assert_eq!(tracker.export_state().unwrap(), before);
}
