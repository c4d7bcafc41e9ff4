//! One step of each estimator on arm5, and the measurement model and UT alone.
//! `cargo bench -p limbtrack-core`

use criterion::{criterion_group, criterion_main, Criterion};
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::gaussian::Moment;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::tracker::{Init, Tracker};
use limbtrack_core::unscented::{transform, UtParams};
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
    let mut out = vec![0.0; m];
    let mut scratch = Vec::new();
    c.bench_function("measurement/arm5 both sensors", |b| {
        b.iter(|| model.chain.predict_all(black_box(&state), &mut out, &mut scratch))
    });
    let x = Moment::new(DVector::from_column_slice(&state), DMatrix::identity(15, 15) * 0.01);
    c.bench_function("unscented/arm5 15-d, both sensors", |b| {
        b.iter(|| {
            transform(black_box(&x), &UtParams::default(), m, |xs, z| model.chain.predict_all(xs, z, &mut Vec::new()))
                .unwrap()
        })
    });
}

criterion_group!(step, benches);
criterion_main!(step);
