//! Tracks a simulated arm5 `paper` recording with one estimator and prints microseconds per
//! sample; the target of `benchmarks/instructions.sh`, which counts instructions under callgrind.
//! A third argument smooths: a number of samples, the whole recording with its moments kept in
//! segments of that many; `lag:S`, with a lag of S seconds (`benchmarks/smoothing_cost.sh`).
//! `LIMBTRACK_MODEL=full-body` tracks another built-in model instead, on its `random` scenario
//! carried about as `limbtrack simulate` does (`benchmarks/instructions.sh`).
//! `LIMBTRACK_BIAS=1` adds the trackers' default gyroscope-bias states (the seed's model has
//! none).
//!
//!     cargo run --release --example profile_step -- ukf 20
//!     cargo run --release --example profile_step -- schedule:forearm 20
//!     cargo run --release --example profile_step -- ukf 20 1000000
//!     cargo run --release --example profile_step -- ukf 20 lag:0.1

use limbtrack_core::estimators::Algorithm;
use limbtrack_core::estimators::DEFAULT_GYR_BIAS_WALK;
use limbtrack_core::simulate::{simulate, BaseMotion, Scenario, SimulationParams};
use limbtrack_core::tracker::replay::{Ready, Smoothing};
use limbtrack_core::tracker::{Init, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

fn main() -> Result<(), limbtrack_core::Error> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "ukf".into());
    let duration: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(20.0);
    let smoothing = args.next().map(|s| match s.strip_prefix("lag:") {
        Some(lag) => Smoothing::lag(lag.parse().expect("lag:SECONDS")),
        None => Smoothing::Whole { segment: s.parse().expect("a segment length in samples") },
    });
    let model_name = std::env::var("LIMBTRACK_MODEL").unwrap_or_else(|_| "arm5".into());
    let model = Arc::new(Model::builtin(&model_name)?);
    let sim = if model_name == "arm5" {
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &SimulationParams { duration, ..Default::default() })?
    } else {
        let base_motion = model.base.is_some().then_some(BaseMotion { amplitude: 0.2, bandwidth: 0.8 });
        let params = SimulationParams { duration, seed: 1, base_motion, ..Default::default() };
        simulate(&model, &Scenario::Random { bandwidth: 0.5 }, &params)?
    };
    // `schedule:forearm,upperarm` runs the messages of the listed sensors only, to cost parts of a schedule.
    let algorithm = match name.strip_prefix("schedule:") {
        Some(list) => {
            let sensors: Vec<String> = list.split(',').map(String::from).collect();
            Algorithm::named("schedule", &model.chain, Some(&sensors), None)?
        }
        None => Algorithm::named(&name, &model.chain, None, None)?,
    };
    let mut params = FilterParams::from_model(&model);
    if std::env::var("LIMBTRACK_BIAS").is_ok_and(|v| v == "1") {
        params.set_gyr_bias_walk(&model, DEFAULT_GYR_BIAS_WALK);
    }
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None)?;
    let start = std::time::Instant::now();
    match smoothing {
        Some(smoothing) => {
            tracker.set_smoothing(smoothing)?;
            let mut ready = Ready::default();
            tracker.run_smoothed(&sim.t, &sim.z, &mut ready)?;
            tracker.finish(&mut ready)?;
        }
        None => tracker.run(&sim.t, &sim.z, None)?,
    }
    println!("{name}: {:.2} us/sample", start.elapsed().as_secs_f64() * 1e6 / sim.t.len() as f64);
    Ok(())
}
