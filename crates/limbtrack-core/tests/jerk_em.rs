//! The rounds of expectation maximization of the jerk densities (`tracker::estimate_jerk_density`)
//! on a simulated arm5 recording: they converge to densities the M-step gives back, nearer
//! than the default to those of the simulated motion itself; a round over the recording
//! handed over in chunks gives what it gives in one call; with no round or no sample the
//! densities stay as given, and a refused sample stops them at its index.

use limbtrack_core::estimators::process::transition;
use limbtrack_core::estimators::smoother::unit_jerk_information;
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::replay::Ready;
use limbtrack_core::tracker::{estimate_jerk_density, PerJoint, Settings, Tracker, DEFAULT_INIT_WINDOW, MOST_LOG_STEP};
use limbtrack_core::Model;
use nalgebra::Vector3;
use std::sync::Arc;

fn arm5() -> Arc<Model> {
    Arc::new(Model::builtin("arm5").unwrap())
}

fn random_motion(model: &Model, duration: f64, seed: u64) -> Simulation {
    let params = SimulationParams { duration, seed, ..Default::default() };
    simulate(model, &Scenario::Random { bandwidth: 0.5 }, &params).unwrap()
}

/// Without bias states, as the Python tests of the rounds track.
fn settings() -> Settings {
    Settings { gyr_bias_walk: Some(0.0), ..Settings::default() }
}

/// Per joint, the M-step's density were the states known: the mean over steps of
/// w^T Q1^-1 w / 3, w the true state's change less the process's prediction of it.
fn simulated_density(sim: &Simulation, joints: usize) -> Vec<f64> {
    let width = 3 * joints;
    let state = |k: usize, j: usize| {
        let row = &sim.truth[k * width..(k + 1) * width];
        Vector3::new(row[j], row[joints + j], row[2 * joints + j])
    };
    (0..joints)
        .map(|j| {
            let steps = sim.t.len() - 1;
            let energy: f64 = (0..steps)
                .map(|k| {
                    let dt = sim.t[k + 1] - sim.t[k];
                    let w = state(k + 1, j) - transition(dt) * state(k, j);
                    (w.transpose() * unit_jerk_information(dt) * w)[0]
                })
                .sum();
            energy / (3 * steps) as f64
        })
        .collect()
}

#[test]
fn rounds_converge_to_a_fixed_point_of_the_m_step_towards_the_simulated_motions() {
    let model = arm5();
    let sim = random_motion(&model, 20.0, 2);
    let default = Tracker::with_settings(model.clone(), "s2s1", &settings()).unwrap().jerk_density().to_vec();
    let mut done = Vec::new();
    let rounds = 14;
    let found = estimate_jerk_density(model.clone(), "s2s1", &settings(), &sim.t, &sim.z, rounds, |round| {
        done.push(round);
        Ok(())
    })
    .unwrap();
    assert_eq!(done, (1..=rounds).collect::<Vec<_>>());
    // Where the rounds stop, the M-step gives the densities it was given back.
    let given = Settings { process_noise: Some(PerJoint::Each(found.clone())), smooth: Some(true), ..settings() };
    let mut tracker = Tracker::with_settings(model, "s2s1", &given).unwrap();
    let mut ready = Ready::default();
    tracker.run_smoothed(&sim.t, &sim.z, &mut ready).unwrap();
    tracker.finish(&mut ready).unwrap();
    let again = tracker.jerk_density_estimate().unwrap();
    // The readings' noise keeps the fixed point above the motion's own density, which a
    // band-limited motion at 100 Hz makes tiny; the default is further still.
    let truth = simulated_density(&sim, 5);
    for j in 0..5 {
        let m_step = again[j].unwrap();
        assert!((m_step / found[j]).ln().abs() < 1e-3, "joint {j}: {} found, the M-step gives {m_step}", found[j]);
        let (off, was) = ((found[j] / truth[j]).ln(), (default[j] / truth[j]).ln());
        assert!(
            0.0 < off && off < 0.6 * was,
            "joint {j}: {} rad^2/s^5 found, {} simulated, {} by default",
            found[j],
            truth[j],
            default[j]
        );
    }
}

#[test]
fn a_round_over_chunks_gives_what_one_call_gives() {
    let model = arm5();
    let sim = random_motion(&model, 4.0, 3);
    let m = sim.z.len() / sim.t.len();
    let smoothing = Settings { smooth: Some(true), ..settings() };
    // As track() cuts it in Python, the first chunk holds the start's window and one sample
    // more.
    let first = sim.t.iter().filter(|&&t| t <= sim.t[0] + DEFAULT_INIT_WINDOW).count() + 1;
    let mut tracker = Tracker::with_settings(model.clone(), "s2s1s2", &smoothing).unwrap();
    let mut ready = Ready::default();
    tracker.run_smoothed(&sim.t[..first], &sim.z[..first * m], &mut ready).unwrap();
    for (t, z) in sim.t[first..].chunks(37).zip(sim.z[first * m..].chunks(37 * m)) {
        tracker.run_smoothed(t, z, &mut ready).unwrap();
    }
    tracker.finish(&mut ready).unwrap();
    assert_eq!(ready.rows, sim.t.len());
    let given: Vec<f64> = tracker.jerk_density().iter().map(|d| d.ln()).collect();
    let step = tracker.jerk_density_estimate().unwrap();
    let expected: Vec<f64> = given
        .iter()
        .zip(&step)
        .map(|(u, f)| (u + (f.unwrap().ln() - u).clamp(-MOST_LOG_STEP, MOST_LOG_STEP)).exp())
        .collect();
    let once = estimate_jerk_density(model, "s2s1s2", &settings(), &sim.t, &sim.z, 1, |_| Ok(())).unwrap();
    assert_eq!(once, expected);
}

#[test]
fn without_a_round_or_a_sample_the_densities_stay_as_given() {
    let model = arm5();
    let sim = random_motion(&model, 1.0, 4);
    let given = Settings { process_noise: Some(PerJoint::All(7.0)), ..settings() };
    let none = |_| Ok(());
    assert_eq!(estimate_jerk_density(model.clone(), "ukf", &given, &sim.t, &sim.z, 0, none).unwrap(), [7.0; 5]);
    let mut done = 0;
    let empty = estimate_jerk_density(model.clone(), "ukf", &given, &[], &[], 3, |round| {
        done = round;
        Ok(())
    });
    assert_eq!(empty.unwrap(), [7.0; 5]);
    assert_eq!(done, 1, "the first round finds no evidence and ends the rounds");
    let mut t = sim.t.clone();
    t[30] = t[29];
    let stopped = estimate_jerk_density(model, "ukf", &given, &t, &sim.z, 2, none).unwrap_err();
    assert_eq!(stopped.samples_seen, 30, "{:?}", stopped.error);
}
