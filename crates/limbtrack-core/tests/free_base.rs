//! A free base: its translation's acceleration reaches every accelerometer and nothing else,
//! and every estimator tracks a chain whose base is carried about as well as one whose base
//! stays put, where a fixed-base model reads the carried base's acceleration as a tilt; the
//! base's estimated state is reported beside the joints', filtered, predicted ahead and
//! smoothed.

use limbtrack_core::estimators::process::{BaseProcess, DEFAULT_BASE};
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::imu::ImuGraph;
use limbtrack_core::simulate::{simulate, BaseMotion, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::replay::{Ready, Smoothing};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use nalgebra::Vector3;
use std::sync::Arc;

#[test]
fn the_base_acceleration_is_read_by_every_accelerometer_only() {
    let model = Model::builtin("arm5").unwrap();
    let (fixed, free) =
        (ImuGraph::new(model.chain.clone(), true, false), ImuGraph::new(model.chain.clone(), true, true));
    assert_eq!(free.n_blocks(), fixed.n_blocks() + 3);
    assert_eq!(free.base_blocks(), 3);
    let q = [0.3, -0.4, 1.1, 0.7, -0.2];
    let mut state = vec![0.0; 3 * free.n_blocks()];
    for (j, v) in q.iter().enumerate() {
        state[3 * j] = *v;
        state[3 * j + 1] = 0.5 - 0.2 * j as f64;
        state[3 * j + 2] = 0.1 * j as f64;
    }
    let accel = Vector3::new(1.5, -2.0, 0.7);
    let first_base = free.n_blocks() - 3;
    for axis in 0..3 {
        // Position and velocity of the base do not reach any reading; acceleration does.
        state[3 * (first_base + axis)] = 10.0;
        state[3 * (first_base + axis) + 1] = -3.0;
        state[3 * (first_base + axis) + 2] = accel[axis];
    }
    let m = free.measurement_dim();
    let (mut moved, mut still) = (vec![0.0; m], vec![0.0; m]);
    free.predict_all(&state, &mut moved, &mut Default::default());
    fixed.predict_all(&state[..3 * fixed.n_blocks()], &mut still, &mut Default::default());
    for s in 0..free.n_sensors() {
        let expected = model.chain.sensor_pose(s, &q).rotation.inverse() * accel;
        let offset = free.measurement_offset(s);
        for i in 0..9 {
            let added = if (3..6).contains(&i) { expected[i - 3] } else { 0.0 };
            let got = moved[offset + i] - still[offset + i];
            assert!((got - added).abs() < 1e-12, "sensor {s}, row {i}: {got} against {added}");
        }
        // A sensor's own prediction from its blocks agrees with the whole chain's.
        let sub: Vec<f64> = free.depends_on(s).iter().flat_map(|&b| state[3 * b..3 * b + 3].to_vec()).collect();
        let mut own = vec![0.0; 9];
        free.predict(s, &sub, &mut own, &mut Default::default());
        assert_eq!(own, moved[offset..offset + 9]);
    }
}

fn q_rmse(model: &Arc<Model>, sim: &Simulation, name: &str, base: Option<BaseProcess>) -> f64 {
    let mut params = FilterParams::from_model(model);
    params.walk_psd = vec![1e-8; 2];
    params.base = base;
    let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
    let mut tracker = Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
    let n = sim.t.len();
    let (mut mean, mut std) = (vec![0.0; n * 15], vec![0.0; n * 15]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out)).unwrap_or_else(|e| panic!("{name}: {e}"));
    crate::common::q_rmse_deg(sim, &mean, 5.0)
}

#[test]
fn every_estimator_tracks_a_carried_chain_on_a_free_base() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let still = SimulationParams { duration: 20.0, seed: 2, ..Default::default() };
    let carried =
        SimulationParams { base_motion: Some(BaseMotion { amplitude: 0.3, bandwidth: 1.2 }), ..still.clone() };
    let scenario = Scenario::Paper { gamma: 0.5 };
    let (still, carried) =
        (simulate(&model, &scenario, &still).unwrap(), simulate(&model, &scenario, &carried).unwrap());
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let fixed = q_rmse(&model, &carried, name, None);
        let free = q_rmse(&model, &carried, name, Some(DEFAULT_BASE));
        let free_still = q_rmse(&model, &still, name, Some(DEFAULT_BASE));
        // Measured: a fixed base 6.7-8.5 degrees off, a free one 0.15-0.63 carried and
        // 0.12-0.43 still.
        assert!(fixed > 3.0, "{name}: a fixed base should be misled by the carried base, {fixed:.2} deg");
        assert!(free < 1.0, "{name}: a free base should track the carried chain, {free:.2} deg");
        assert!(free_still < 0.6, "{name}: a free base should cost little when it is still, {free_still:.2} deg");
    }
}

/// The share of samples after the first second whose base position lies within 3 reported
/// standard deviations of the truth, over the three axes.
fn base_coverage(sim: &Simulation, mean: &[f64], std: &[f64]) -> f64 {
    let (mut inside, mut count) = (0, 0);
    for k in (0..sim.t.len()).filter(|&k| sim.t[k] >= 1.0) {
        for axis in 0..3 {
            let (i, truth) = (9 * k + axis, sim.base[9 * k + axis]);
            inside += usize::from((mean[i] - truth).abs() <= 3.0 * std[i]);
            count += 1;
        }
    }
    inside as f64 / count as f64
}

#[test]
fn the_base_state_is_reported_filtered_predicted_ahead_and_smoothed() {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let params = SimulationParams {
        duration: 20.0,
        seed: 3,
        base_motion: Some(BaseMotion { amplitude: 0.3, bandwidth: 1.2 }),
        ..Default::default()
    };
    let sim = simulate(&model, &Scenario::Paper { gamma: 0.5 }, &params).unwrap();
    let n = sim.t.len();
    let tracker = |latency: f64| {
        let mut params = FilterParams::from_model(&model);
        params.base = Some(DEFAULT_BASE);
        let algorithm = Algorithm::named("s2s1", &model.chain, None, None).unwrap();
        let mut tracker =
            Tracker::new(model.clone(), algorithm, params, Init::FromSamples { window: 0.1 }, None).unwrap();
        tracker.set_latency(latency).unwrap();
        tracker
    };
    let run = |tracker: &mut Tracker| {
        let (mut mean, mut std) = (vec![0.0; n * 15], vec![0.0; n * 15]);
        let (mut base_mean, mut base_std) = (vec![0.0; n * 9], vec![0.0; n * 9]);
        let base = Some((base_mean.as_mut_slice(), base_std.as_mut_slice()));
        let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base };
        tracker.run(&sim.t, &sim.z, Some(out)).unwrap();
        (base_mean, base_std)
    };
    let (mut filter, mut ahead) = (tracker(0.0), tracker(0.05));
    let (filtered, filtered_std) = run(&mut filter);
    let (predicted, _) = run(&mut ahead);
    // The last row is the state's base blocks, [p, dp, ddp] per axis, as positions, then
    // velocities, then accelerations; ahead, those blocks carried 0.05 s on by the process.
    let first = 3 * (filter.state_dim() / 3 - 3);
    for (tracker, reported, dt) in [(&filter, &filtered, 0.0), (&ahead, &predicted, 0.05)] {
        let state = tracker.state().unwrap();
        for axis in 0..3 {
            let block = state.mean.fixed_rows::<3>(first + 3 * axis).into_owned();
            let expected = DEFAULT_BASE.transition(dt) * block;
            for d in 0..3 {
                let got = reported[9 * (n - 1) + 3 * d + axis];
                assert!((got - expected[d]).abs() < 1e-12, "latency {dt}, axis {axis}, derivative {d}: {got}");
            }
        }
    }
    let mut smoother = tracker(0.0);
    smoother.set_smoothing(Smoothing::Whole { segment: 500 }).unwrap();
    let mut ready = Ready::wanting(false, false, false, true);
    smoother.run_smoothed(&sim.t, &sim.z, &mut ready).unwrap();
    smoother.finish(&mut ready).unwrap();
    let (smoothed, smoothed_std) = ready.base.unwrap();
    assert_eq!((ready.rows, smoothed.len()), (n, 9 * n));
    let covered = [base_coverage(&sim, &filtered, &filtered_std), base_coverage(&sim, &smoothed, &smoothed_std)];
    let spread = |std: &[f64]| std.chunks(9).map(|row| row[0]).sum::<f64>() / n as f64;
    let spreads = [spread(&filtered_std), spread(&smoothed_std)];
    // Measured: every sample within 3 std, filtered and smoothed; a mean position std of
    // 0.23 m filtered, 0.14 m smoothed.
    assert!(covered.iter().all(|&c| c >= 0.9), "within 3 std: filtered, smoothed {covered:?}");
    assert!(spreads[1] < spreads[0], "the smoothed base should be surer than the filtered: {spreads:?}");
    let mut fixed = Tracker::new(
        model.clone(),
        Algorithm::named("s2s1", &model.chain, None, None).unwrap(),
        FilterParams::from_model(&model),
        Init::FromSamples { window: 0.1 },
        None,
    )
    .unwrap();
    assert!(!fixed.free_base() && fixed.base_dim() == 0);
    let (mut mean, mut std) = (vec![0.0; n * 15], vec![0.0; n * 15]);
    let out = Outputs {
        mean: &mut mean,
        std: &mut std,
        cov: None,
        rejected: None,
        bias: None,
        base: Some((&mut [], &mut [])),
    };
    fixed.run(&sim.t, &sim.z, Some(out)).unwrap();
}
