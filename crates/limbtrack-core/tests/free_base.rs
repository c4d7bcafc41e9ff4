//! A free base: its translation's acceleration reaches every accelerometer and nothing else,
//! and every estimator tracks a chain whose base is carried about as well as one whose base
//! stays put, where a fixed-base model reads the carried base's acceleration as a tilt.

mod common;

use limbtrack_core::estimators::process::{BaseProcess, DEFAULT_BASE};
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::imu::ImuGraph;
use limbtrack_core::simulate::{simulate, BaseMotion, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use nalgebra::Vector3;
use std::sync::Arc;

#[test]
fn the_base_acceleration_is_read_by_every_accelerometer_only() {
    let model = Model::builtin("arm5").unwrap();
    let (fixed, free) =
        (ImuGraph::new(model.chain.clone(), true, false), ImuGraph::new(model.chain.clone(), true, true));
    assert_eq!(free.n_blocks(), fixed.n_blocks() + 3);
    assert_eq!(free.base_blocks(), 3);
    let q = [0.3, -0.4, 1.1, 0.7, -0.2];
    let mut state = vec![0.0; 3 * free.n_blocks()];
    for (j, v) in q.iter().enumerate() {
        state[3 * j] = *v;
        state[3 * j + 1] = 0.5 - 0.2 * j as f64;
        state[3 * j + 2] = 0.1 * j as f64;
    }
    let accel = Vector3::new(1.5, -2.0, 0.7);
    let first_base = free.n_blocks() - 3;
    for axis in 0..3 {
        // Position and velocity of the base do not reach any reading; acceleration does.
        state[3 * (first_base + axis)] = 10.0;
        state[3 * (first_base + axis) + 1] = -3.0;
        state[3 * (first_base + axis) + 2] = accel[axis];
    }
    let m = free.measurement_dim();
    let (mut moved, mut still) = (vec![0.0; m], vec![0.0; m]);
    free.predict_all(&state, &mut moved, &mut Default::default());
    fixed.predict_all(&state[..3 * fixed.n_blocks()], &mut still, &mut Default::default());
    for s in 0..free.n_sensors() {
        let expected = model.chain.sensor_pose(s, &q).rotation.inverse() * accel;
        let offset = free.measurement_offset(s);
        for i in 0..9 {
            let added = if (3..6).contains(&i) { expected[i - 3] } else { 0.0 };
            let got = moved[offset + i] - still[offset + i];
            assert!((got - added).abs() < 1e-12, "sensor {s}, row {i}: {got} against {added}");
        }
        // A sensor's own prediction from its blocks agrees with the whole chain's.
        let sub: Vec<f64> = free.depends_on(s).iter().flat_map(|&b| state[3 * b..3 * b + 3].to_vec()).collect();
        let mut own = vec![0.0; 9];
        free.predict(s, &sub, &mut own, &mut Default::default());
        assert_eq!(own, moved[offset..offset + 9]);
    }
}

fn q_rmse(model: &Arc<Model>, sim: &Simulation, name: &str, base: Option<BaseProcess>) -> f64 {
    let mut params = FilterParams::from_model(model);
    params.walk_psd = vec![1e-8; 2];
    params.base = base;
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    let n = sim.t.len();
    let (mut mean, mut std) = (vec![0.0; n * 15], vec![0.0; n * 15]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap_or_else(|e| panic!("{name}: {e}"));
    common::q_rmse_deg(sim, &mean, 5.0)
}

#[test]
fn every_estimator_tracks_a_carried_chain_on_a_free_base() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let still = SimulationParams { duration: 20.0, seed: 2, ..Default::default() };
    let carried =
        SimulationParams { base_motion: Some(BaseMotion { amplitude: 0.3, bandwidth: 1.2 }), ..still.clone() };
    let scenario = Scenario::Paper { gamma: 0.5 };
    let (still, carried) =
        (simulate(&model, &scenario, &still).unwrap(), simulate(&model, &scenario, &carried).unwrap());
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let fixed = q_rmse(&model, &carried, name, None);
        let free = q_rmse(&model, &carried, name, Some(DEFAULT_BASE));
        let free_still = q_rmse(&model, &still, name, Some(DEFAULT_BASE));
        // Measured: a fixed base 6.7-8.5 degrees off, a free one 0.15-0.63 carried and
        // 0.12-0.43 still.
        assert!(fixed > 3.0, "{name}: a fixed base should be misled by the carried base, {fixed:.2} deg");
        assert!(free < 1.0, "{name}: a free base should track the carried chain, {free:.2} deg");
        assert!(free_still < 0.6, "{name}: a free base should cost little when it is still, {free_still:.2} deg");
    }
}
