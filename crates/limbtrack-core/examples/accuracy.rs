use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::tracker::{Init, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

fn main() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let args: Vec<String> = std::env::args().collect();
    let jerk: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(20.0);
    let scenario = match args.get(2).map(|s| s.as_str()).unwrap_or("paper") {
        "paper" => Scenario::Paper { gamma: 0.5 },
        "functional" => Scenario::Functional,
        "random" => Scenario::Random { bandwidth: 0.5 },
        _ => Scenario::Static { pose: vec![0.3, 0.4, 0.2, 1.0, 0.3] },
    };
    let init = match args.get(3).map(|s| s.as_str()).unwrap_or("samples") {
        "zero" => Init::Zero,
        _ => Init::FromSamples { window: 0.1 },
    };
    let sim = simulate(&model, &scenario, &SimulationParams { duration: 60.0, ..Default::default() }).unwrap();
    let n = 5;
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let mut params = FilterParams::from_model(&model);
        params.jerk_psd = vec![jerk; 5];
        let alg = Algorithm::named(name, &model.chain, None, None).unwrap();
        let qstd: f64 = args.get(4).map(|s| s.parse().unwrap()).unwrap_or(1.0);
        let alpha: f64 = args.get(5).map(|s| s.parse().unwrap()).unwrap_or(1.0);
        params.ut.alpha = alpha;
        let mut tr = Tracker::new(
            model.clone(),
            alg,
            params,
            init.clone(),
            Some(limbtrack_core::InitStd { q: qstd, dq: 1.0, ddq: 5.0 }),
        )
        .unwrap();
        let count = sim.t.len();
        let mut mean = vec![0.0; count * 15];
        let mut std = vec![0.0; count * 15];
        let t0 = std::time::Instant::now();
        tr.run(&sim.t, &sim.z, Some((&mut mean, &mut std))).unwrap();
        let us = t0.elapsed().as_secs_f64() * 1e6 / count as f64;
        let mut rmse = [0.0; 15];
        let mut k0 = 0;
        for k in 0..count {
            if sim.t[k] >= 5.0 {
                k0 = k;
                break;
            }
        }
        for k in k0..count {
            for i in 0..15 {
                rmse[i] += (mean[k * 15 + i] - sim.truth[k * 15 + i]).powi(2);
            }
        }
        for r in rmse.iter_mut() {
            *r = (*r / (count - k0) as f64).sqrt();
        }
        let q: f64 = rmse[..n].iter().sum::<f64>() / n as f64;
        let dq: f64 = rmse[n..2 * n].iter().sum::<f64>() / n as f64;
        let ddq: f64 = rmse[2 * n..].iter().sum::<f64>() / n as f64;
        println!(
            "{name:>16}: q {:.4} deg  dq {:.4}  ddq {:.4}  per-joint q deg {:?}  {:.1} us/sample",
            q.to_degrees(),
            dq,
            ddq,
            rmse[..n].iter().map(|v| (v.to_degrees() * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
            us
        );
    }
}
