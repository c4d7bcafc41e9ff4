//! A tracker made from [`Settings`], as the Python API and the command line make it: left at
//! their defaults, the settings give the tracker the core's defaults describe; and a state a
//! tracker refuses leaves it as it was.

use limbtrack_core::estimators::gating::Gating;
use limbtrack_core::estimators::{Algorithm, DEFAULT_GYR_BIAS_WALK, DEFAULT_MAGNETOMETER_GATE};
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::Start;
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
    params.gating = Some(Gating::magnetometers());
    let algorithm = Algorithm::named("s2s1s2", &model.chain, None, None).unwrap();
    let init = Init::FromSamples { window: DEFAULT_INIT_WINDOW };
    let mut by_hand = Tracker::new(model, algorithm, params, init, None).unwrap();
    assert_eq!(estimates(&mut from_settings, &sim), estimates(&mut by_hand, &sim));
}

#[test]
fn the_default_gate_tests_the_magnetometers_after_a_fitted_start_only() {
    let (model, _) = recording(1);
    let gating = |settings: &Settings, model: &Model| settings.filter_params(model).unwrap().gating;
    let default = gating(&Settings::default(), &model).unwrap();
    assert_eq!((default.probability, default.modalities), (DEFAULT_MAGNETOMETER_GATE, [false, false, true]));
    assert_eq!(gating(&Settings { init: Some(Start::Zero), ..Settings::default() }, &model), None);
    assert_eq!(gating(&Settings { init: Some(Start::State), ..Settings::default() }, &model), None);
    assert_eq!(gating(&Settings { gate_modalities: Some(vec![]), ..Settings::default() }, &model), None);
    let chosen = gating(&Settings { gate: Some(0.9999), ..Settings::default() }, &model).unwrap();
    assert_eq!(chosen.modalities, [false, true, true]);
    let mut blind = (*model).clone();
    for sensor in &mut blind.chain.sensors {
        sensor.channels.retain(|c| *c != limbtrack_core::kinematics::Channel::Mag);
    }
    assert_eq!(gating(&Settings::default(), &blind), None);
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
