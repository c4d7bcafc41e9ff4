//! One step of each estimator on arm5, and the measurement model and UT alone.
//! `cargo bench -p limbtrack-bench --bench step`

use criterion::{criterion_group, criterion_main, Criterion};
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::gaussian::Moment;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::tracker::{Init, Tracker};
use limbtrack_core::unscented::{Unscented, UtParams};
use limbtrack_core::{FilterParams, MeasurementModel, Model};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::sync::Arc;

fn benches(c: &mut Criterion) {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    let sim =
        simulate(&model, &Scenario::Paper { gamma: 0.5 }, &SimulationParams { duration: 10.0, ..Default::default() })
            .unwrap();
    let m = model.chain.measurement_dim();
    for name in ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"] {
        let algorithm = Algorithm::named(name, &model.chain, None, None).unwrap();
        let mut tracker = Tracker::new(
            model.clone(),
            algorithm,
            FilterParams::from_model(&model),
            Init::FromSamples { window: 0.1 },
            None,
        )
        .unwrap();
        tracker.run(&sim.t[..1], &sim.z[..m], None).unwrap();
        let (mut k, mut t) = (1, 0.0);
        c.bench_function(&format!("step/{name}"), |b| {
            b.iter(|| {
                // Cycle through the recording's readings with time running on.
                k = if k + 1 == sim.t.len() { 1 } else { k + 1 };
                t += 0.01;
                tracker.run(&[t], &sim.z[k * m..(k + 1) * m], None).unwrap();
            })
        });
    }
    let state: Vec<f64> = (0..15).map(|i| 0.1 * i as f64).collect();
    let mut moved = state.clone();
    (0..5).for_each(|j| moved[3 * j] += 0.01);
    let mut out = vec![0.0; m];
    let mut scratch = Default::default();
    // The model reuses the pose of a posture it has just seen, so alternating two postures
    // times the whole model, and one posture the rates alone.
    let mut flip = false;
    c.bench_function("measurement/arm5 both sensors, new posture", |b| {
        b.iter(|| {
            flip = !flip;
            model.chain.predict_all(black_box(if flip { &moved } else { &state }), &mut out, &mut scratch)
        })
    });
    c.bench_function("measurement/arm5 both sensors, same posture", |b| {
        b.iter(|| model.chain.predict_all(black_box(&state), &mut out, &mut scratch))
    });
    let x = Moment::new(DVector::from_column_slice(&state), DMatrix::identity(15, 15) * 0.01);
    let order: Vec<usize> = (0..15).collect();
    let mut ut = Unscented::new(15, m, &UtParams::default(), &order).unwrap();
    c.bench_function("unscented/arm5 15-d, both sensors", |b| {
        b.iter(|| {
            ut.transform(black_box(&x.mean), &x.cov, |xs, z| model.chain.predict_all(xs, z, &mut scratch)).unwrap()
        })
    });
}

criterion_group!(step, benches);
criterion_main!(step);
