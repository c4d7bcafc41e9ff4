//! Magnetometers read as headings ([`limbtrack_core::estimators::heading`]): a burst of
//! magnetic disturbance, which read as a field vector tilts and turns the arm by degrees, is
//! detected by its strength and dip and left out, for every estimator; on an undisturbed
//! recording the heading reading costs little; a heading is one measurement.

use crate::common::{q_rmse_deg, ESTIMATORS};
use limbtrack_core::estimators::heading::{MagnetometerHeading, DEFAULT_FIELD_TIME_CONSTANT, NEW_FIELD_TIME};
use limbtrack_core::estimators::{Algorithm, Filter};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::imu::ImuGraph;
use limbtrack_core::simulate::{simulate, MagDisturbance, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Magnetometer, Outputs, Tracker};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use nalgebra::{DMatrix, DVector, Vector3};
use std::sync::Arc;

const HEADING: Magnetometer = Magnetometer::Heading { field_time_constant: DEFAULT_FIELD_TIME_CONSTANT };
/// The forearm magnetometer's channel.
const FOREARM_MAG: usize = 5;

fn track(model: &Arc<Model>, sim: &Simulation, name: &str, mode: Magnetometer, bias: bool) -> (Vec<f64>, Vec<bool>) {
    let mut params = FilterParams::from_model(model);
    if bias {
        params.walk_psd = vec![1e-8; 2];
    }
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    tracker.set_magnetometer(mode).unwrap();
    let n = sim.t.len();
    let (mut mean, mut std, mut rejected) = (vec![0.0; n * 15], vec![0.0; n * 15], vec![false; n * 6]);
    let out =
        Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: Some(&mut rejected), bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap();
    (mean, rejected)
}

fn paper(disturbances: Vec<MagDisturbance>) -> (Arc<Model>, Simulation) {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params = SimulationParams { duration: 20.0, seed: 3, mag_disturbances: disturbances, ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    (model, sim)
}

#[test]
fn a_disturbance_burst_is_detected_and_cannot_move_the_arm() {
    let burst = MagDisturbance { sensor: 1, start: 8.0, end: 12.0, field: Vector3::new(0.5, -0.3, 0.4) };
    let (model, sim) = paper(vec![burst.clone()]);
    let during: Vec<usize> = (0..sim.t.len()).filter(|&k| (burst.start..burst.end).contains(&sim.t[k])).collect();
    for name in ESTIMATORS {
        for bias in [false, true] {
            let (vector, _) = track(&model, &sim, name, Magnetometer::Vector, bias);
            let (heading, rejected) = track(&model, &sim, name, HEADING, bias);
            let (e_vector, e_heading) = (q_rmse_deg(&sim, &vector, 5.0), q_rmse_deg(&sim, &heading, 5.0));
            assert!(
                e_vector > 2.0,
                "{name}, bias {bias}: the burst should matter read as a vector ({e_vector:.2} deg)"
            );
            assert!(e_heading < 0.5, "{name}, bias {bias}: {e_heading:.3} deg with headings");
            let flagged = during.iter().filter(|&&k| rejected[k * 6 + FOREARM_MAG]).count();
            assert!(flagged as f64 > 0.95 * during.len() as f64, "{name}: {flagged} of {} flagged", during.len());
        }
    }
}

#[test]
fn undisturbed_headings_cost_little() {
    let (model, sim) = paper(Vec::new());
    for name in ESTIMATORS {
        let (vector, _) = track(&model, &sim, name, Magnetometer::Vector, false);
        let (heading, rejected) = track(&model, &sim, name, HEADING, false);
        let (e_vector, e_heading) = (q_rmse_deg(&sim, &vector, 5.0), q_rmse_deg(&sim, &heading, 5.0));
        assert!(e_heading < 2.0 * e_vector + 0.1, "{name}: {e_heading:.3} deg against {e_vector:.3} as vectors");
        let flagged = rejected.iter().filter(|&&r| r).count();
        assert!(flagged < sim.t.len() / 100, "{name}: {flagged} undisturbed readings taken for disturbances");
    }
}

/// A magnetometer read as a heading is one measurement: alone in an update, it shrinks the
/// covariance in one direction only, in the UKF and in message passing that counts each
/// reading once. Rebuilt as a 3-axis reading at the predicted inclination, with the 3-axis
/// noise, it shrank it in two, the second nearly as much as the first, though no reading
/// told of it.
#[test]
fn a_heading_is_one_measurement() {
    let (model, sim) = paper(Vec::new());
    let chain = &model.chain;
    let (n, m) = (chain.n_joints(), chain.measurement_dim());
    let params = FilterParams::from_model(&model);
    let graph = Arc::new(ImuGraph::new(chain.clone(), false, false));
    let z = &sim.z[..m];
    // Off the truth by 2 degrees in every joint, in per-joint blocks [q, dq, ddq].
    let truth = |i: usize| sim.truth[n * (i % 3) + i / 3];
    let mean = DVector::from_fn(3 * n, |i, _| truth(i) + if i % 3 == 0 { 2f64.to_radians() } else { 0.0 });
    let prior = Moment::new(mean, DMatrix::from_diagonal(&DVector::from_fn(3 * n, |i, _| [0.1, 1.0, 5.0][i % 3])));
    let mut heading = MagnetometerHeading::new(chain, &params.measurement_std, DEFAULT_FIELD_TIME_CONSTANT);
    let q: Vec<f64> = (0..n).map(|j| truth(3 * j)).collect();
    let mut fields = heading.fresh();
    heading.set_references(&mut fields, chain, &q, z, 1);
    let mut read = vec![0.0; m];
    heading.readings(&fields, chain, &prior, z, &mut read, true);
    for (c, rows) in read.chunks_exact_mut(3).enumerate() {
        if c != FOREARM_MAG {
            rows.fill(f64::NAN);
        }
    }
    // Sent twice and added, the forearm's reading is counted twice, linearized at two points.
    let forms = [("ukf", true), ("s2s1", true), ("s2s1", false), ("s2s1s2-replace", true)];
    for (name, linearization_error) in forms {
        let algorithm = Algorithm::named(name, chain, None, None).unwrap();
        let params = FilterParams { linearization_error, ..params.clone() };
        let mut filter = Filter::new(graph.clone(), algorithm, params).unwrap();
        let mut run = filter.start(prior.clone()).unwrap();
        filter.advance(&mut run, 0.0).unwrap();
        filter.correct_with_headings(&mut run, &read, heading.axes()).unwrap();
        let shrunk = (&prior.cov - &run.moment.cov).symmetric_eigenvalues();
        let mut shrunk: Vec<f64> = shrunk.iter().map(|v| v.abs()).collect();
        shrunk.sort_by(|a, b| b.total_cmp(a));
        let name = format!("{name}, linearization error {linearization_error}");
        assert!(shrunk[0] > 1e-6, "{name}: the heading told nothing ({:.3e})", shrunk[0]);
        let (first, second) = (shrunk[0], shrunk[1]);
        assert!(second < 1e-9 * first, "{name}: shrunk in two directions, {first:.3e} and {second:.3e}");
    }
}

/// Time-averaged q NEES per degree of freedom of one heading-mode run of arm5 (paper motion,
/// `seconds` long), from a fitted start or from the true one, after the first 2 s.
fn heading_nees(name: &str, seed: u64, given: bool, seconds: f64) -> f64 {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params = SimulationParams { duration: seconds, seed, ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let init = if given {
        Init::State(DVector::from_fn(15, |i, _| sim.truth[(i % 3) * 5 + i / 3]))
    } else {
        Init::FromSamples { window: 0.1 }
    };
    let mut tracker = Tracker::new(model.clone(), algorithm, FilterParams::from_model(&model), init, None).unwrap();
    tracker.set_magnetometer(HEADING).unwrap();
    let n = sim.t.len();
    let (mut mean, mut std, mut cov) = (vec![0.0; n * 15], vec![0.0; n * 15], vec![0.0; n * 225]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: Some(&mut cov), rejected: None, bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap();
    let rows: Vec<usize> = (0..n).filter(|&k| sim.t[k] >= 2.0).collect();
    let total: f64 = rows
        .iter()
        .map(|&k| {
            let p = DMatrix::from_fn(5, 5, |r, c| cov[k * 225 + r * 15 + c]);
            let e = DVector::from_fn(5, |j, _| mean[k * 15 + j] - sim.truth[k * 15 + j]);
            (e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)]
        })
        .sum();
    total / (5 * rows.len()) as f64
}

/// Read as headings, the magnetometers' reported q covariance follows the real error, from a
/// fitted start and from the true one: each sensor's reference is measured at the start, and
/// its error, which no later reading tells, turns the whole arm (arm5, paper motion, seeds 3
/// to 9, 30 s, the estimators that count each reading once). The band is that of one
/// sample's average over the 7 runs, chi2.ppf([0.025, 0.975], 35) / 35 per degree of freedom;
/// a time average is narrower still. From the true start it was 42 before the references'
/// spread was reported.
#[test]
fn heading_mode_nees_is_in_its_band() {
    for name in ["ukf", "s2s1", "s2s1s2-replace"] {
        for given in [false, true] {
            let nees: Vec<f64> = (3..10).map(|seed| heading_nees(name, seed, given, 30.0)).collect();
            let average = nees.iter().sum::<f64>() / nees.len() as f64;
            println!("{name}, given start {given}: q NEES per dof {average:.2} ({nees:.2?})");
            let band = 0.588..1.520;
            assert!(band.contains(&average), "{name}, given start {given}: {average:.2} ({nees:.2?})");
        }
    }
}

/// A field that stays other than the reference (the forearm's, from 10 s to the end: a new
/// room, or iron put down beside it) is refused while it could still be a passing magnet, then,
/// its readings having agreed on it for `NEW_FIELD_TIME`, becomes the forearm's reference and
/// is read again; the arm does not move with it, for every estimator.
#[test]
fn a_field_that_stays_becomes_the_reference() {
    let change = MagDisturbance { sensor: 1, start: 10.0, end: 1e9, field: Vector3::new(0.5, -0.3, 0.4) };
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params = SimulationParams { duration: 45.0, seed: 3, mag_disturbances: vec![change], ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    let flagged = |rejected: &[bool], from: f64, to: f64| {
        let rows: Vec<usize> = (0..sim.t.len()).filter(|&k| (from..to).contains(&sim.t[k])).collect();
        rows.iter().filter(|&&k| rejected[k * 6 + FOREARM_MAG]).count() as f64 / rows.len() as f64
    };
    let new_field = 10.0 + NEW_FIELD_TIME;
    for name in ESTIMATORS {
        let (mean, rejected) = track(&model, &sim, name, HEADING, false);
        let (waiting, after) = (flagged(&rejected, 10.5, new_field - 0.5), flagged(&rejected, new_field + 1.0, 45.0));
        assert!(waiting > 0.95, "{name}: {:.1} % refused before the new field is taken", 100.0 * waiting);
        assert!(after < 0.05, "{name}: {:.1} % still refused after", 100.0 * after);
        let error = q_rmse_deg(&sim, &mean, 5.0);
        assert!(error < 0.5, "{name}: {error:.3} deg");
    }
}
