//! In a linear-Gaussian model every estimator must reproduce the Kalman filter to round-off:
//! the UKF and S2S1 equal the KF with each reading used once; S2S1S2 in its adding form equals
//! the KF that uses the leaf sensor's reading twice; the replacing form equals the plain KF.
//! So too with a free base's translation blocks, which the leaf sensor sees as well. Over
//! every estimator's moments the backward pass then equals the Rauch-Tung-Striebel smoother of
//! that Kalman filter, and with joints started afresh mid-way, the joint Gaussian of all the
//! states conditioned on all the readings. Expectation maximization over the smoothed
//! trajectory finds the jerk densities the states were drawn with. On a tree (two branches
//! from one root joint) every estimator equals the Kalman filter as well, and that filter
//! couples the branches beyond what their common root explains.

use limbtrack_core::estimators::process::{transition, white_jerk_covariance, BaseProcess, Blocks, BASE_BLOCKS};
use limbtrack_core::estimators::smoother::{BackStep, Backward, Interval, JerkEvidence, StepMoments};
use limbtrack_core::estimators::{Algorithm, Filter, FilterParams};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::unscented::UtParams;
use limbtrack_core::MeasurementModel;
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Three joints and two sensors, each reading its blocks linearly. On a chain, sensor "root"
/// sees joints 0-1, sensor "leaf" joints 0-2 and the base's translation blocks when there are;
/// on a tree, joint 0 is the root of two branches, joints 1 and 2, and sensor "left" sees joints
/// 0 and 1, sensor "right" joints 0 and 2, each with the base's blocks.
struct LinearModel {
    names: [&'static str; 2],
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
        self.names[s]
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

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Chain,
    Tree,
}

impl LinearModel {
    fn random(rng: &mut ChaCha8Rng, base_blocks: usize) -> Self {
        LinearModel::shaped(rng, base_blocks, Shape::Chain)
    }

    fn shaped(rng: &mut ChaCha8Rng, base_blocks: usize, shape: Shape) -> Self {
        let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
        let base = 3..3 + base_blocks;
        let (names, deps): ([&'static str; 2], [Vec<usize>; 2]) = match shape {
            Shape::Chain => (["root", "leaf"], [vec![0, 1], (0..3).chain(base).collect()]),
            Shape::Tree => (
                ["left", "right"],
                [[0, 1].into_iter().chain(base.clone()).collect(), [0, 2].into_iter().chain(base).collect()],
            ),
        };
        let h = [random(6, 3 * deps[0].len()), random(9, 3 * deps[1].len())];
        let c = [random(6, 1).column(0).into_owned(), random(9, 1).column(0).into_owned()];
        LinearModel { names, base_blocks, deps, h, c }
    }

    fn dim(&self) -> usize {
        3 * self.n_blocks()
    }

    /// H of sensor `s` padded with zeros to the full state.
    fn full_h(&self, s: usize) -> DMatrix<f64> {
        let mut h = DMatrix::zeros(self.h[s].nrows(), self.dim());
        for (k, &b) in self.deps[s].iter().enumerate() {
            h.columns_mut(3 * b, 3).copy_from(&self.h[s].columns(3 * k, 3));
        }
        h
    }
}

/// The filter's settings over the linear model: jerk densities, the sensors' noise.
fn linear_params(
    jerk_psd: Vec<f64>,
    std: &[DVector<f64>; 2],
    linearization_error: bool,
    base: Option<BaseProcess>,
) -> FilterParams {
    FilterParams {
        jerk_psd,
        measurement_std: std.to_vec(),
        ut: UtParams::default(),
        linearization_error,
        gating: None,
        walk_psd: Vec::new(),
        base,
    }
}

fn kalman_update(x: &mut Moment, h: &DMatrix<f64>, c: &DVector<f64>, r: &DMatrix<f64>, z: &DVector<f64>) {
    let s = h * &x.cov * h.transpose() + r;
    let k = &x.cov * h.transpose() * s.try_inverse().unwrap();
    x.mean = &x.mean + &k * (z - h * &x.mean - c);
    x.cov = (DMatrix::identity(x.dim(), x.dim()) - &k * h) * &x.cov;
}

/// The transition F(dt) and noise Q(dt) of the whole state, as dense matrices.
fn dense_process(n: usize, dt: f64, psd: &[f64], base: Option<&BaseProcess>) -> (DMatrix<f64>, DMatrix<f64>) {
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
    (f, q)
}

fn kalman_predict(x: &mut Moment, dt: f64, psd: &[f64], base: Option<&BaseProcess>) {
    let (f, q) = dense_process(x.dim(), dt, psd, base);
    x.mean = &f * &x.mean;
    x.cov = &f * &x.cov * f.transpose() + q;
}

/// The core's backward pass over `records`, one smoothed moment per record, and the jerk
/// evidence of the smoothed trajectory.
fn smooth(blocks: &Blocks, records: &[StepMoments]) -> (Vec<Moment>, JerkEvidence) {
    let n = records[0].filtered.dim();
    let (mut backward, mut interval) = (Backward::new(n), Interval::zeros(n));
    let mut evidence = JerkEvidence::new(blocks.jerk_psd.len());
    let mut smoothed = vec![records.last().unwrap().filtered.clone()];
    for k in (0..records.len() - 1).rev() {
        let mut out = Moment::zeros(n);
        backward.interval(blocks, &records[k], &records[k + 1], &mut interval).unwrap();
        let next_smoothed = smoothed.last().unwrap();
        let step = BackStep { interval: &interval, from: &records[k], next: &records[k + 1], next_smoothed };
        backward.smooth(&step, &mut out);
        evidence.add(&step, &out);
        smoothed.push(out);
    }
    smoothed.reverse();
    (smoothed, evidence)
}

/// The Kalman filter's moments at one sample: the prediction it started from, its result.
struct KalmanStep {
    t: f64,
    predicted: Moment,
    filtered: Moment,
}

/// The Rauch-Tung-Striebel smoother of a Kalman filter, from dense F: G = P F^T P'^-1 by a
/// Cholesky solve, x^s = x + G (x^s' - x'), P^s = P + G (P^s' - P') G^T.
fn dense_rts(steps: &[KalmanStep], psd: &[f64], base: Option<&BaseProcess>) -> Vec<Moment> {
    let mut smoothed = vec![steps.last().unwrap().filtered.clone()];
    for k in (0..steps.len() - 1).rev() {
        let (now, next) = (&steps[k], &steps[k + 1]);
        let (f, _) = dense_process(now.filtered.dim(), next.t - now.t, psd, base);
        let gain_t = next.predicted.cov.clone().cholesky().unwrap().solve(&(&f * &now.filtered.cov));
        let gain = gain_t.transpose();
        let later = smoothed.last().unwrap();
        let mean = &now.filtered.mean + &gain * (&later.mean - &next.predicted.mean);
        let cov = &now.filtered.cov + &gain * (&later.cov - &next.predicted.cov) * &gain_t;
        smoothed.push(Moment::new(mean, cov));
    }
    smoothed.reverse();
    smoothed
}

fn assert_moments_close(got: &[Moment], want: &[Moment], what: &str) {
    for (k, (got, want)) in got.iter().zip(want).enumerate() {
        let mean_error = (&got.mean - &want.mean).amax() / (1.0 + want.mean.amax());
        let cov_error = (&got.cov - &want.cov).amax() / want.cov.amax();
        assert!(mean_error < 1e-9, "{what}, step {k}: smoothed mean differs by {mean_error:e}");
        assert!(cov_error < 1e-9, "{what}, step {k}: smoothed covariance differs by {cov_error:e}");
    }
}

fn check(name: &str, kf_sensor_sequence: &[usize], linearization_error: bool) {
    check_shape(name, kf_sensor_sequence, linearization_error, Shape::Chain);
}

fn check_shape(name: &str, kf_sensor_sequence: &[usize], linearization_error: bool, shape: Shape) {
    check_with(name, kf_sensor_sequence, linearization_error, None, shape);
    let base = BaseProcess { excursion: 0.4, acceleration: 2.0 };
    check_with(name, kf_sensor_sequence, linearization_error, Some(base), shape);
}

fn check_with(
    name: &str,
    kf_sensor_sequence: &[usize],
    linearization_error: bool,
    base: Option<BaseProcess>,
    shape: Shape,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let base_blocks = if base.is_some() { BASE_BLOCKS } else { 0 };
    let model = Arc::new(LinearModel::shaped(&mut rng, base_blocks, shape));
    let std = [DVector::from_element(6, 0.3), DVector::from_element(9, 0.2)];
    let params = linear_params(vec![2.0, 3.0, 5.0], &std, linearization_error, base);
    let n = model.dim();
    let initial = Moment::new(DVector::from_fn(n, |i, _| 0.1 * i as f64), DMatrix::identity(n, n) * 0.5);
    let algorithm = Algorithm::named(name, model.as_ref(), None, None).unwrap();
    let mut filter = Filter::new(model.clone(), algorithm, params.clone()).unwrap();
    let mut run = filter.start(initial.clone()).unwrap();
    let mut kf = initial;
    let r = [DMatrix::from_diagonal(&std[0].map(|v| v * v)), DMatrix::from_diagonal(&std[1].map(|v| v * v))];
    let mut t = 0.0;
    let (mut records, mut kalman) = (Vec::new(), Vec::new());
    for k in 0..60 {
        if k > 0 {
            let dt = rng.random_range(0.005..0.03);
            t += dt;
            kalman_predict(&mut kf, dt, &params.jerk_psd, base.as_ref());
        }
        let predicted = kf.clone();
        let z: Vec<f64> = (0..15).map(|_| rng.random_range(-1.0..1.0)).collect();
        let z_sensor = [DVector::from_column_slice(&z[..6]), DVector::from_column_slice(&z[6..])];
        for &s in kf_sensor_sequence {
            kalman_update(&mut kf, &model.full_h(s), &model.c[s], &r[s], &z_sensor[s]);
        }
        kalman.push(KalmanStep { t, predicted, filtered: kf.clone() });
        filter.advance(&mut run, t).unwrap();
        let predicted_mean = run.moment.mean.clone();
        filter.correct(&mut run, &z).unwrap();
        records.push(StepMoments { t, predicted_mean, filtered: run.moment.clone(), fresh: Vec::new() });
        let state = &run.moment;
        let mean_error = (&state.mean - &kf.mean).amax() / (1.0 + kf.mean.amax());
        let cov_error = (&state.cov - &kf.cov).amax() / kf.cov.amax();
        let name = format!("{name}, {shape:?}{}", if base.is_some() { ", free base" } else { "" });
        assert!(mean_error < 1e-9, "{name}, step {k}: mean differs from the Kalman filter by {mean_error:e}");
        assert!(cov_error < 1e-9, "{name}, step {k}: covariance differs from the Kalman filter by {cov_error:e}");
    }
    let name = format!("{name}, {shape:?}{}, smoothed", if base.is_some() { ", free base" } else { "" });
    let want = dense_rts(&kalman, &params.jerk_psd, base.as_ref());
    assert_moments_close(&smooth(&params.blocks(), &records).0, &want, &name);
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

/// On a tree the two sensors are as deep: the sweep sends "left" first (the model's order),
/// and `s2s1s2` counts it twice.
#[test]
fn on_a_tree_every_estimator_equals_the_kalman_filter() {
    check_shape("ukf", &[0, 1], true, Shape::Tree);
    for linearization_error in [true, false] {
        check_shape("s2s1", &[0, 1], linearization_error, Shape::Tree);
        check_shape("s2s1s2-replace", &[0, 1], linearization_error, Shape::Tree);
    }
    check_shape("s2s1s2", &[0, 1, 0], true, Shape::Tree);
}

/// Why an exact belief on a tree is dense: the Kalman filter's branches are not independent
/// given their common root. Each reading adds information over its own sensor's blocks only
/// (root and one branch), so from a prior with independent joints the information matrix's
/// block between the two branches stays zero through the readings; but a prediction integrates
/// out the previous root, which both branches' readings saw, and fills that block in. A belief
/// that keeps the branches independent given the root (a junction tree of root-to-leaf paths,
/// say) therefore cannot equal the Kalman filter, and an exact one updates a dense covariance.
#[test]
fn a_prediction_couples_the_branches_of_a_tree() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let model = LinearModel::shaped(&mut rng, 0, Shape::Tree);
    let n = model.dim();
    let r = [DMatrix::identity(6, 6) * 0.09, DMatrix::identity(9, 9) * 0.04];
    let psd = [2.0, 3.0, 5.0];
    let mut kf = Moment::new(DVector::zeros(n), DMatrix::identity(n, n) * 0.5);
    // The information matrix's largest entry between the branches' blocks (joints 1 and 2),
    // against its largest entry overall.
    let coupling = |x: &Moment| {
        let info = x.cov.clone().try_inverse().unwrap();
        info.view((3, 6), (3, 3)).amax() / info.amax()
    };
    let read = |kf: &mut Moment, rng: &mut ChaCha8Rng| {
        for s in 0..2 {
            let z = DVector::from_fn(model.h[s].nrows(), |_, _| rng.random_range(-1.0..1.0));
            kalman_update(kf, &model.full_h(s), &model.c[s], &r[s], &z);
        }
    };
    read(&mut kf, &mut rng);
    assert!(coupling(&kf) < 1e-12, "the readings alone coupled the branches: {:e}", coupling(&kf));
    kalman_predict(&mut kf, 0.01, &psd, None);
    read(&mut kf, &mut rng);
    // After one prediction at 100 Hz the block is some 5e-3 of the largest entry: small, and
    // far above the round-off the readings alone leave (below 1e-12).
    assert!(coupling(&kf) > 1e-6, "a prediction left the branches independent given the root: {:e}", coupling(&kf));
}

/// A re-acquisition's fresh start of joint 1 at step `RESTART`: its block of the prediction
/// replaced by a prior of its own, uncorrelated with everything. The smoothed moments must be
/// the marginals of the joint Gaussian of all the states given all the readings, under the
/// model the filter then follows: x_k = S (F x_{k-1} + w) + (I - S) f, f ~ N(m_f, D). The
/// steps are long enough that the information form, which inverts the process noise, keeps
/// its precision.
fn check_fresh_start(name: &str, kf_sensor_sequence: &[usize]) {
    const STEPS: usize = 30;
    const RESTART: usize = 18;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let model = Arc::new(LinearModel::random(&mut rng, 0));
    let std = [DVector::from_element(6, 0.3), DVector::from_element(9, 0.2)];
    let r = [DMatrix::from_diagonal(&std[0].map(|v| v * v)), DMatrix::from_diagonal(&std[1].map(|v| v * v))];
    let params = linear_params(vec![2.0, 3.0, 5.0], &std, true, None);
    let n = model.dim();
    let initial = Moment::new(DVector::from_fn(n, |i, _| 0.1 * i as f64), DMatrix::identity(n, n) * 0.5);
    let algorithm = Algorithm::named(name, model.as_ref(), None, None).unwrap();
    let mut filter = Filter::new(model.clone(), algorithm, params.clone()).unwrap();
    let mut run = filter.start(initial.clone()).unwrap();
    let fresh: Vec<(usize, f64, f64)> = vec![(3, 0.4, 0.2), (4, 0.0, 1.0), (5, 0.0, 4.0)];
    // The joint Gaussian in information form over all STEPS states.
    let big = n * STEPS;
    let mut information = DMatrix::zeros(big, big);
    let mut vector = DVector::zeros(big);
    let p0_inv = initial.cov.clone().try_inverse().unwrap();
    information.view_mut((0, 0), (n, n)).copy_from(&p0_inv);
    vector.rows_mut(0, n).copy_from(&(&p0_inv * &initial.mean));
    let (mut t, mut records) = (0.0, Vec::new());
    for k in 0..STEPS {
        if k > 0 {
            let dt = rng.random_range(0.05..0.2);
            t += dt;
            let (f, q) = dense_process(n, dt, &params.jerk_psd, None);
            let (mut keep, mut offset, mut sigma) = (DMatrix::identity(n, n), DVector::zeros(n), q.clone());
            if k == RESTART {
                for &(i, mean, _) in &fresh {
                    keep[(i, i)] = 0.0;
                    offset[i] = mean;
                }
                sigma = &keep * &q * &keep;
                for &(i, _, variance) in &fresh {
                    sigma[(i, i)] = variance;
                }
            }
            // The residual x_k - M x_{k-1} - b with M = S F, b = (I - S) m_f, covariance Sigma.
            let mut jacobian = DMatrix::zeros(n, big);
            jacobian.view_mut((0, (k - 1) * n), (n, n)).copy_from(&(-(&keep * &f)));
            jacobian.view_mut((0, k * n), (n, n)).fill_with_identity();
            let sigma_inv = sigma.try_inverse().unwrap();
            information += jacobian.transpose() * &sigma_inv * &jacobian;
            vector += jacobian.transpose() * &sigma_inv * offset;
        }
        let z: Vec<f64> = (0..15).map(|_| rng.random_range(-1.0..1.0)).collect();
        let z_sensor = [DVector::from_column_slice(&z[..6]), DVector::from_column_slice(&z[6..])];
        for &s in kf_sensor_sequence {
            let (h, r_inv) = (model.full_h(s), r[s].clone().try_inverse().unwrap());
            let mut block = information.view_mut((k * n, k * n), (n, n));
            block += h.transpose() * &r_inv * &h;
            let mut rows = vector.rows_mut(k * n, n);
            rows += h.transpose() * &r_inv * (&z_sensor[s] - &model.c[s]);
        }
        filter.advance(&mut run, t).unwrap();
        let mut record_fresh = Vec::new();
        if k == RESTART {
            let state = &mut run.moment;
            for &(i, mean, variance) in &fresh {
                state.cov.row_mut(i).fill(0.0);
                state.cov.column_mut(i).fill(0.0);
                state.cov[(i, i)] = variance;
                state.mean[i] = mean;
                record_fresh.push((i, variance));
            }
        }
        let predicted_mean = run.moment.mean.clone();
        filter.correct(&mut run, &z).unwrap();
        records.push(StepMoments { t, predicted_mean, filtered: run.moment.clone(), fresh: record_fresh });
    }
    let joint_cov = information.cholesky().unwrap().inverse();
    let joint_mean = &joint_cov * &vector;
    let want: Vec<Moment> = (0..STEPS)
        .map(|k| {
            Moment::new(joint_mean.rows(k * n, n).into_owned(), joint_cov.view((k * n, k * n), (n, n)).into_owned())
        })
        .collect();
    assert_moments_close(&smooth(&params.blocks(), &records).0, &want, &format!("{name}, fresh start"));
}

#[test]
fn a_fresh_start_is_smoothed_as_the_joint_gaussian_of_all_states() {
    check_fresh_start("ukf", &[0, 1]);
    check_fresh_start("s2s1", &[1, 0]);
    check_fresh_start("s2s1s2", &[1, 0, 1]);
    check_fresh_start("s2s1s2-replace", &[1, 0]);
}

/// Joints moved by white jerk of known densities, read by the linear sensors: from densities
/// ten times too large, the M-steps over each smoothed trajectory (the filter rerun with the
/// last estimate each time) converge to the true densities within their sampling error.
#[test]
fn expectation_maximization_finds_the_jerk_densities() {
    const STEPS: usize = 3000;
    let truth = [2.0, 3.0, 5.0];
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let model = Arc::new(LinearModel::random(&mut rng, 0));
    let n = model.dim();
    let normal = |rng: &mut ChaCha8Rng| -> f64 {
        // Box-Muller, from the same generator as the rest.
        let (u, v): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let std = [DVector::from_element(6, 0.05), DVector::from_element(9, 0.05)];
    let (mut x, mut t) = (DVector::<f64>::zeros(n), 0.0);
    let (mut times, mut readings) = (Vec::new(), Vec::new());
    for k in 0..STEPS {
        if k > 0 {
            let dt = rng.random_range(0.005..0.03);
            t += dt;
            let (f, q) = dense_process(n, dt, &truth, None);
            let w = DVector::from_fn(n, |_, _| normal(&mut rng));
            x = &f * &x + q.cholesky().unwrap().l() * w;
        }
        let mut z = Vec::new();
        for s in 0..2 {
            let clean = &model.h[s] * x.rows(0, model.h[s].ncols()) + &model.c[s];
            z.extend(clean.iter().zip(std[s].iter()).map(|(v, sd)| v + sd * normal(&mut rng)));
        }
        times.push(t);
        readings.push(z);
    }
    let mut psd = vec![20.0, 30.0, 50.0];
    for _ in 0..40 {
        let params = linear_params(psd.clone(), &std, true, None);
        let initial = Moment::new(DVector::zeros(n), DMatrix::identity(n, n));
        let algorithm = Algorithm::named("ukf", model.as_ref(), None, None).unwrap();
        let mut filter = Filter::new(model.clone(), algorithm, params.clone()).unwrap();
        let mut run = filter.start(initial).unwrap();
        let mut records = Vec::new();
        for (&t, z) in times.iter().zip(&readings) {
            filter.advance(&mut run, t).unwrap();
            let predicted_mean = run.moment.mean.clone();
            filter.correct(&mut run, z).unwrap();
            records.push(StepMoments { t, predicted_mean, filtered: run.moment.clone(), fresh: Vec::new() });
        }
        psd = smooth(&params.blocks(), &records).1.density().into_iter().map(Option::unwrap).collect();
    }
    for (j, (got, want)) in psd.iter().zip(truth).enumerate() {
        // The sampling error of a mean of 3 x 3000 chi-square terms is under 3 %.
        assert!((got / want - 1.0).abs() < 0.1, "joint {j}: {got} against {want}");
    }
}
