//! Smoothing through the tracker on arm5: a whole recording's backward pass gives the same
//! estimates bit for bit whether its moments were kept or recomputed from checkpoints; a lag
//! as long as the recording gives the whole recording's; estimates between samples (latency
//! compensation) equal those at a sample whose readings are all missing; and the smoothed
//! estimate is more accurate than the filtered one. The jerk evidence of the smoothed
//! trajectory is the same bit for bit whether its moments were kept or recomputed.

use crate::common::{q_rmse_deg, ESTIMATORS};
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::simulate::{simulate, GyroBias, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::replay::{Ready, Smoothing};
use limbtrack_core::tracker::{Init, Magnetometer, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use std::sync::Arc;

/// What a tracker is made with in these tests, beyond the estimator.
#[derive(Clone, Copy, Default)]
struct Setting {
    bias: bool,
    latency: f64,
    heading: bool,
}

fn tracker(model: &Arc<Model>, name: &str, setting: Setting) -> Tracker {
    let mut params = FilterParams::from_model(model);
    if setting.bias {
        params.walk_psd = vec![1e-8; 2];
    }
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    tracker.set_skip_missing(true);
    tracker.set_latency(setting.latency).unwrap();
    if setting.heading {
        tracker.set_magnetometer(Magnetometer::Heading { field_time_constant: 10.0 }).unwrap();
    }
    tracker
}

/// The smoothed estimates of the recording `t`, `z`, handed over in `chunk`-sample calls,
/// and the jerk densities the smoothed trajectory makes most likely.
fn smoothed(
    model: &Arc<Model>,
    name: &str,
    setting: Setting,
    smoothing: Smoothing,
    t: &[f64],
    z: &[f64],
    chunk: usize,
) -> (Ready, Option<Vec<Option<f64>>>) {
    let mut tracker = tracker(model, name, setting);
    tracker.set_smoothing(smoothing).unwrap();
    assert_eq!(tracker.jerk_density_estimate(), None, "before anything is smoothed");
    let m = z.len() / t.len();
    let mut ready = Ready::wanting(true, true, setting.bias, false);
    for (tc, zc) in t.chunks(chunk).zip(z.chunks(chunk * m)) {
        tracker.run_smoothed(tc, zc, &mut ready).unwrap();
    }
    tracker.finish(&mut ready).unwrap();
    assert_eq!(ready.rows, t.len());
    (ready, tracker.jerk_density_estimate())
}

fn filtered(model: &Arc<Model>, name: &str, t: &[f64], z: &[f64]) -> Vec<f64> {
    let mut tracker = tracker(model, name, Setting::default());
    let (mut mean, mut std) = (vec![0.0; t.len() * 15], vec![0.0; t.len() * 15]);
    tracker
        .run(t, z, Some(Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None }))
        .unwrap();
    mean
}

fn paper(model: &Model, duration: f64, seed: u64) -> Simulation {
    let params = SimulationParams { duration, seed, gyr_bias: GyroBias::Random { std: 0.01 }, ..Default::default() };
    simulate(model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap()
}

/// A recording with a 1 s pause after sample 150, where every joint is re-acquired.
fn with_pause(sim: &Simulation) -> Vec<f64> {
    sim.t.iter().enumerate().map(|(k, &t)| if k > 150 { t + 1.0 } else { t }).collect()
}

#[test]
fn checkpointed_segments_give_the_kept_moments_bit_for_bit() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 3.0, 4);
    let t = with_pause(&sim);
    let settings = [
        Setting::default(),
        Setting { bias: true, latency: 0.013, heading: false },
        Setting { bias: false, latency: 0.0, heading: true },
    ];
    for name in ESTIMATORS {
        for setting in settings {
            // Handed over one sample at a time, the start is fitted to the first sample alone.
            for (segment, chunk) in [(2, 37), (7, 1), (64, 300)] {
                let kept = smoothed(&model, name, setting, Smoothing::Whole { segment: 1_000_000 }, &t, &sim.z, chunk);
                let recomputed = smoothed(&model, name, setting, Smoothing::Whole { segment }, &t, &sim.z, chunk);
                assert!(recomputed == kept, "{name}, segments of {segment}: the estimates differ");
                let densities = kept.1.expect("a whole recording's evidence");
                assert!(densities.iter().all(|d| d.is_some_and(|d| d.is_finite() && d > 0.0)), "{densities:?}");
            }
        }
    }
}

#[test]
fn a_lag_as_long_as_the_recording_is_the_whole_recording() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 3.0, 5);
    let t = with_pause(&sim);
    for name in ESTIMATORS {
        let setting = Setting { bias: true, latency: 0.004, heading: false };
        let whole = smoothed(&model, name, setting, Smoothing::Whole { segment: 50 }, &t, &sim.z, 1000).0;
        let lagged = smoothed(&model, name, setting, Smoothing::lag(10.0), &t, &sim.z, 61).0;
        assert!(lagged == whole, "{name}: a 10 s lag differs from the whole recording's smoother");
    }
}

#[test]
fn a_lag_reports_each_estimate_that_long_after_its_sample() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 2.0, 6);
    let lag = 0.25;
    let mut tracker = tracker(&model, "s2s1", Setting::default());
    tracker.set_smoothing(Smoothing::lag(lag)).unwrap();
    let m = sim.z.len() / sim.t.len();
    let mut ready = Ready::wanting(false, false, false, false);
    for (k, &tk) in sim.t.iter().enumerate() {
        let before = ready.rows;
        tracker.run_smoothed(&[tk], &sim.z[k * m..(k + 1) * m], &mut ready).unwrap();
        let due = sim.t.iter().take_while(|&&ti| ti + lag <= tk).count();
        assert_eq!(ready.rows, due, "after sample {k}");
        // The estimate reported now used the readings up to now: a lag's estimate of a sample
        // equals the whole smoother of the recording cut here.
        if ready.rows > before && k % 50 == 0 {
            let cut = smoothed(
                &model,
                "s2s1",
                Setting::default(),
                Smoothing::Whole { segment: 10 },
                &sim.t[..=k],
                &sim.z[..(k + 1) * m],
                1,
            )
            .0;
            let row = before;
            let (got, want) = (&ready.mean[row * 15..(row + 1) * 15], &cut.mean[row * 15..(row + 1) * 15]);
            assert_eq!(got, want, "sample {row} reported at sample {k}");
        }
    }
    assert!(tracker.export_state().is_err(), "the state of a tracker holding estimates is refused");
    tracker.finish(&mut ready).unwrap();
    assert_eq!(ready.rows, sim.t.len());
    assert!(tracker.export_state().is_ok());
}

#[test]
fn an_estimate_between_samples_is_that_of_a_sample_without_readings() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 2.0, 7);
    let m = sim.z.len() / sim.t.len();
    let latency = 0.004;
    for name in ["ukf", "s2s1s2"] {
        let setting = Setting { bias: true, latency, heading: false };
        let between = smoothed(&model, name, setting, Smoothing::Whole { segment: 1000 }, &sim.t, &sim.z, 1000).0;
        // A sample at t_k + latency after sample k with every reading missing.
        let k = 120;
        let mut t = sim.t.clone();
        t.insert(k + 1, sim.t[k] + latency);
        let mut z = sim.z.clone();
        z.splice((k + 1) * m..(k + 1) * m, std::iter::repeat_n(f64::NAN, m));
        let at = smoothed(
            &model,
            name,
            Setting { latency: 0.0, ..setting },
            Smoothing::Whole { segment: 1000 },
            &t,
            &z,
            1000,
        )
        .0;
        let (got, want) = (&between.mean[k * 15..(k + 1) * 15], &at.mean[(k + 1) * 15..(k + 2) * 15]);
        let (got_std, want_std) = (&between.std[k * 15..(k + 1) * 15], &at.std[(k + 1) * 15..(k + 2) * 15]);
        for i in 0..15 {
            assert!(
                (got[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                "{name}, column {i}: {} against {}",
                got[i],
                want[i]
            );
            assert!(
                (got_std[i] - want_std[i]).abs() < 1e-7 * want_std[i],
                "{name}, std {i}: {} against {}",
                got_std[i],
                want_std[i]
            );
        }
    }
}

#[test]
fn the_smoothed_estimate_is_more_accurate_than_the_filtered() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim = paper(&model, 10.0, 8);
    for name in ESTIMATORS {
        let ready =
            smoothed(&model, name, Setting::default(), Smoothing::Whole { segment: 300 }, &sim.t, &sim.z, 1000).0;
        let (smooth, filter) =
            (q_rmse_deg(&sim, &ready.mean, 5.0), q_rmse_deg(&sim, &filtered(&model, name, &sim.t, &sim.z), 5.0));
        assert!(smooth < 0.8 * filter, "{name}: smoothed {smooth:.4} deg against filtered {filter:.4}");
    }
}

#[test]
fn bad_smoothing_settings_are_refused() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let mut tracker = tracker(&model, "ukf", Setting::default());
    for smoothing in
        [Smoothing::lag(0.0), Smoothing::lag(f64::NAN), Smoothing::lag(-1.0), Smoothing::Whole { segment: 1 }]
    {
        assert!(tracker.set_smoothing(smoothing).is_err(), "{smoothing:?}");
    }
    let mut ready = Ready::default();
    assert!(tracker.run_smoothed(&[0.0], &[0.0; 18], &mut ready).is_err(), "a tracker that does not smooth");
    tracker.set_smoothing(Smoothing::Whole { segment: 10 }).unwrap();
    assert!(tracker.run(&[0.0], &[0.0; 18], None).is_err(), "run on a smoothing tracker");
}
