//! A moving base in the simulator (a hand-held or walking root): every accelerometer reads
//! the base's linear acceleration in its own frame on top of the chain's own motion, and
//! nothing else changes.

use limbtrack_core::simulate::{simulate, BaseMotion, Scenario, SimulationParams};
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
    assert!(a.base_acceleration.is_empty() && b.base_acceleration.len() == 3 * b.t.len());
    let m = 18;
    let mut largest: f64 = 0.0;
    for k in 0..b.t.len() {
        let q: Vec<f64> = b.truth[k * 15..k * 15 + 5].to_vec();
        let base = Vector3::from_column_slice(&b.base_acceleration[3 * k..3 * k + 3]);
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
