//! The initial posture from rest readings, including the shoulder's mirror solution.

use limbtrack_core::estimators::init::{rest_directions, static_posture};
use limbtrack_core::imu::{rest_reading, sensor_reading};
use limbtrack_core::kinematics::JointState;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::{MeasurementModel, Model};
use std::f64::consts::PI;

fn readings(model: &Model, q: &[f64]) -> Vec<f64> {
    let chain = &model.chain;
    let mut z = vec![0.0; chain.measurement_dim()];
    for s in 0..chain.n_sensors() {
        let joints = chain.depends_on(s);
        let offset = chain.measurement_offset(s);
        sensor_reading(chain, s, |k| JointState { q: q[joints[k]], dq: 0.0, ddq: 0.0 }, &mut z[offset..offset + 9]);
    }
    z
}

/// The fit's shortcut (one pass of orientations, no rates) reads exactly what the full
/// measurement model reads at rest, so the fit is that of the model.
#[test]
fn rest_readings_equal_the_models_readings_at_rest_bitwise() {
    let model = Model::builtin("arm5").unwrap();
    let chain = &model.chain;
    let mut frames = Vec::new();
    for q in [[0.0; 5], [0.4, 0.7, -0.3, 1.1, 0.5], [2.0, -0.6, -1.2, 1.6, -0.2], [-3.0, 2.9, 0.1, -2.5, 3.1]] {
        let z = readings(&model, &q);
        chain.frame_orientations(&q, &mut frames);
        for s in 0..chain.n_sensors() {
            let (acc, mag) = rest_reading(chain, s, &frames[chain.sensors[s].frame]);
            let offset = chain.measurement_offset(s);
            // arm5's channels: gyr, acc, mag.
            assert_eq!(acc.as_slice(), &z[offset + 3..offset + 6], "acc of sensor {s} at {q:?}");
            assert_eq!(mag.as_slice(), &z[offset + 6..offset + 9], "mag of sensor {s} at {q:?}");
        }
    }
}

#[test]
fn the_mirror_posture_gives_exactly_the_same_readings() {
    let model = Model::builtin("arm5").unwrap();
    let q = [0.4, 0.7, -0.3, 1.1, 0.5];
    let mirror = [q[0] + PI, PI - q[1], q[2] + PI, q[3], q[4]];
    let (a, b) = (readings(&model, &q), readings(&model, &mirror));
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
}

#[test]
fn rest_readings_give_the_posture_inside_the_anatomical_range() {
    let model = Model::builtin("arm5").unwrap();
    let poses = [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [0.4, 0.7, -0.3, 1.1, 0.5],
        [1.2, 0.3, 0.8, 2.0, -1.0],
        [-0.5, 1.3, 0.2, 0.4, 1.5],
        [2.0, -0.6, -1.2, 1.6, -0.2],
    ];
    for pose in poses {
        let sim = simulate(
            &model,
            &Scenario::Static { pose: pose.to_vec() },
            &SimulationParams { duration: 0.1, seed: 3, ..Default::default() },
        )
        .unwrap();
        let q = static_posture(&model.chain, &rest_directions(&model.chain, &sim.z, sim.t.len())).unwrap();
        let error: f64 = q.iter().zip(&pose).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(error < 0.02, "pose {pose:?}: fitted {q:?}");
    }
}
