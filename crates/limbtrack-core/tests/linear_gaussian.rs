//! In a linear-Gaussian model every estimator must reproduce the Kalman filter to round-off:
//! the UKF and S2S1 equal the KF with each reading used once; S2S1S2 in its adding form equals
//! the KF that uses the leaf sensor's reading twice; the replacing form equals the plain KF.
//! So too with a free base's translation blocks, which the leaf sensor sees as well.

use limbtrack_core::estimators::process::{transition, white_jerk_covariance, BaseProcess, BASE_BLOCKS};
use limbtrack_core::estimators::{Algorithm, Filter, FilterParams};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::unscented::UtParams;
use limbtrack_core::MeasurementModel;
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Three joints; sensor "root" sees joints 0-1, sensor "leaf" sees joints 0-2, and the base's
/// translation blocks when there are, each linearly.
struct LinearModel {
    base_blocks: usize,
    deps: [Vec<usize>; 2],
    h: [DMatrix<f64>; 2],
    c: [DVector<f64>; 2],
}

impl MeasurementModel for LinearModel {
    type Scratch = Vec<f64>;

    fn n_joints(&self) -> usize {
        3
    }
    fn n_blocks(&self) -> usize {
        3 + self.base_blocks
    }
    fn base_blocks(&self) -> usize {
        self.base_blocks
    }
    fn n_sensors(&self) -> usize {
        2
    }
    fn sensor_name(&self, s: usize) -> &str {
        ["root", "leaf"][s]
    }
    fn sensor_dim(&self, s: usize) -> usize {
        self.h[s].nrows()
    }
    fn depends_on(&self, s: usize) -> &[usize] {
        &self.deps[s]
    }
    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64], _: &mut Vec<f64>) {
        let z = &self.h[s] * DVector::from_column_slice(sub_state) + &self.c[s];
        out.copy_from_slice(z.as_slice());
    }
    fn predict_all(&self, state: &[f64], out: &mut [f64], sub_state: &mut Vec<f64>) {
        let mut offset = 0;
        for s in 0..2 {
            sub_state.clear();
            sub_state.extend(self.deps[s].iter().flat_map(|&j| state[3 * j..3 * j + 3].iter().copied()));
            self.predict(s, sub_state, &mut out[offset..offset + self.h[s].nrows()], &mut Vec::new());
            offset += self.h[s].nrows();
        }
    }
}

impl LinearModel {
    fn random(rng: &mut ChaCha8Rng, base_blocks: usize) -> Self {
        let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
        let leaf: Vec<usize> = (0..3 + base_blocks).collect();
        let h = [random(6, 6), random(9, 3 * leaf.len())];
        let c = [random(6, 1).column(0).into_owned(), random(9, 1).column(0).into_owned()];
        LinearModel { base_blocks, deps: [vec![0, 1], leaf], h, c }
    }

    fn dim(&self) -> usize {
        3 * self.n_blocks()
    }

    /// H of sensor `s` padded with zeros to the full state.
    fn full_h(&self, s: usize) -> DMatrix<f64> {
        let mut h = DMatrix::zeros(self.h[s].nrows(), self.dim());
        h.columns_mut(0, self.h[s].ncols()).copy_from(&self.h[s]);
        h
    }
}

fn kalman_update(x: &mut Moment, h: &DMatrix<f64>, c: &DVector<f64>, r: &DMatrix<f64>, z: &DVector<f64>) {
    let s = h * &x.cov * h.transpose() + r;
    let k = &x.cov * h.transpose() * s.try_inverse().unwrap();
    x.mean = &x.mean + &k * (z - h * &x.mean - c);
    x.cov = (DMatrix::identity(x.dim(), x.dim()) - &k * h) * &x.cov;
}

fn kalman_predict(x: &mut Moment, dt: f64, psd: &[f64], base: Option<&BaseProcess>) {
    let n = x.dim();
    let mut f = DMatrix::zeros(n, n);
    let mut q = DMatrix::zeros(n, n);
    for j in 0..3 {
        f.fixed_view_mut::<3, 3>(3 * j, 3 * j).copy_from(&transition(dt));
        q.fixed_view_mut::<3, 3>(3 * j, 3 * j).copy_from(&white_jerk_covariance(dt, psd[j]));
    }
    for b in base.iter().flat_map(|_| 3..3 + BASE_BLOCKS) {
        let base = base.unwrap();
        f.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&base.transition(dt));
        q.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&base.noise(dt));
    }
    x.mean = &f * &x.mean;
    x.cov = &f * &x.cov * f.transpose() + q;
}

fn check(name: &str, kf_sensor_sequence: &[usize], linearization_error: bool) {
    check_with(name, kf_sensor_sequence, linearization_error, None);
    let base = BaseProcess { excursion: 0.4, acceleration: 2.0 };
    check_with(name, kf_sensor_sequence, linearization_error, Some(base));
}

fn check_with(name: &str, kf_sensor_sequence: &[usize], linearization_error: bool, base: Option<BaseProcess>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let base_blocks = if base.is_some() { BASE_BLOCKS } else { 0 };
    let model = Arc::new(LinearModel::random(&mut rng, base_blocks));
    let std = [DVector::from_element(6, 0.3), DVector::from_element(9, 0.2)];
    let params = FilterParams {
        jerk_psd: vec![2.0, 3.0, 5.0],
        measurement_std: std.to_vec(),
        ut: UtParams::default(),
        linearization_error,
        gating: None,
        walk_psd: Vec::new(),
        base,
    };
    let n = model.dim();
    let initial = Moment::new(DVector::from_fn(n, |i, _| 0.1 * i as f64), DMatrix::identity(n, n) * 0.5);
    let algorithm = Algorithm::named(name, model.as_ref(), None, None).unwrap();
    let mut filter = Filter::new(model.clone(), algorithm, params.clone(), initial.clone()).unwrap();
    let mut kf = initial;
    let r = [DMatrix::from_diagonal(&std[0].map(|v| v * v)), DMatrix::from_diagonal(&std[1].map(|v| v * v))];
    let mut t = 0.0;
    for k in 0..60 {
        if k > 0 {
            let dt = rng.random_range(0.005..0.03);
            t += dt;
            kalman_predict(&mut kf, dt, &params.jerk_psd, base.as_ref());
        }
        let z: Vec<f64> = (0..15).map(|_| rng.random_range(-1.0..1.0)).collect();
        let z_sensor = [DVector::from_column_slice(&z[..6]), DVector::from_column_slice(&z[6..])];
        for &s in kf_sensor_sequence {
            kalman_update(&mut kf, &model.full_h(s), &model.c[s], &r[s], &z_sensor[s]);
        }
        filter.step(t, &z).unwrap();
        let state = filter.state();
        let mean_error = (&state.mean - &kf.mean).amax() / (1.0 + kf.mean.amax());
        let cov_error = (&state.cov - &kf.cov).amax() / kf.cov.amax();
        let name = format!("{name}{}", if base.is_some() { ", free base" } else { "" });
        assert!(mean_error < 1e-9, "{name}, step {k}: mean differs from the Kalman filter by {mean_error:e}");
        assert!(cov_error < 1e-9, "{name}, step {k}: covariance differs from the Kalman filter by {cov_error:e}");
    }
}

#[test]
fn ukf_equals_the_kalman_filter() {
    check("ukf", &[0, 1], true);
}

#[test]
fn s2s1_equals_the_kalman_filter() {
    check("s2s1", &[1, 0], true);
    check("s2s1", &[1, 0], false);
}

#[test]
fn s2s1s2_equals_the_kalman_filter_that_counts_the_leaf_twice() {
    check("s2s1s2", &[1, 0, 1], true);
}

#[test]
fn s2s1s2_replace_equals_the_kalman_filter() {
    check("s2s1s2-replace", &[1, 0], true);
    check("s2s1s2-replace", &[1, 0], false);
}
