//! Online gyroscope-bias states: with constant biases of about 0.02 rad/s per axis (typical
//! MEMS), every estimator with bias states tracks within 0.3 degrees after 20 s, and the
//! estimated biases converge to the simulated ones.

use crate::common::q_rmse_deg;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, GyroBias, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

/// Random-walk density of the bias states [(rad/s)^2/s]: a slow drift of 1e-3 rad/s per sqrt(s).
const WALK_PSD: f64 = 1e-6;

fn track(model: &Arc<Model>, sim: &Simulation, name: &str, estimate_bias: bool) -> (Vec<f64>, Vec<f64>) {
    let mut params = FilterParams::from_model(model);
    if estimate_bias {
        params.walk_psd = vec![WALK_PSD; 2];
    }
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    let n = sim.t.len();
    let b3 = 3 * tracker.n_biases();
    let (mut mean, mut std, mut bias) = (vec![0.0; n * 15], vec![0.0; n * 15], vec![0.0; n * b3]);
    tracker
        .run(
            &sim.t,
            &sim.z,
            Some(Outputs {
                mean: &mut mean,
                std: &mut std,
                cov: None,
                rejected: None,
                bias: Some(&mut bias),
                base: None,
            }),
        )
        .unwrap();
    (mean, bias)
}

#[test]
fn bias_states_remove_the_error_of_biased_gyroscopes() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params =
        SimulationParams { duration: 40.0, seed: 21, gyr_bias: GyroBias::Random { std: 0.02 }, ..Default::default() };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let (with_bias, bias) = track(&model, &sim, name, true);
        let (without, _) = track(&model, &sim, name, false);
        let (e_with, e_without) = (q_rmse_deg(&sim, &with_bias, 20.0), q_rmse_deg(&sim, &without, 20.0));
        assert!(e_with < 0.3, "{name}: q RMSE with bias states {e_with:.3} deg");
        assert!(e_without > 2.0 * e_with, "{name}: without bias states {e_without:.3} deg");
        let last = &bias[bias.len() - 6..];
        let truth: Vec<f64> = sim.gyr_bias.iter().flatten().copied().collect();
        let worst = last.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 0.002, "{name}: bias estimate {last:?} vs truth {truth:?}");
    }
}
