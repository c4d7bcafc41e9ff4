//! Gaussian machinery against independent facts: the UT is exact on linear maps, canonical and
//! moment forms round-trip, canonical marginalization equals moment marginalization, and the
//! white-jerk covariance equals a numerical integral of the continuous model.

use limbtrack_core::estimators::process::{transition, white_jerk_covariance};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::unscented::{transform, UtParams};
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
        })
        .unwrap();
        let mean_error = (&out.mean - (&h * &x.mean + &b)).amax();
        let cov_error = max_abs(&(&out.cov - &h * &x.cov * h.transpose()));
        let cross_error = max_abs(&(&out.cross - &x.cov * h.transpose()));
        let scale = 1e-9 / params.alpha.powi(2);
        assert!(mean_error < scale, "{params:?}: mean error {mean_error:e}");
        assert!(cov_error < scale, "{params:?}: covariance error {cov_error:e}");
        assert!(cross_error < scale, "{params:?}: cross-covariance error {cross_error:e}");
    }
}

#[test]
fn canonical_and_moment_forms_round_trip() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x = random_gaussian(&mut rng, 9);
    let canonical = x.to_canonical().unwrap();
    assert!(max_abs(&(&canonical.info_matrix * &x.cov - DMatrix::identity(9, 9))) < 1e-10);
    assert!((&canonical.info_vector - &canonical.info_matrix * &x.mean).amax() < 1e-10);
    let back = canonical.to_moment().unwrap();
    assert!((&back.mean - &x.mean).amax() < 1e-10);
    assert!(max_abs(&(&back.cov - &x.cov)) < 1e-10);
    assert_eq!(back.cov, back.cov.transpose(), "conversion must give a symmetric covariance");
}

#[test]
fn canonical_marginalization_equals_moment_marginalization() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x = random_gaussian(&mut rng, 15);
    for keep in [vec![0, 1, 2, 3, 4, 5, 6, 7, 8], vec![2, 5, 11, 14], (0..15).collect()] {
        let from_canonical = x.to_canonical().unwrap().marginalize(&keep).unwrap().to_moment().unwrap();
        let from_moment = x.marginal(&keep);
        assert!((&from_canonical.mean - &from_moment.mean).amax() < 1e-9, "keep {keep:?}");
        assert!(max_abs(&(&from_canonical.cov - &from_moment.cov)) < 1e-9, "keep {keep:?}");
    }
}

#[test]
fn a_covariance_that_is_not_positive_definite_is_a_clear_error() {
    let bad = Moment::new(DVector::zeros(3), DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, -1.0, 1.0])));
    let message = bad.to_canonical().unwrap_err().to_string();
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
    assert!((q - integral * psd).amax() < 1e-9 * q.amax());
}
