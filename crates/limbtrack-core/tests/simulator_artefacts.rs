//! What the simulator puts into readings beyond the chain's own motion: a moving base (a
//! hand-held or walking root), which every accelerometer reads and nothing else, and the
//! soft-tissue wobble of the sensors' mounts, which turns every reading and adds its rate to
//! the gyroscope's, and iron in the room, whose field each magnetometer reads where it is.

use limbtrack_core::simulate::{simulate, BaseMotion, MagneticDipole, MountWobble, Scenario, SimulationParams};
use limbtrack_core::Model;
use nalgebra::Vector3;

#[test]
fn a_moving_base_adds_its_acceleration_to_every_accelerometer_only() {
    let model = Model::builtin("arm5").unwrap();
    let still = SimulationParams { duration: 2.0, noise: [Some(0.0); 3], ..Default::default() };
    let moving = SimulationParams { base_motion: Some(BaseMotion { amplitude: 0.3, bandwidth: 1.0 }), ..still.clone() };
    let (a, b) = (
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &still).unwrap(),
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &moving).unwrap(),
    );
    assert!(a.base.is_empty() && b.base.len() == 9 * b.t.len());
    let m = 18;
    let mut largest: f64 = 0.0;
    for k in 0..b.t.len() {
        let q: Vec<f64> = b.truth[k * 15..k * 15 + 5].to_vec();
        let base = Vector3::from_column_slice(&b.base[9 * k + 6..9 * k + 9]);
        largest = largest.max(base.amax());
        for s in 0..2 {
            let expected = model.chain.sensor_pose(s, &q).rotation.inverse() * base;
            let row = k * m + 9 * s;
            for i in 0..9 {
                let added = if (3..6).contains(&i) { expected[i - 3] } else { 0.0 };
                let got = b.z[row + i] - a.z[row + i];
                assert!((got - added).abs() < 1e-9, "sample {k}, sensor {s}, row {i}: {got} against {added}");
            }
        }
    }
    assert!(largest > 2.0, "the base should accelerate noticeably: {largest} m/s^2");
}

#[test]
fn a_wobbling_mount_turns_the_readings_and_adds_its_rate_to_the_gyroscope() {
    let model = Model::builtin("arm5").unwrap();
    let pose = Scenario::Static { pose: vec![0.3, 0.5, -0.2, 1.0, 0.4] };
    let still = SimulationParams { duration: 2.0, noise: [Some(0.0); 3], ..Default::default() };
    let wobbling =
        SimulationParams { mount_wobble: Some(MountWobble { amplitude: 0.01, bandwidth: 10.0 }), ..still.clone() };
    let (a, b) = (simulate(&model, &pose, &still).unwrap(), simulate(&model, &pose, &wobbling).unwrap());
    let norm = |z: &[f64], k: usize, row: usize| Vector3::from_column_slice(&z[k * 18 + row..k * 18 + row + 3]).norm();
    let mut rate_sq = 0.0;
    for k in 0..b.t.len() {
        for s in 0..2 {
            let row = 9 * s;
            assert!(norm(&a.z, k, row) < 1e-12, "a still sensor reads no rate");
            rate_sq += norm(&b.z, k, row).powi(2);
            for channel in [3, 6] {
                // A turn keeps each vector's length, and a small one changes its direction a little.
                let (rigid, turned) = (norm(&a.z, k, row + channel), norm(&b.z, k, row + channel));
                assert!((rigid - turned).abs() < 1e-9 * rigid, "sample {k}, sensor {s}, channel {channel}");
                let (u, v) = (
                    Vector3::from_column_slice(&a.z[k * 18 + row + channel..k * 18 + row + channel + 3]),
                    Vector3::from_column_slice(&b.z[k * 18 + row + channel..k * 18 + row + channel + 3]),
                );
                assert!(u.angle(&v) < 0.03, "sample {k}: turned by {} rad", u.angle(&v));
            }
        }
    }
    let rms = (rate_sq / (2 * b.t.len()) as f64).sqrt();
    assert!((0.15..1.0).contains(&rms), "wobble rate {rms} rad/s RMS");
}

/// A dipole's field is the textbook one: along its moment 2 m / r^3, across it -m / r^3,
/// and in general (3 (m . u) u - m) / r^3.
#[test]
fn a_dipoles_field_is_twice_as_strong_along_its_moment_as_across_it() {
    let dipole = MagneticDipole { position: Vector3::new(1.0, 2.0, 3.0), moment: Vector3::new(0.0, 0.0, 0.5) };
    let along = dipole.field_at(&Vector3::new(1.0, 2.0, 5.0));
    let across = dipole.field_at(&Vector3::new(3.0, 2.0, 3.0));
    assert!((along - Vector3::new(0.0, 0.0, 2.0 * 0.5 / 8.0)).norm() < 1e-15, "{along}");
    assert!((across - Vector3::new(0.0, 0.0, -0.5 / 8.0)).norm() < 1e-15, "{across}");
}

/// Iron in the room adds to each magnetometer the dipole's field at the sensor's position, in
/// the sensor's frame, and to no other channel; a moving base carries the sensors through it.
#[test]
fn each_magnetometer_reads_the_dipoles_field_where_it_is() {
    let model = Model::builtin("arm5").unwrap();
    let dipole = MagneticDipole { position: Vector3::new(0.2, 0.5, -0.3), moment: Vector3::new(0.02, -0.01, 0.03) };
    let clean = SimulationParams {
        duration: 2.0,
        noise: [Some(0.0); 3],
        base_motion: Some(BaseMotion { amplitude: 0.2, bandwidth: 1.0 }),
        ..Default::default()
    };
    let near = SimulationParams { magnetic_dipoles: vec![dipole.clone()], ..clean.clone() };
    let (a, b) = (
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &clean).unwrap(),
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &near).unwrap(),
    );
    let m = 18;
    let mut spread = (f64::INFINITY, 0.0_f64);
    for k in 0..b.t.len() {
        let q: Vec<f64> = b.truth[k * 15..k * 15 + 5].to_vec();
        let carried = Vector3::from_column_slice(&b.base[9 * k..9 * k + 3]);
        for s in 0..2 {
            let pose = model.chain.sensor_pose(s, &q);
            let field = dipole.field_at(&(pose.translation.vector + carried));
            let expected = pose.rotation.inverse() * field;
            spread = (spread.0.min(field.norm()), spread.1.max(field.norm()));
            for i in 0..9 {
                let added = if i >= 6 { expected[i - 6] } else { 0.0 };
                let got = b.z[k * m + 9 * s + i] - a.z[k * m + 9 * s + i];
                assert!((got - added).abs() < 1e-12, "sample {k}, sensor {s}, row {i}: {got} against {added}");
            }
        }
    }
    assert!(spread.1 > 1.5 * spread.0, "the field should change as the sensors move: {spread:?}");
}
