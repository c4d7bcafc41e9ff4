//! The temporal update against independent facts: the free base's stationary process against
//! its continuous dynamics (Lyapunov equation, matrix exponential, noise integral), and the
//! block-wise in-place covariance update against the dense product F P F^T + Q.

use limbtrack_core::estimators::process::{transition, white_jerk_covariance, BaseProcess, Blocks, BASE_BLOCKS};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BASE: BaseProcess = BaseProcess { excursion: 0.25, acceleration: 4.0 };

fn assert_close(got: &Matrix3<f64>, want: &Matrix3<f64>, tolerance: f64, what: &str) {
    let error = (got - want).amax() / want.amax();
    assert!(error < tolerance, "{what}: relative error {error:e}\n{got}\nagainst\n{want}");
}

#[test]
fn stationary_covariance_solves_the_lyapunov_equation() {
    let (a, p) = (BASE.dynamics(), BASE.stationary_covariance());
    let b = Vector3::new(0.0, 0.0, 1.0);
    let residual = a * p + p * a.transpose() + b * b.transpose() * BASE.jerk_psd();
    assert!(residual.amax() < 1e-9 * p.amax() * BASE.pole(), "A P + P A^T + Q_c = {residual}");
    assert!((p[(0, 0)].sqrt() - BASE.excursion).abs() < 1e-12);
    assert!((p[(2, 2)].sqrt() - BASE.acceleration).abs() < 1e-12);
}

#[test]
fn transition_is_the_matrix_exponential_of_the_dynamics() {
    for dt in [1e-3, 0.025, 0.4, 3.0] {
        assert_close(&BASE.transition(dt), &(BASE.dynamics() * dt).exp(), 1e-10, &format!("dt {dt}"));
    }
}

#[test]
fn noise_is_the_integral_of_the_driving_jerk() {
    let dt = 0.05;
    let steps = 20_000;
    let b = Vector3::new(0.0, 0.0, 1.0);
    let mut integral = Matrix3::zeros();
    for k in 0..steps {
        let s = (k as f64 + 0.5) * dt / steps as f64;
        let g = (BASE.dynamics() * s).exp() * b;
        integral += g * g.transpose() * (dt / steps as f64 * BASE.jerk_psd());
    }
    let q = BASE.noise(dt);
    for (got, exact) in q.iter().zip(integral.iter()) {
        assert!((got - exact).abs() < 1e-6 * exact.abs(), "{got:e} against {exact:e}\n{q}");
    }
    // Over a long gap the prediction forgets where the base was.
    assert_close(&BASE.noise(1e3), &BASE.stationary_covariance(), 1e-12, "long gap");
}

#[test]
fn block_update_equals_the_dense_product() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (joints, walks) = (4, 2);
    let blocks = joints + walks + BASE_BLOCKS;
    let n = 3 * blocks;
    let root = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let cov = &root * root.transpose();
    let mean = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
    let (jerk_psd, walk_psd) = ([2.0, 3.0, 5.0, 7.0], [1e-3, 2e-3]);
    let process = Blocks { jerk_psd: &jerk_psd, walk_psd: &walk_psd, base: Some(&BASE) };
    let dt = 0.02;
    let mut f = DMatrix::identity(n, n);
    let mut q = DMatrix::zeros(n, n);
    for b in 0..blocks {
        let (fb, qb) = if b < joints {
            (transition(dt), white_jerk_covariance(dt, jerk_psd[b]))
        } else if b < joints + walks {
            (Matrix3::identity(), Matrix3::identity() * walk_psd[b - joints] * dt)
        } else {
            (BASE.transition(dt), BASE.noise(dt))
        };
        f.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&fb);
        q.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&qb);
    }
    let (mut got_mean, mut got_cov) = (mean.clone(), cov.clone());
    process.predict_mean(&mut got_mean, dt);
    process.predict_covariance(&mut got_cov, dt);
    assert!((got_mean - &f * &mean).amax() < 1e-12);
    let want = &f * &cov * f.transpose() + q;
    assert!((got_cov - &want).amax() < 1e-12 * want.amax());
}

#[test]
fn a_base_process_without_spread_is_refused() {
    for (excursion, acceleration) in [(0.0, 1.0), (1.0, -1.0), (f64::NAN, 1.0), (1e-300, 1e300)] {
        assert!(BaseProcess { excursion, acceleration }.validate().is_err(), "{excursion}, {acceleration}");
    }
}
