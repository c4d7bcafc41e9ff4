//! Gating and missing readings: a disturbed or missing channel is left out and reported.

use crate::common::q_rmse_deg;
use limbtrack_core::estimators::gating::Gating;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

const M: usize = 18;
const CHANNELS: usize = 6;
/// Forearm magnetometer: sensor 1, third channel.
const FOREARM_MAG: usize = 5;

fn run(
    model: &Arc<Model>,
    sim: &Simulation,
    name: &str,
    gating: Option<Gating>,
    skip_missing: bool,
    bias: bool,
) -> (Vec<f64>, Vec<bool>) {
    let mut params = FilterParams::from_model(model);
    params.gating = gating;
    if bias {
        // The front ends' default: a bias state per gyroscope.
        params.walk_psd = vec![1e-8; 2];
    }
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    tracker.set_skip_missing(skip_missing);
    let n = sim.t.len();
    let (mut mean, mut std, mut rejected) = (vec![0.0; n * 15], vec![0.0; n * 15], vec![false; n * CHANNELS]);
    let out =
        Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: Some(&mut rejected), bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap();
    (mean, rejected)
}

fn paper(seconds: f64) -> (Arc<Model>, Simulation) {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = simulate(
        &model,
        &Scenario::Paper { gamma: 0.5 },
        &SimulationParams { duration: seconds, seed: 9, ..Default::default() },
    )
    .unwrap();
    (model, sim)
}

#[test]
fn a_magnetic_disturbance_is_rejected_and_reported() {
    let (model, mut sim) = paper(20.0);
    // A magnet near the forearm sensor from 8 s to 12 s.
    let disturbed: Vec<usize> = (0..sim.t.len()).filter(|&k| (8.0..12.0).contains(&sim.t[k])).collect();
    for &k in &disturbed {
        sim.z[k * M + 15] += 0.6;
        sim.z[k * M + 16] -= 0.4;
    }
    let gate = Gating::with_probability(0.9999, 1.0).unwrap();
    for name in ["ukf", "s2s1", "s2s1s2"] {
        let (ungated, _) = run(&model, &sim, name, None, false, false);
        let (gated, rejected) = run(&model, &sim, name, Some(gate), false, false);
        let (e_ungated, e_gated) = (q_rmse_deg(&sim, &ungated, 5.0), q_rmse_deg(&sim, &gated, 5.0));
        assert!(e_gated < 0.15, "{name}: gated q RMSE {e_gated:.3} deg");
        assert!(
            e_ungated > 3.0 * e_gated,
            "{name}: the disturbance should matter without the gate ({e_ungated:.3} deg)"
        );
        let flagged = disturbed.iter().filter(|&&k| rejected[k * CHANNELS + FOREARM_MAG]).count();
        assert!(
            flagged as f64 > 0.95 * disturbed.len() as f64,
            "{name}: {flagged} of {} disturbed samples flagged",
            disturbed.len()
        );
        let elsewhere =
            (0..sim.t.len()).filter(|k| !disturbed.contains(k) && rejected[k * CHANNELS + FOREARM_MAG]).count();
        assert!(elsewhere < sim.t.len() / 100, "{name}: {elsewhere} undisturbed samples rejected");
    }
}

#[test]
fn missing_readings_are_skipped_when_asked() {
    let (model, mut sim) = paper(10.0);
    let missing: Vec<usize> = (300..340).collect();
    for &k in &missing {
        sim.z[k * M + 3] = f64::NAN; // upper-arm accelerometer
    }
    for name in ["ukf", "s2s1s2-replace"] {
        let (mean, rejected) = run(&model, &sim, name, None, true, false);
        assert!(mean.iter().all(|v| v.is_finite()));
        assert!(missing.iter().all(|&k| rejected[k * CHANNELS + 1]), "{name}: missing channel not reported");
        assert_eq!(
            rejected.iter().filter(|&&r| r).count(),
            missing.len(),
            "{name}: only the missing channel is left out"
        );
        assert!(q_rmse_deg(&sim, &mean, 2.0) < 0.15);
    }
}

/// Knocks on the accelerometers (a spike on 2 % of the samples) are what the gate is for:
/// every estimator, gated, keeps the accuracy it has on the same recording without them, and
/// none diverges when a channel is rejected.
#[test]
fn every_estimator_gated_keeps_its_accuracy_through_rejections() {
    let (model, clean) = paper(20.0);
    let mut knocked = clean.clone();
    let mut rng = 0x2545_f491_4f6c_dd1d_u64;
    let mut spikes = 0;
    for k in 100..knocked.t.len() {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        if rng % 50 == 0 {
            let row = if rng % 100 == 0 { 3 } else { 12 }; // the upper arm's or the forearm's acc
            knocked.z[k * M + row] += 4.0;
            spikes += 1;
        }
    }
    assert!(spikes > 20, "{spikes} spikes");
    let gate = Gating::with_probability(0.9999, 1.0).unwrap();
    for (name, bias) in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"].iter().flat_map(|n| [(*n, false), (*n, true)]) {
        let (reference, _) = run(&model, &clean, name, None, false, bias);
        let (gated, rejected) = run(&model, &knocked, name, Some(gate), false, bias);
        let (e_clean, e_gated) = (q_rmse_deg(&clean, &reference, 5.0), q_rmse_deg(&clean, &gated, 5.0));
        assert!(rejected.iter().filter(|&&r| r).count() >= spikes / 2, "{name}: the spikes passed");
        assert!(
            e_gated < 1.2 * e_clean + 0.01,
            "{name}, bias {bias}: {e_gated:.4} deg gated against {e_clean:.4} deg clean"
        );
    }
}
