//! What sizes known at compile time would buy: the dense part of one arm5 UKF update (n = 15
//! states, m = 18 readings, 31 sigma points) with the core's run-time-sized storage and
//! kernels, and the same arithmetic on nalgebra's fixed-size matrices, whose loops the compiler
//! unrolls for the one size. The model is a cheap stand-in (z = x, padded), so both time the
//! transform's moments and the conditioning, not the chain.
//! `cargo bench -p limbtrack-bench --bench sizes`

use criterion::{criterion_group, criterion_main, Criterion};
use limbtrack_core::gaussian::{Conditioner, Moment};
use limbtrack_core::unscented::{Unscented, UtParams};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use std::hint::black_box;

const N: usize = 15;
const M: usize = 18;
const POINTS: usize = 2 * N + 1;

/// The stand-in model: the state, then its first three entries again.
fn reading(x: &[f64], out: &mut [f64]) {
    out[..N].copy_from_slice(x);
    out[N..].copy_from_slice(&x[..M - N]);
}

/// A symmetric positive definite covariance with correlations everywhere.
fn covariance() -> DMatrix<f64> {
    let a = DMatrix::from_fn(N, N, |i, j| ((i * 7 + j * 3) % 11) as f64 * 0.01);
    &a * a.transpose() + DMatrix::identity(N, N) * 0.05
}

/// Storage of the run-time-sized update, allocated once as the core does.
struct Dynamic {
    ut: Unscented,
    conditioner: Conditioner,
    innovation_cov: DMatrix<f64>,
    innovation: DVector<f64>,
}

fn dynamic_update(ws: &mut Dynamic, belief: &mut Moment, z: &DVector<f64>) {
    ws.ut.transform(&belief.mean, &belief.cov, reading).unwrap();
    ws.innovation_cov.copy_from(&ws.ut.out.cov);
    for i in 0..M {
        ws.innovation_cov[(i, i)] += 0.01;
    }
    ws.innovation.copy_from(z);
    ws.innovation -= &ws.ut.out.mean;
    ws.conditioner.condition(belief, &ws.ut.out.cross, &ws.innovation_cov, &mut ws.innovation).unwrap();
}

fn fixed_update(mean: &mut SVector<f64, N>, cov: &mut SMatrix<f64, N, N>, z: &SVector<f64, M>) {
    let weights = UtParams::default().weights(N).unwrap();
    let l = cov.cholesky().unwrap().unpack();
    let mut dx = SMatrix::<f64, N, POINTS>::zeros();
    let mut readings = SMatrix::<f64, M, POINTS>::zeros();
    for k in 0..POINTS {
        if k > 0 {
            let sign = if k <= N { 1.0 } else { -1.0 };
            dx.set_column(k, &(l.column((k - 1) % N) * (sign * weights.spread)));
        }
        let point = *mean + dx.column(k);
        reading(point.as_slice(), readings.column_mut(k).as_mut_slice());
    }
    let w = SVector::<f64, POINTS>::from_fn(|k, _| if k == 0 { weights.mean_center } else { weights.other });
    let wc = SVector::<f64, POINTS>::from_fn(|k, _| if k == 0 { weights.cov_center } else { weights.other });
    let z_mean = readings * w;
    let mut dz = readings;
    dz.column_iter_mut().for_each(|mut c| c -= z_mean);
    let mut dz_w = dz;
    dz_w.column_iter_mut().zip(wc.iter()).for_each(|(mut c, wk)| c *= *wk);
    let mut s = dz_w * dz.transpose();
    for i in 0..M {
        s[(i, i)] += 0.01;
    }
    let cross = dx * dz_w.transpose();
    let ls = s.cholesky().unwrap();
    // W^T = L_s^-1 C^T, so that C S^-1 C^T = W W^T.
    let w_t = ls.l_dirty().solve_lower_triangular(&cross.transpose()).unwrap();
    let nu = ls.l_dirty().solve_lower_triangular(&(z - z_mean)).unwrap();
    *mean += w_t.tr_mul(&nu);
    *cov -= w_t.tr_mul(&w_t);
}

fn benches(c: &mut Criterion) {
    let p = covariance();
    let mean = DVector::from_fn(N, |i, _| 0.1 * i as f64);
    let z = DVector::from_fn(M, |i, _| 0.1 * (i % N) as f64 + 0.01);
    let order: Vec<usize> = (0..N).collect();
    let mut ws = Dynamic {
        ut: Unscented::new(N, M, &UtParams::default(), &order).unwrap(),
        conditioner: Conditioner::new(N, M),
        innovation_cov: DMatrix::zeros(M, M),
        innovation: DVector::zeros(M),
    };
    let fixed_mean = SVector::<f64, N>::from_column_slice(mean.as_slice());
    let fixed_cov = SMatrix::<f64, N, N>::from_column_slice(p.as_slice());
    let fixed_z = SVector::<f64, M>::from_column_slice(z.as_slice());
    // Both compute the same update.
    let mut belief = Moment::new(mean.clone(), p.clone());
    dynamic_update(&mut ws, &mut belief, &z);
    let (mut m, mut cov) = (fixed_mean, fixed_cov);
    fixed_update(&mut m, &mut cov, &fixed_z);
    let gap = (belief.mean.as_slice().iter().zip(m.iter()))
        .chain(belief.cov.as_slice().iter().zip(cov.iter()))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(gap < 1e-10, "the two updates differ by {gap}");
    c.bench_function("sizes/ukf dense update, run-time sizes (the core)", |b| {
        b.iter(|| {
            belief.mean.copy_from(&mean);
            belief.cov.copy_from(&p);
            dynamic_update(&mut ws, &mut belief, black_box(&z));
        })
    });
    c.bench_function("sizes/ukf dense update, compile-time sizes (nalgebra SMatrix)", |b| {
        b.iter(|| {
            let (mut m, mut cov) = (fixed_mean, fixed_cov);
            fixed_update(&mut m, &mut cov, black_box(&fixed_z));
            (m, cov)
        })
    });
}

criterion_group!(sizes, benches);
criterion_main!(sizes);
