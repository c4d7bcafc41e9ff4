//! Gaussian machinery against independent facts: the UT is exact on linear maps, a message
//! multiplied into a moment-form belief gives the sum of the two canonical forms (seed eq. 11-12,
//! 16), any sigma-point factorization order is exact on a linear map, and the white-jerk
//! covariance equals a numerical integral of the continuous model.

use limbtrack_core::estimators::message_passing::{runs, Message};
use limbtrack_core::estimators::process::{transition, white_jerk_covariance};
use limbtrack_core::gaussian::{cholesky_factor, Conditioner, Moment};
use limbtrack_core::unscented::{Transformed, Unscented, UtParams};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_gaussian(rng: &mut ChaCha8Rng, n: usize) -> Moment {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let cov = &a * a.transpose() + DMatrix::identity(n, n) * 0.1;
    Moment::new(DVector::from_fn(n, |_, _| rng.random_range(-2.0..2.0)), cov)
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |acc, v| acc.max(v.abs()))
}

/// The unscented transform of `x` through `f`, factored in the natural order.
fn transform(x: &Moment, params: &UtParams, m: usize, f: impl FnMut(&[f64], &mut [f64])) -> Transformed {
    let order: Vec<usize> = (0..x.dim()).collect();
    let mut ut = Unscented::new(x.dim(), m, params, &order).unwrap();
    ut.transform(&x.mean, &x.cov, f).unwrap();
    ut.out
}

#[test]
fn unscented_transform_is_exact_on_linear_maps() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for params in [
        UtParams::default(),
        UtParams { alpha: 1e-3, beta: 2.0, kappa: 0.0 },
        UtParams { alpha: 0.5, beta: 0.0, kappa: 1.0 },
    ] {
        let x = random_gaussian(&mut rng, 7);
        let h = DMatrix::from_fn(4, 7, |_, _| rng.random_range(-1.0..1.0));
        let b = DVector::from_fn(4, |_, _| rng.random_range(-1.0..1.0));
        let out = transform(&x, &params, 4, |xs, z| {
            let zv = &h * DVector::from_column_slice(xs) + &b;
            z.copy_from_slice(zv.as_slice());
        });
        let mean_error = (&out.mean - (&h * &x.mean + &b)).amax();
        let cov_error = max_abs(&(&out.cov - &h * &x.cov * h.transpose()));
        let cross_error = max_abs(&(&out.cross - &x.cov * h.transpose()));
        let scale = 1e-9 / params.alpha.powi(2);
        assert!(mean_error < scale, "{params:?}: mean error {mean_error:e}");
        assert!(cov_error < scale, "{params:?}: covariance error {cov_error:e}");
        assert!(cross_error < scale, "{params:?}: cross-covariance error {cross_error:e}");
    }
}

/// The moment-form product of a belief with a message (the matrix inversion lemma, what the
/// estimators do) equals the product of their canonical forms, Y = P^-1 + H^T R^-1 H over the
/// message's states and y = P^-1 mu + H^T R^-1 y_m, converted back by plain inversion: the
/// identity message passing rests on.
#[test]
fn moment_form_product_equals_canonical_product() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (n, m) = (7, 4);
    let at = [1, 2, 4, 6];
    let mut belief = random_gaussian(&mut rng, n);
    let r = DMatrix::from_fn(m, m, |_, _| rng.random_range(-1.0..1.0));
    let message = Message {
        h_t: DMatrix::from_fn(at.len(), m, |_, _| rng.random_range(-1.0..1.0)),
        noise: &r * r.transpose() + DMatrix::identity(m, m) * 0.2,
        y: DVector::from_fn(m, |_, _| rng.random_range(-1.0..1.0)),
    };
    let mut h = DMatrix::zeros(m, n);
    for (a, &i) in at.iter().enumerate() {
        h.set_column(i, &message.h_t.row(a).transpose());
    }
    let r_inv = message.noise.clone().try_inverse().unwrap();
    let p_inv = belief.cov.clone().try_inverse().unwrap();
    let info_matrix = &p_inv + h.transpose() * &r_inv * &h;
    let info_vector = &p_inv * &belief.mean + h.transpose() * &r_inv * &message.y;
    let cov = info_matrix.try_inverse().unwrap();
    let mean = &cov * info_vector;
    let mut conditioner = Conditioner::new(n, m);
    let (mut cross, mut s, mut nu) = (DMatrix::zeros(n, m), DMatrix::zeros(m, m), DVector::zeros(m));
    message.multiply_into(&mut belief, &runs(&at), &mut conditioner, &mut cross, &mut s, &mut nu).unwrap();
    assert!((&belief.mean - &mean).amax() < 1e-10);
    assert!(max_abs(&(&belief.cov - &cov)) < 1e-10);
    assert_eq!(belief.cov, belief.cov.transpose(), "the product's covariance is exactly symmetric");
}

/// Any factorization order gives the same exact moments on a linear map, and the statistical
/// linearization P^-1 P_xz recovers the map itself.
#[test]
fn unscented_transform_in_any_order_is_exact_and_recovers_a_linear_map() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x = random_gaussian(&mut rng, 7);
    let h = DMatrix::from_fn(4, 7, |_, _| rng.random_range(-1.0..1.0));
    let map = |xs: &[f64], z: &mut [f64]| z.copy_from_slice((&h * DVector::from_column_slice(xs)).as_slice());
    for order in [vec![0, 1, 2, 3, 4, 5, 6], vec![3, 0, 6, 1, 5, 2, 4], vec![6, 5, 4, 3, 2, 1, 0]] {
        let mut ut = Unscented::new(7, 4, &UtParams::default(), &order).unwrap();
        ut.transform(&x.mean, &x.cov, map).unwrap();
        assert!((&ut.out.mean - &h * &x.mean).amax() < 1e-9, "order {order:?}");
        assert!(max_abs(&(&ut.out.cov - &h * &x.cov * h.transpose())) < 1e-9, "order {order:?}");
        assert!(max_abs(&(&ut.out.cross - &x.cov * h.transpose())) < 1e-9, "order {order:?}");
        let mut h_t = DMatrix::zeros(7, 4);
        ut.linearization(&mut h_t);
        assert!(max_abs(&(h_t - h.transpose())) < 1e-9, "order {order:?}");
    }
    assert!(Unscented::new(3, 1, &UtParams::default(), &[0, 0, 2]).is_err());
}

#[test]
fn a_covariance_that_is_not_positive_definite_is_a_clear_error() {
    let bad = Moment::new(DVector::zeros(3), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, -1.0, 1.0])));
    let message = cholesky_factor(&bad.cov, "covariance").unwrap_err().to_string();
    assert!(message.contains("covariance is not positive definite"), "{message}");
}

#[test]
fn white_jerk_covariance_matches_the_continuous_integral() {
    let (dt, psd) = (0.013, 7.0);
    let steps = 20_000;
    let b = Vector3::new(0.0, 0.0, 1.0);
    let mut integral = Matrix3::zeros();
    for k in 0..steps {
        let s = (k as f64 + 0.5) * dt / steps as f64;
        let g = transition(s) * b;
        integral += g * g.transpose() * (dt / steps as f64);
    }
    let q = white_jerk_covariance(dt, psd);
    // Entry by entry: the entries span dt^5/20 to dt, so a bound relative to the largest would
    // let a wrong dt^5 coefficient through. The midpoint rule is good to ~1e-9 of each.
    for (got, exact) in q.iter().zip((integral * psd).iter()) {
        assert!((got - exact).abs() < 1e-7 * exact.abs(), "{got:e} against {exact:e}\n{q}");
    }
}
