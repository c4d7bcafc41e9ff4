//! Magnetometers read as headings ([`limbtrack_core::estimators::heading`]): a burst of
//! magnetic disturbance, which read as a field vector tilts and turns the arm by degrees, is
//! detected by its strength and dip and left out, for every estimator; on an undisturbed
//! recording the heading reading costs little.

mod common;
use common::q_rmse_deg;
use limbtrack_core::estimators::heading::DEFAULT_FIELD_TIME_CONSTANT;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, MagDisturbance, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Magnetometer, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use nalgebra::Vector3;
use std::sync::Arc;

const ESTIMATORS: [&str; 4] = ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"];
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
