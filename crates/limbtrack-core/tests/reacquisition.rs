//! Pauses and dropouts. After a gap in the time stamps longer than the process model can
//! bridge, or a dropout of the sensors that see some joints, the prediction knows those joints
//! less than a fresh fit of the posture would: the tracker re-fits them from the next sample,
//! reports it, and is back to its normal accuracy soon after. While a dropout lasts the
//! reported spread grows with the real error.

use crate::common::ESTIMATORS;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Reacquisition, Tracker};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use std::sync::Arc;

struct Run {
    mean: Vec<f64>,
    std: Vec<f64>,
    reacquisitions: Vec<Reacquisition>,
}

fn track(model: &Arc<Model>, t: &[f64], z: &[f64], name: &str) -> Run {
    track_from(model, t, z, name, Init::FromSamples { window: 0.1 })
}

fn track_from(model: &Arc<Model>, t: &[f64], z: &[f64], name: &str, init: Init) -> Run {
    let params = FilterParams::from_model(model);
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, init, None).unwrap();
    tracker.set_skip_missing(true);
    let n = t.len();
    let (mut mean, mut std) = (vec![0.0; n * 15], vec![0.0; n * 15]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
    tracker.run(t, z, Some(out)).unwrap();
    Run { mean, std, reacquisitions: tracker.take_reacquisitions() }
}

fn paper(model: &Model, seed: u64) -> Simulation {
    let params = SimulationParams { duration: 14.0, seed, ..Default::default() };
    simulate(model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap()
}

fn angle_error(run: &Run, sim: &Simulation, k: usize, j: usize) -> f64 {
    let d = run.mean[k * 15 + j] - sim.truth[k * 15 + j];
    (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

fn rmse_deg(run: &Run, sim: &Simulation, rows: impl Iterator<Item = usize>) -> f64 {
    let (mut sum, mut count) = (0.0, 0);
    for k in rows {
        for j in 0..5 {
            sum += angle_error(run, sim, k, j).powi(2);
            count += 1;
        }
    }
    (sum / count as f64).sqrt().to_degrees()
}

#[test]
fn after_a_pause_the_posture_is_re_acquired() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 1);
    let resume = 600;
    for pause in [1.0, 5.0] {
        let t: Vec<f64> = sim.t.iter().enumerate().map(|(k, &t)| if k >= resume { t + pause } else { t }).collect();
        for name in ESTIMATORS {
            let run = track(&model, &t, &sim.z, name);
            assert_eq!(run.reacquisitions.len(), 1, "{name}, {pause} s pause: {:?}", run.reacquisitions);
            let r = &run.reacquisitions[0];
            assert_eq!((r.index, r.joints.clone()), (resume, vec![0, 1, 2, 3, 4]), "{name}: {r:?}");
            assert!((r.gap - pause - 0.01).abs() < 1e-9, "{name}: gap {}", r.gap);
            let before = rmse_deg(&run, &sim, 300..resume);
            let after = rmse_deg(&run, &sim, (resume + 200)..sim.t.len());
            assert!(after < 0.15 && before < 0.15, "{name}, {pause} s pause: {before:.3} deg before, {after:.3} after");
        }
    }
}

#[test]
fn during_a_dropout_the_spread_covers_the_error_and_after_it_the_joints_are_re_acquired() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let mut sim = paper(&model, 2);
    let m = model.chain.measurement_dim();
    let forearm = model.chain.measurement_offset(1)..m;
    let dropout = 600..800;
    for k in dropout.clone() {
        sim.z[k * m + forearm.start..k * m + forearm.end].fill(f64::NAN);
    }
    for name in ESTIMATORS {
        let run = track(&model, &sim.t, &sim.z, name);
        let covered = dropout
            .clone()
            .flat_map(|k| (0..5).map(move |j| (k, j)))
            .filter(|&(k, j)| angle_error(&run, &sim, k, j).abs() <= 3.0 * run.std[k * 15 + j])
            .count();
        let share = covered as f64 / (5 * dropout.len()) as f64;
        assert!(share >= 0.9, "{name}: 3 std cover the error on {:.1} % of the dropout", 100.0 * share);
        let joints: Vec<(usize, Vec<usize>)> = run.reacquisitions.iter().map(|r| (r.index, r.joints.clone())).collect();
        assert_eq!(joints, vec![(dropout.end, vec![3, 4])], "{name}: only the forearm's joints, once readings return");
        let after = rmse_deg(&run, &sim, (dropout.end + 200)..sim.t.len());
        assert!(after < 0.15, "{name}: {after:.3} deg after the dropout");
    }
}

/// arm5 read by its gyroscopes and accelerometers alone.
fn without_magnetometers() -> Arc<Model> {
    let mut spec = Model::builtin("arm5").unwrap().spec;
    for sensor in &mut spec.sensors {
        sensor.channels = Some(vec!["gyr".into(), "acc".into()]);
    }
    Arc::new(Model::from_spec(spec).unwrap())
}

/// Share of the samples `rows` whose error in each of the `joints` lies within 3 reported std.
fn covered(run: &Run, sim: &Simulation, rows: std::ops::Range<usize>, joints: std::ops::Range<usize>) -> f64 {
    let total = rows.len() * joints.len();
    let inside = rows
        .flat_map(|k| joints.clone().map(move |j| (k, j)))
        .filter(|&(k, j)| angle_error(run, sim, k, j).abs() <= 3.0 * run.std[k * 15 + j])
        .count();
    inside as f64 / total as f64
}

#[test]
fn a_joint_no_reading_determines_is_not_re_fitted() {
    // Without magnetometers the arm's heading is never observed: the reported spread of the
    // shoulder's angles says so, while no fit knows the heading better than the start did,
    // so nothing is replaced.
    let model = without_magnetometers();
    let sim = paper(&model, 3);
    for name in ESTIMATORS {
        let run = track(&model, &sim.t, &sim.z, name);
        assert!(run.reacquisitions.is_empty(), "{name}: {:?}", run.reacquisitions);
        assert!(run.mean.iter().all(|v| v.is_finite()), "{name}");
        let unknown = (0..sim.t.len()).filter(|&k| (0..3).any(|j| run.std[k * 15 + j] > 0.5)).count();
        assert!(unknown as f64 >= 0.95 * sim.t.len() as f64, "{name}: the heading is reported as known");
    }
}

/// Without magnetometers the estimate's heading is the start's: the shoulder's angles are off
/// by tens of degrees, and their reported spread covers it, from a fitted start (which cannot
/// know the heading) and from a given one (as sure of it as of any angle), on the paper's
/// motion and on random motion; the elbow and the forearm, which the heading does not move,
/// keep their own.
#[test]
fn without_magnetometers_the_reported_spread_covers_the_heading() {
    let model = without_magnetometers();
    let motions = [Scenario::Paper { gamma: 0.5 }, Scenario::Random { bandwidth: 0.5 }];
    for (seed, motion) in [3, 4].into_iter().flat_map(|seed| motions.iter().map(move |m| (seed, m))) {
        let params = SimulationParams { duration: 60.0, seed, ..Default::default() };
        let sim = simulate(&model, motion, &params).unwrap();
        let n = sim.t.len();
        for name in ESTIMATORS {
            let fitted = track(&model, &sim.t, &sim.z, name);
            let share = covered(&fitted, &sim, 0..n, 0..3);
            let elbow = covered(&fitted, &sim, 100..n, 3..5);
            println!("{motion:?}, seed {seed}, {name}: fitted start covered {share:.3}, elbow {elbow:.3}");
            assert!(
                share >= 0.9,
                "{motion:?}, seed {seed}, {name}: 3 std cover the shoulder on {:.1} %",
                100.0 * share
            );
            let truth = nalgebra::DVector::from_fn(15, |i, _| sim.truth[(i % 3) * 5 + i / 3]);
            let given = track_from(&model, &sim.t, &sim.z, name, Init::State(truth));
            let share = covered(&given, &sim, 0..n, 0..3);
            println!("{motion:?}, seed {seed}, {name}: given start covered {share:.3}");
            assert!(share >= 0.9, "{motion:?}, seed {seed}, {name}: from the true start, {:.1} %", 100.0 * share);
        }
    }
}
