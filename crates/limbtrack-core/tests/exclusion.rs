//! A channel left out of an update, because its reading is missing or the gate rejects it,
//! must count exactly as a channel that is not there. The reference is independent of the
//! gating code: a model built without that channel, fed the recording without its columns,
//! or (for a gyroscope, whose removal would also remove the sensor's bias state, for an
//! accelerometer on a free base, whose removal would take the base's translation out of the
//! sensor's message, and for the gate) the full model with that channel's noise at 1e6 (the
//! largest the settings take): a message's unscented transform spreads its sigma points by
//! the square root of its dimension, so a message over fewer blocks is linearized otherwise.
//! Every estimator, with and without bias states, in both linearization forms, on a fixed
//! and on a free base.

use crate::common::ESTIMATORS;
use limbtrack_core::estimators::gating::Gating;
use limbtrack_core::estimators::process::DEFAULT_BASE;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use nalgebra::DVector;
use std::sync::Arc;

const WALK_PSD: f64 = 1e-6;
/// Standard deviation that makes a channel's evidence negligible at the test's tolerance.
const IGNORED: f64 = 1e6;
const TOLERANCE: f64 = 1e-9;

#[derive(Clone, Copy, Debug)]
struct Setting {
    bias: bool,
    linearization_error: bool,
    free_base: bool,
}

const SETTINGS: [Setting; 8] = {
    let mut all = [Setting { bias: false, linearization_error: false, free_base: false }; 8];
    let mut k = 0;
    while k < 8 {
        all[k] = Setting { bias: k & 1 != 0, linearization_error: k & 2 == 0, free_base: k & 4 != 0 };
        k += 1;
    }
    all
};

struct Run {
    mean: Vec<f64>,
    std: Vec<f64>,
    rejected: Vec<bool>,
}

fn arm5() -> Arc<Model> {
    Arc::new(Model::builtin("arm5").unwrap())
}

fn recording(model: &Model) -> Simulation {
    let params = SimulationParams { duration: 3.0, seed: 4, ..Default::default() };
    simulate(model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap()
}

/// The true state at the first sample in the filters' per-joint blocks, so that every run
/// starts from the same state whatever its readings.
fn true_start(sim: &Simulation) -> Init {
    let n = 5;
    Init::State(DVector::from_fn(3 * n, |i, _| sim.truth[(i % 3) * n + i / 3]))
}

#[allow(clippy::too_many_arguments)]
fn track(
    model: &Arc<Model>,
    t: &[f64],
    z: &[f64],
    init: &Init,
    name: &str,
    setting: Setting,
    gating: Option<Gating>,
    noise: Option<(usize, std::ops::Range<usize>, f64)>,
) -> Run {
    let mut params = FilterParams::from_model(model);
    params.linearization_error = setting.linearization_error;
    params.gating = gating;
    if setting.bias {
        params.walk_psd = vec![WALK_PSD; model.chain.sensors.len()];
    }
    params.base = setting.free_base.then_some(DEFAULT_BASE);
    if let Some((s, rows, std)) = noise {
        params.measurement_std[s].rows_mut(rows.start, rows.len()).fill(std);
    }
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, init.clone(), None).unwrap();
    tracker.set_skip_missing(true);
    let m = model.chain.measurement_dim();
    let n = t.len();
    let (mut mean, mut std, mut rejected) = (vec![0.0; n * 15], vec![0.0; n * 15], vec![false; n * m / 3]);
    let out =
        Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: Some(&mut rejected), bias: None, base: None };
    tracker.run(t, z, Some(out)).unwrap_or_else(|e| panic!("{name} {setting:?}: {e}"));
    Run { mean, std, rejected }
}

fn assert_same(what: &str, run: &Run, reference: &Run) {
    let differs = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let (dm, ds) = (differs(&run.mean, &reference.mean), differs(&run.std, &reference.std));
    assert!(dm < TOLERANCE && ds < TOLERANCE, "{what}: mean differs by {dm:e}, std by {ds:e}");
}

/// The model without one channel of one sensor, and the recording without its columns.
fn without(model: &Model, sim: &Simulation, sensor: usize, channel: &str) -> (Arc<Model>, Vec<f64>) {
    let mut spec = model.spec.clone();
    spec.sensors[sensor].channels =
        Some(["gyr", "acc", "mag"].iter().filter(|c| **c != channel).map(|c| c.to_string()).collect());
    let reduced = Model::from_spec(spec).unwrap();
    let columns = model.measurement_columns();
    let keep: Vec<usize> =
        reduced.measurement_columns().iter().map(|c| columns.iter().position(|k| k == c).unwrap()).collect();
    let m = columns.len();
    let z = sim.z.chunks_exact(m).flat_map(|row| keep.iter().map(move |&k| row[k])).collect();
    (Arc::new(reduced), z)
}

/// Rows of the full recording of one channel, and its range within the sensor's reading.
fn rows(model: &Model, sensor: usize, channel: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let offset: usize = model.chain.sensors[..sensor].iter().map(|s| s.dim()).sum();
    (offset + 3 * channel..offset + 3 * channel + 3, 3 * channel..3 * channel + 3)
}

fn blank(z: &[f64], m: usize, columns: std::ops::Range<usize>) -> Vec<f64> {
    let mut z = z.to_vec();
    for row in z.chunks_exact_mut(m) {
        row[columns.clone()].fill(f64::NAN);
    }
    z
}

#[test]
fn a_missing_accelerometer_or_magnetometer_counts_as_a_channel_the_model_lacks() {
    let model = arm5();
    let sim = recording(&model);
    let init = true_start(&sim);
    let m = model.chain.measurement_dim();
    // The upper arm's accelerometer (sensor S1, over the shoulder only) and the forearm's
    // magnetometer (S2, over every joint).
    for (sensor, channel, name) in [(0, 1, "acc"), (1, 2, "mag")] {
        let (reduced, z_reduced) = without(&model, &sim, sensor, name);
        let z_missing = blank(&sim.z, m, rows(&model, sensor, channel).0);
        for estimator in ESTIMATORS {
            for setting in SETTINGS {
                let missing = track(&model, &sim.t, &z_missing, &init, estimator, setting, None, None);
                let reference = if setting.free_base && name == "acc" {
                    let noise = Some((sensor, rows(&model, sensor, channel).1, IGNORED));
                    track(&model, &sim.t, &sim.z, &init, estimator, setting, None, noise)
                } else {
                    track(&reduced, &sim.t, &z_reduced, &init, estimator, setting, None, None)
                };
                let what = format!("{estimator} {setting:?}, {} {name} missing", model.chain.sensors[sensor].name);
                assert_same(&what, &missing, &reference);
            }
        }
    }
}

#[test]
fn a_missing_gyroscope_counts_as_one_without_weight() {
    let model = arm5();
    let sim = recording(&model);
    let init = true_start(&sim);
    let m = model.chain.measurement_dim();
    for sensor in [0, 1] {
        let (full_rows, own_rows) = rows(&model, sensor, 0);
        let z_missing = blank(&sim.z, m, full_rows);
        for estimator in ESTIMATORS {
            for setting in SETTINGS {
                let missing = track(&model, &sim.t, &z_missing, &init, estimator, setting, None, None);
                let noise = Some((sensor, own_rows.clone(), IGNORED));
                let reference = track(&model, &sim.t, &sim.z, &init, estimator, setting, None, noise);
                let what = format!("{estimator} {setting:?}, {} gyr missing", model.chain.sensors[sensor].name);
                assert_same(&what, &missing, &reference);
            }
        }
    }
}

#[test]
fn a_channel_the_gate_rejects_counts_as_one_without_weight() {
    let model = arm5();
    let mut sim = recording(&model);
    let init = true_start(&sim);
    let m = model.chain.measurement_dim();
    // A magnet fixed to each sensor in turn: its magnetometer reads a constant field five times
    // the earth's, which no posture explains, so the gate, closed from the first sample,
    // rejects it every time.
    let gate = Gating::with_probability(0.9999, 0.0).unwrap();
    for sensor in [0, 1] {
        let (full_rows, own_rows) = rows(&model, sensor, 2);
        let mut z = sim.z.clone();
        for row in z.chunks_exact_mut(m) {
            row[full_rows.clone()].copy_from_slice(&[3.0, -3.0, 3.0]);
        }
        std::mem::swap(&mut sim.z, &mut z);
        for estimator in ESTIMATORS {
            for setting in SETTINGS {
                let gated = track(&model, &sim.t, &sim.z, &init, estimator, setting, Some(gate), None);
                let channel = full_rows.start / 3;
                let count = gated.rejected.chunks_exact(m / 3).filter(|r| r[channel]).count();
                assert_eq!(count, sim.t.len(), "{estimator} {setting:?}: the magnet passed the gate");
                let noise = Some((sensor, own_rows.clone(), IGNORED));
                let reference = track(&model, &sim.t, &sim.z, &init, estimator, setting, Some(gate), noise);
                let what = format!("{estimator} {setting:?}, {} mag rejected", model.chain.sensors[sensor].name);
                assert_same(&what, &gated, &reference);
            }
        }
        std::mem::swap(&mut sim.z, &mut z);
    }
}
