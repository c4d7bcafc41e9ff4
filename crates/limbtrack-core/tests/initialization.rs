//! The initial posture from rest readings, including the shoulder's mirror solution.

use limbtrack_core::estimators::init::{rest_directions, static_posture};
use limbtrack_core::imu::{rest_reading, sensor_reading};
use limbtrack_core::kinematics::JointState;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use std::f64::consts::PI;

fn readings(model: &Model, q: &[f64]) -> Vec<f64> {
    let chain = &model.chain;
    let mut z = vec![0.0; chain.measurement_dim()];
    for s in 0..chain.n_sensors() {
        let joints = chain.depends_on(s);
        let offset = chain.measurement_offset(s);
        let rows = offset..offset + chain.sensor_dim(s);
        sensor_reading(chain, s, |k| JointState { q: q[joints[k]], dq: 0.0, ddq: 0.0 }, &mut z[rows]);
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
        let noise = FilterParams::from_model(&model).measurement_std;
        let q = static_posture(&model.chain, &rest_directions(&model.chain, &noise, &sim.z, sim.t.len())).unwrap().q;
        let error: f64 = q.iter().zip(&pose).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(error < 0.02, "pose {pose:?}: fitted {q:?}");
    }
}

/// A magnet near the forearm turns its magnetometer's reading by 60 degrees about the vertical.
/// Weighted as the model's noise says, the fit follows the disturbance; told that the forearm
/// magnetometer is noisy, it takes the forearm's heading from the chain and the upper arm's
/// magnetometer, and is as good as undisturbed.
#[test]
fn the_fit_weights_each_direction_by_its_noise() {
    let model = Model::builtin("arm5").unwrap();
    let chain = &model.chain;
    let pose = [0.4, 0.7, -0.3, 1.1, 0.5];
    let mut z = readings(&model, &pose);
    let mut frames = Vec::new();
    chain.frame_orientations(&pose, &mut frames);
    let (acc, _) = rest_reading(chain, 1, &frames[chain.sensors[1].frame]);
    let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(acc), 60f64.to_radians());
    let offset = chain.measurement_offset(1) + 6;
    let mag = turn * nalgebra::Vector3::from_column_slice(&z[offset..offset + 3]);
    z[offset..offset + 3].copy_from_slice(mag.as_slice());
    let error = |noise: &[nalgebra::DVector<f64>]| {
        let q = static_posture(chain, &rest_directions(chain, noise, &z, 1)).unwrap().q;
        q.iter().zip(&pose).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max).to_degrees()
    };
    let mut noise = FilterParams::from_model(&model).measurement_std;
    let trusting = error(&noise);
    noise[1].rows_mut(6, 3).fill(10.0);
    let doubting = error(&noise);
    assert!(trusting > 5.0, "the disturbance should matter at the model's noise: {trusting:.2} deg");
    assert!(doubting < 0.5, "a noisy magnetometer should bend the fit little: {doubting:.2} deg");
}

/// How well the rest directions fix each joint: every joint of arm5 to about a degree from one
/// sample with all channels; without magnetometers, the heading (the first shoulder angle, about the
/// vertical at this posture) not at all.
#[test]
fn the_fit_reports_how_well_it_knows_each_joint() {
    let model = Model::builtin("arm5").unwrap();
    let pose = [0.0, 0.7, -0.3, 1.1, 0.5];
    let noise = FilterParams::from_model(&model).measurement_std;
    let posture =
        static_posture(&model.chain, &rest_directions(&model.chain, &noise, &readings(&model, &pose), 1)).unwrap();
    assert!(posture.std.iter().all(|s| s.to_degrees() < 2.0), "{:?}", posture.std);
    let mut spec = model.spec.clone();
    for sensor in &mut spec.sensors {
        sensor.channels = Some(vec!["gyr".into(), "acc".into()]);
    }
    let blind = Model::from_spec(spec).unwrap();
    let noise = FilterParams::from_model(&blind).measurement_std;
    let posture =
        static_posture(&blind.chain, &rest_directions(&blind.chain, &noise, &readings(&blind, &pose), 1)).unwrap();
    assert_eq!(posture.std[0], limbtrack_core::estimators::init::UNKNOWN_ANGLE_STD, "{:?}", posture.std);
}
