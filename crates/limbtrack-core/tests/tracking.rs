//! End-to-end accuracy on simulated arm5 recordings, for every estimator.

use crate::common::ESTIMATORS;
use limbtrack_core::estimators::{Algorithm, ALGORITHMS};
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

fn arm5() -> Arc<Model> {
    Arc::new(Model::builtin("arm5").unwrap())
}

/// Per-joint RMSE of q [deg] over the samples at or after `skip` seconds.
fn q_rmse_deg(sim: &Simulation, mean: &[f64], n: usize, skip: f64) -> Vec<f64> {
    let width = 3 * n;
    let rows: Vec<usize> = (0..sim.t.len()).filter(|&k| sim.t[k] >= skip).collect();
    (0..n)
        .map(|j| {
            let sum: f64 = rows.iter().map(|&k| (mean[k * width + j] - sim.truth[k * width + j]).powi(2)).sum();
            (sum / rows.len() as f64).sqrt().to_degrees()
        })
        .collect()
}

fn track(model: &Arc<Model>, sim: &Simulation, name: &str, init: Init) -> Vec<f64> {
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, FilterParams::from_model(model), init, None).unwrap();
    let width = 3 * model.chain.n_joints();
    let (mut mean, mut std) = (vec![0.0; sim.t.len() * width], vec![0.0; sim.t.len() * width]);
    tracker
        .run(
            &sim.t,
            &sim.z,
            Some(Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None }),
        )
        .unwrap();
    assert!(mean.iter().chain(&std).all(|v| v.is_finite()));
    mean
}

fn true_initial_state(sim: &Simulation, n: usize) -> Init {
    let mut x = nalgebra::DVector::zeros(3 * n);
    for j in 0..n {
        for d in 0..3 {
            x[3 * j + d] = sim.truth[d * n + j];
        }
    }
    Init::State(x)
}

fn noise_free() -> SimulationParams {
    SimulationParams { duration: 20.0, noise: [Some(0.0); 3], ..Default::default() }
}

#[test]
fn noise_free_paper_from_the_true_state_is_tracked_within_half_a_degree() {
    let model = arm5();
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &noise_free()).unwrap();
    for name in ESTIMATORS {
        let rmse = q_rmse_deg(&sim, &track(&model, &sim, name, true_initial_state(&sim, 5)), 5, 0.0);
        assert!(rmse.iter().all(|&e| e < 0.5), "{name}: q RMSE per joint {rmse:?} deg");
    }
}

#[test]
fn from_zero_every_estimator_converges() {
    let model = arm5();
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &noise_free()).unwrap();
    for name in ESTIMATORS {
        let rmse = q_rmse_deg(&sim, &track(&model, &sim, name, Init::Zero), 5, 10.0);
        assert!(rmse.iter().all(|&e| e < 0.5), "{name}: q RMSE after 10 s per joint {rmse:?} deg");
    }
}

#[test]
fn noisy_recordings_are_tracked_within_0_15_degrees() {
    let model = arm5();
    let scenarios = [Scenario::Paper { gamma: 0.5 }, Scenario::Functional, Scenario::Random { bandwidth: 0.5 }];
    for (k, scenario) in scenarios.iter().enumerate() {
        // MPU9150-like noise (the arm5 defaults): gyr 0.01 rad/s, acc 0.05 m/s^2, mag 0.01.
        let params = SimulationParams { duration: 30.0, seed: 100 + k as u64, ..Default::default() };
        let sim = simulate(&model, scenario, &params).unwrap();
        for name in ESTIMATORS {
            let rmse = q_rmse_deg(&sim, &track(&model, &sim, name, Init::FromSamples { window: 0.1 }), 5, 5.0);
            let mean = rmse.iter().sum::<f64>() / 5.0;
            assert!(mean < 0.15, "{scenario:?}, {name}: mean q RMSE {mean:.4} deg (per joint {rmse:?})");
        }
    }
}

#[test]
fn irregular_sampling_uses_the_recorded_time_steps() {
    let model = arm5();
    let params = SimulationParams { duration: 20.0, time_jitter: 0.4, seed: 5, ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    let rmse = q_rmse_deg(&sim, &track(&model, &sim, "s2s1", Init::FromSamples { window: 0.1 }), 5, 5.0);
    assert!(rmse.iter().sum::<f64>() / 5.0 < 0.15, "{rmse:?}");
}

#[test]
fn a_run_split_in_two_equals_one_run() {
    let model = arm5();
    let sim = simulate(
        &model,
        &Scenario::Random { bandwidth: 0.5 },
        &SimulationParams { duration: 4.0, ..Default::default() },
    )
    .unwrap();
    let m = 18;
    for name in ESTIMATORS {
        let make = || {
            let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
            Tracker::new(
                model.clone(),
                algorithm,
                FilterParams::from_model(&model),
                Init::FromSamples { window: 0.0 },
                None,
            )
            .unwrap()
        };
        let (mut whole, mut split) = (make(), make());
        whole.run(&sim.t, &sim.z, None).unwrap();
        let cut = 123;
        split.run(&sim.t[..cut], &sim.z[..cut * m], None).unwrap();
        split.run(&sim.t[cut..], &sim.z[cut * m..], None).unwrap();
        assert_eq!(whole.state(), split.state(), "{name}");
    }
}

#[test]
fn bad_samples_are_reported_with_their_index() {
    let model = arm5();
    let mut sim = simulate(
        &model,
        &Scenario::Static { pose: vec![0.0; 5] },
        &SimulationParams { duration: 1.0, ..Default::default() },
    )
    .unwrap();
    let make =
        || Tracker::new(model.clone(), Algorithm::Ukf, FilterParams::from_model(&model), Init::Zero, None).unwrap();
    sim.z[40 * 18 + 13] = f64::NAN;
    let message = make().run(&sim.t, &sim.z, None).unwrap_err().to_string();
    assert!(message.contains("sample 40") && message.contains("forearm_acc_y"), "{message}");
    sim.z[40 * 18 + 13] = 0.0;
    sim.t[70] = sim.t[69];
    let message = make().run(&sim.t, &sim.z, None).unwrap_err().to_string();
    assert!(message.contains("sample 70") && message.contains("increase strictly"), "{message}");
}

#[test]
fn algorithm_names_build_the_documented_schedules() {
    let model = arm5();
    let schedule = |name: &str| match Algorithm::named(name, &model.chain, None, None).unwrap() {
        Algorithm::MessagePassing(s) => s.sensors,
        Algorithm::Ukf => vec![],
    };
    // Sensor 1 is the forearm (S2), sensor 0 the upper arm (S1).
    assert_eq!(schedule("s2s1"), vec![1, 0]);
    assert_eq!(schedule("s2s1s2"), vec![1, 0, 1]);
    let custom = vec!["upperarm".to_string(), "forearm".to_string()];
    assert!(matches!(
        Algorithm::named("schedule", &model.chain, Some(&custom), None).unwrap(),
        Algorithm::MessagePassing(s) if s.sensors == vec![0, 1]
    ));
    let wrong = vec!["wrist".to_string()];
    let message = Algorithm::named("schedule", &model.chain, Some(&wrong), None).unwrap_err().to_string();
    assert!(message.contains("'wrist'") && message.contains("upperarm, forearm"), "{message}");
    assert!(Algorithm::named("ekf", &model.chain, None, None)
        .unwrap_err()
        .to_string()
        .contains(&ALGORITHMS.join(", ")));
}
