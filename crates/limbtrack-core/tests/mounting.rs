//! Sensors strapped on off the model's mounting: each turned by the asked angle and moved by
//! the asked offset, the readings those of a model mounted where the sensors really sit, and
//! a simulation without the error as it was.

use limbtrack_core::model::Mounting;
use limbtrack_core::simulate::{simulate, MountingError, Scenario, SimulationParams};
use limbtrack_core::Model;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

fn quaternion([w, x, y, z]: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn params(error: Option<MountingError>) -> SimulationParams {
    SimulationParams { duration: 3.0, seed: 7, mounting_error: error, ..Default::default() }
}

#[test]
fn each_sensor_is_turned_by_the_angle_and_moved_by_the_offset() {
    for name in ["arm5", "upper-body"] {
        let model = Model::builtin(name).unwrap();
        let nominal = model.mountings();
        let (angle, offset) = (20f64.to_radians(), 0.02);
        let sim = simulate(&model, &Scenario::Functional, &params(Some(MountingError { angle, offset }))).unwrap();
        assert_eq!(sim.mountings.len(), nominal.len());
        let mut axes = Vec::new();
        for (truth, nominal) in sim.mountings.iter().zip(&nominal) {
            let turn = quaternion(nominal.rotation).inverse() * quaternion(truth.rotation);
            assert!((turn.angle() - angle).abs() < 1e-12, "{name}: turned by {} rad", turn.angle());
            let moved = Vector3::from(truth.position) - Vector3::from(nominal.position);
            assert!((moved.norm() - offset).abs() < 1e-12, "{name}: moved by {} m", moved.norm());
            axes.push(turn.axis().unwrap().into_inner());
        }
        // Drawn per sensor: no two sensors turn about the same axis.
        assert!(axes.windows(2).all(|w| (w[0] - w[1]).norm() > 1e-3), "{name}: {axes:?}");
    }
}

#[test]
fn the_readings_are_those_of_a_model_mounted_where_the_sensors_sit() {
    let model = Model::builtin("arm5").unwrap();
    let error = MountingError { angle: 10f64.to_radians(), offset: 0.03 };
    let sim = simulate(&model, &Scenario::Random { bandwidth: 0.5 }, &params(Some(error))).unwrap();
    // The true model written as its document would be: the sensors' tables edited by hand.
    let mut spec = model.spec.clone();
    for (sensor, truth) in spec.sensors.iter_mut().zip(&sim.mountings) {
        sensor.position = truth.position;
        sensor.rotation = Some(truth.rotation);
    }
    let mounted = Model::from_spec(spec).unwrap();
    let exact = simulate(&mounted, &Scenario::Random { bandwidth: 0.5 }, &params(None)).unwrap();
    assert_eq!(sim.z, exact.z);
    assert_eq!(sim.truth, exact.truth);
    assert_eq!(sim.mountings, exact.mountings);
    let nominal = simulate(&model, &Scenario::Random { bandwidth: 0.5 }, &params(None)).unwrap();
    assert_ne!(sim.z, nominal.z, "the error changes the readings");
    assert_eq!(sim.truth, nominal.truth, "and not the motion");
}

#[test]
fn without_the_error_the_sensors_sit_where_the_model_says() {
    let model = Model::builtin("upper-body").unwrap();
    let none = simulate(&model, &Scenario::Functional, &params(None)).unwrap();
    assert_eq!(none.mountings, model.mountings());
    // No angle and no offset mount every sensor as the model does, and every other draw
    // (the readings' noise) stays as it was.
    let zero =
        simulate(&model, &Scenario::Functional, &params(Some(MountingError { angle: 0.0, offset: 0.0 }))).unwrap();
    let largest = none.z.iter().zip(&zero.z).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(largest < 1e-9, "{largest}");
}

#[test]
fn a_mounting_error_out_of_range_is_refused() {
    let model = Model::builtin("arm5").unwrap();
    for (angle, offset) in [(-0.1, 0.0), (3.2, 0.0), (f64::NAN, 0.0), (0.1, -0.01), (0.1, f64::INFINITY)] {
        let error = simulate(&model, &Scenario::Functional, &params(Some(MountingError { angle, offset })))
            .unwrap_err()
            .to_string();
        assert!(error.contains("mounting error"), "{error}");
    }
}

#[test]
fn with_mountings_changes_only_the_mountings() {
    let model = Model::builtin("upper-body").unwrap();
    let moved: Vec<Mounting> = model
        .mountings()
        .iter()
        .map(|m| Mounting { position: [m.position[0] + 0.01, m.position[1], m.position[2]], rotation: m.rotation })
        .collect();
    let mounted = model.with_mountings(&moved).unwrap();
    assert_eq!(mounted.mountings(), moved);
    let back = Model::from_toml(&mounted.to_toml()).unwrap();
    assert_eq!(back.mountings(), moved);
    let mut spec = mounted.spec.clone();
    for (sensor, nominal) in spec.sensors.iter_mut().zip(&model.spec.sensors) {
        sensor.position = nominal.position;
        sensor.rotation = nominal.rotation;
    }
    assert_eq!(spec, model.spec);
    assert!(model.with_mountings(&moved[1..]).is_err());
}
