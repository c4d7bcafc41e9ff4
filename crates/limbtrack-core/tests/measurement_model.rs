//! The IMU measurement model against independent facts: the reference positions of arm5.md and
//! finite differences of forward-kinematic positions and orientations.

use limbtrack_core::imu::sensor_reading;
use limbtrack_core::kinematics::{Chain, Channel, DhLink, Joint, JointState, Sensor};
use limbtrack_core::simulate::JointTrajectory;
use limbtrack_core::MeasurementModel;
use limbtrack_core::Model;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn wrist(model: &Model, q: [f64; 5]) -> Vector3<f64> {
    model.chain.frame_poses(&q)[5].translation.vector
}

#[test]
fn arm5_reference_postures() {
    let model = Model::builtin("arm5").unwrap();
    let half = std::f64::consts::FRAC_PI_2;
    let cases = [
        ([0.0; 5], [0.55, 0.0, 0.0]),
        ([half, 0.0, 0.0, 0.0, 0.0], [0.0, 0.55, 0.0]),
        ([0.0, 0.0, 0.0, half, 0.0], [0.30, 0.25, 0.0]),
    ];
    for (q, expected) in cases {
        let p = wrist(&model, q);
        assert!((p - Vector3::from(expected)).norm() < 1e-12, "q = {q:?}: wrist at {p:?}, expected {expected:?}");
    }
    // At rest the accelerometer reads +|g| up: [-9.81, 0, 0] once expressed in base frame 0.
    let q = [0.3, -0.2, 0.5, 1.0, -0.4];
    for s in 0..2 {
        let mut out = [0.0; 9];
        let joints = model.chain.depends_on(s);
        sensor_reading(&model.chain, s, |k| JointState { q: q[joints[k]], dq: 0.0, ddq: 0.0 }, &mut out);
        let base_from_sensor = model.chain.sensor_pose(s, &q).rotation;
        let acc_base = base_from_sensor * Vector3::new(out[3], out[4], out[5]);
        let mag_base = base_from_sensor * Vector3::new(out[6], out[7], out[8]);
        assert!((acc_base - Vector3::new(-9.81, 0.0, 0.0)).norm() < 1e-12, "acc at rest: {acc_base:?}");
        assert!((mag_base - Vector3::new(0.848048, 0.529919, 0.0)).norm() < 1e-6, "mag at rest: {mag_base:?}");
        assert_eq!(&out[..3], &[0.0; 3]);
    }
    assert_eq!(model.chain.depends_on(0), &[0, 1, 2]);
    assert_eq!(model.chain.depends_on(1), &[0, 1, 2, 3, 4]);
}

fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5
}

fn random_trajectories(rng: &mut ChaCha8Rng, n: usize) -> Vec<JointTrajectory> {
    (0..n)
        .map(|_| JointTrajectory {
            offset: rng.random_range(-1.0..1.0),
            sinusoids: (0..3)
                .map(|_| {
                    (
                        rng.random_range(0.1..0.6),
                        rng.random_range(0.5..4.0),
                        rng.random_range(0.0..std::f64::consts::TAU),
                    )
                })
                .collect(),
            bumps: Vec::new(),
        })
        .collect()
}

/// Compares h(x) with finite differences of the sensor pose along smooth trajectories.
fn check_against_finite_differences(chain: &Chain, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let trajectories = random_trajectories(&mut rng, chain.n_joints());
    let h = 1e-4;
    let q_at = |t: f64| trajectories.iter().map(|tr| tr.at(t).q).collect::<Vec<_>>();
    let mut worst = [0.0f64; 3];
    for _ in 0..20 {
        let t = rng.random_range(0.0..10.0);
        let states: Vec<JointState> = trajectories.iter().map(|tr| tr.at(t)).collect();
        for (s, sensor) in chain.sensors.iter().enumerate() {
            let joints = chain.depends_on(s);
            let mut out = vec![0.0; sensor.dim()];
            sensor_reading(chain, s, |k| states[joints[k]], &mut out);
            let (before, now, after) = (
                chain.sensor_pose(s, &q_at(t - h)),
                chain.sensor_pose(s, &q_at(t)),
                chain.sensor_pose(s, &q_at(t + h)),
            );
            let r = now.rotation.to_rotation_matrix().into_inner();
            let r_dot = (after.rotation.to_rotation_matrix().into_inner()
                - before.rotation.to_rotation_matrix().into_inner())
                / (2.0 * h);
            let omega_sensor = vee(&(r.transpose() * r_dot));
            let accel_base =
                (after.translation.vector - 2.0 * now.translation.vector + before.translation.vector) / (h * h);
            let specific_force = r.transpose() * (accel_base - chain.gravity_base);
            let field = r.transpose() * chain.field_base;
            for (c, channel) in sensor.channels.iter().enumerate() {
                let got = Vector3::new(out[3 * c], out[3 * c + 1], out[3 * c + 2]);
                let (expected, k) = match channel {
                    Channel::Gyr => (omega_sensor, 0),
                    Channel::Acc => (specific_force, 1),
                    Channel::Mag => (field, 2),
                };
                worst[k] = worst[k].max((got - expected).norm() / (1.0 + expected.norm()));
            }
        }
    }
    assert!(worst[0] < 1e-6, "gyroscope disagrees with d/dt of orientation: {:e}", worst[0]);
    assert!(worst[1] < 1e-5, "accelerometer disagrees with d2/dt2 of position: {:e}", worst[1]);
    assert!(worst[2] < 1e-12, "magnetometer disagrees with rotated field: {:e}", worst[2]);
}

#[test]
fn arm5_readings_match_finite_differences() {
    let model = Model::builtin("arm5").unwrap();
    for seed in 0..5 {
        check_against_finite_differences(&model.chain, seed);
    }
}

/// A random DH tree: a serial trunk with a branch off its second frame, sensors with random
/// positions and mounting rotations on several frames.
fn random_chain(rng: &mut ChaCha8Rng) -> Chain {
    let parents = [0, 1, 2, 3, 2, 5];
    let joints = parents
        .iter()
        .enumerate()
        .map(|(j, &parent)| Joint {
            name: format!("j{j}"),
            label: String::new(),
            link: DhLink::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-3.0..3.0),
                rng.random_range(-0.3..0.3),
                rng.random_range(-3.0..3.0),
            ),
            parent,
            range: None,
        })
        .collect();
    let sensors = [2, 4, 6, 3]
        .iter()
        .enumerate()
        .map(|(s, &frame)| Sensor {
            name: format!("s{s}"),
            frame,
            position: Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            ),
            frame_from_sensor: UnitQuaternion::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
            )
            .to_rotation_matrix()
            .into_inner(),
            channels: Channel::ALL.to_vec(),
        })
        .collect();
    Chain::new(joints, sensors, Vector3::new(0.0, 0.0, -9.81), Vector3::new(0.3, 0.0, -0.5)).unwrap()
}

#[test]
fn random_dh_tree_readings_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for seed in 0..5 {
        let chain = random_chain(&mut rng);
        check_against_finite_differences(&chain, seed);
    }
}

#[test]
fn sensors_depend_exactly_on_their_ancestors() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let chain = random_chain(&mut rng);
    // Branch: joints 4 and 5 hang off frame 2, so frame 6's ancestors skip joints 2 and 3.
    assert_eq!(chain.depends_on(2), &[0, 1, 4, 5]);
    let m = chain.measurement_dim();
    let state: Vec<f64> = (0..18).map(|i| 0.1 * i as f64 - 0.7).collect();
    let mut base = vec![0.0; m];
    chain.predict_all(&state, &mut base, &mut Default::default());
    for j in 0..6 {
        let mut moved = state.clone();
        moved[3 * j] += 0.5;
        moved[3 * j + 1] += 0.5;
        let mut out = vec![0.0; m];
        chain.predict_all(&moved, &mut out, &mut Default::default());
        for s in 0..chain.sensors.len() {
            let offset = chain.measurement_offset(s);
            let changed = out[offset..offset + 9] != base[offset..offset + 9];
            assert_eq!(changed, chain.depends_on(s).contains(&j), "sensor {s}, joint {j}");
        }
    }
}

/// The forward pass reuses the poses of postures it has seen; whatever the sequence of calls
/// (single sensors, all sensors, angles repeated or not, on a branching tree), every reading
/// must equal that of a pass that starts afresh.
#[test]
fn reused_poses_give_the_readings_of_a_fresh_pass() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let chain = random_chain(&mut rng);
    let n = chain.n_joints();
    let m = chain.measurement_dim();
    let mut scratch = Default::default();
    let mut state: Vec<f64> = (0..3 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for call in 0..400 {
        // Change a few entries, angles included, so some poses stay and some do not.
        for _ in 0..rng.random_range(0..3) {
            let i = rng.random_range(0..3 * n);
            state[i] = if rng.random_range(0..2) == 0 { state[i] + 0.3 } else { rng.random_range(-1.0..1.0) };
        }
        if call % 3 == 0 {
            let (mut reused, mut fresh) = (vec![0.0; m], vec![0.0; m]);
            chain.predict_all(&state, &mut reused, &mut scratch);
            chain.predict_all(&state, &mut fresh, &mut Default::default());
            assert_eq!(reused, fresh, "all sensors, call {call}");
        } else {
            let s = rng.random_range(0..chain.sensors.len());
            let sub: Vec<f64> = chain.depends_on(s).iter().flat_map(|&j| state[3 * j..3 * j + 3].to_vec()).collect();
            let dim = chain.sensors[s].dim();
            let (mut reused, mut fresh) = (vec![0.0; dim], vec![0.0; dim]);
            chain.predict(s, &sub, &mut reused, &mut scratch);
            chain.predict(s, &sub, &mut fresh, &mut Default::default());
            assert_eq!(reused, fresh, "sensor {s}, call {call}");
        }
    }
}
