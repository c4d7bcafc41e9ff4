//! What one message is, checked on the nonlinear arm against formulas written out here.
//!
//! With the linearization error in its noise (the default), the message of a sensor over the
//! joints A moves the belief as the UKF update of that sensor over the marginal of A would,
//! and every other state follows by linear regression on A: mu_B += P_BA P_AA^-1 dmu_A and
//! P -= G (P_AA - P'_AA) G^T with G = P[:, A] P_AA^-1. Without it (the seed's form), the same
//! sensor gives a different belief, so the check tells the two forms apart; in a linear model
//! (`tests/linear_gaussian.rs`) they coincide.

use limbtrack_core::estimators::{Algorithm, Filter, FilterParams, Reapply, Schedule};
use limbtrack_core::gaussian::Moment;
use limbtrack_core::measurement::{angles_first, block_indices};
use limbtrack_core::unscented::Unscented;
use limbtrack_core::{MeasurementModel, Model};
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

fn belief(rng: &mut ChaCha8Rng, n: usize) -> Moment {
    let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-0.2..0.2));
    let mean =
        DVector::from_fn(n, |i, _| if i % 3 == 0 { rng.random_range(0.2..1.0) } else { rng.random_range(-1.0..1.0) });
    Moment::new(mean, &a * a.transpose() + DMatrix::identity(n, n) * 0.01)
}

/// The UKF update of sensor `s` over the marginal of its states, extended to the rest of the
/// state by regression.
fn reference(model: &impl MeasurementModel, params: &FilterParams, s: usize, prior: &Moment, z: &[f64]) -> Moment {
    let at = block_indices(model.depends_on(s));
    let m = model.sensor_dim(s);
    let mean_a = DVector::from_iterator(at.len(), at.iter().map(|&i| prior.mean[i]));
    let p_a = DMatrix::from_fn(at.len(), at.len(), |r, c| prior.cov[(at[r], at[c])]);
    let mut ut = Unscented::new(at.len(), m, &params.ut, &angles_first(model.depends_on(s), model.n_joints())).unwrap();
    let mut scratch = Default::default();
    ut.transform(&mean_a, &p_a, |x, out| model.predict(s, x, out, &mut scratch)).unwrap();
    let r = DMatrix::from_diagonal(&params.measurement_std[s].map(|v| v * v));
    let innovation_cov = &ut.out.cov + r;
    let gain = &ut.out.cross * innovation_cov.clone().try_inverse().unwrap();
    let nu = DVector::from_column_slice(z) - &ut.out.mean;
    let d_mean_a = &gain * nu;
    let d_cov_a = &gain * innovation_cov * gain.transpose();
    let n = prior.dim();
    let p_xa = DMatrix::from_fn(n, at.len(), |r, c| prior.cov[(r, at[c])]);
    let regression = p_xa * p_a.try_inverse().unwrap();
    let mean = &prior.mean + &regression * d_mean_a;
    let cov = &prior.cov - &regression * d_cov_a * regression.transpose();
    Moment::new(mean, cov)
}

fn one_message(
    model: &Arc<impl MeasurementModel>,
    params: &FilterParams,
    s: usize,
    prior: &Moment,
    z: &[f64],
) -> Moment {
    let schedule = Schedule { sensors: vec![s], reapply: Reapply::Add };
    let mut filter = Filter::new(model.clone(), Algorithm::MessagePassing(schedule), params.clone()).unwrap();
    let mut run = filter.start(prior.clone()).unwrap();
    filter.step(&mut run, 0.0, z).unwrap();
    run.moment.clone()
}

fn difference(a: &Moment, b: &Moment) -> f64 {
    (&a.mean - &b.mean).amax().max((&a.cov - &b.cov).amax())
}

#[test]
fn a_message_is_the_ukf_over_its_states_extended_by_regression() {
    let model = Model::builtin("arm5").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for bias in [false, true] {
        let graph = Arc::new(limbtrack_core::imu::ImuGraph::new(model.chain.clone(), bias, false));
        let mut params = FilterParams::from_model(&model);
        if bias {
            params.walk_psd = vec![1e-6; 2];
        }
        let n = 3 * graph.n_blocks();
        for s in 0..graph.n_sensors() {
            let prior = belief(&mut rng, n);
            // A reading some way off the prediction, so the update is far from negligible.
            let mut z = vec![0.0; graph.measurement_dim()];
            graph.predict_all(prior.mean.as_slice(), &mut z, &mut Default::default());
            let offset = graph.measurement_offset(s);
            let z: Vec<f64> =
                z[offset..offset + graph.sensor_dim(s)].iter().map(|v| v + rng.random_range(-0.3..0.3)).collect();
            let mut full = vec![f64::NAN; graph.measurement_dim()];
            full[offset..offset + z.len()].copy_from_slice(&z);
            let expected = reference(graph.as_ref(), &params, s, &prior, &z);
            let name = graph.sensor_name(s).to_string();
            // The other sensor's reading is NaN: a filter whose schedule leaves it out never
            // reads it.
            let got = one_message(&graph, &params, s, &prior, &full);
            let error = difference(&got, &expected);
            assert!(error < 1e-9, "{name}, bias {bias}: differs from the regressed UKF by {error:e}");
            params.linearization_error = false;
            let seed_form = one_message(&graph, &params, s, &prior, &full);
            params.linearization_error = true;
            let gap = difference(&seed_form, &expected);
            assert!(gap > 1e-4, "{name}, bias {bias}: the seed's form is indistinguishable ({gap:e})");
        }
    }
}

/// On a free base, one pass of added messages is linearized at the step's prior, each
/// sensor's as the UKF linearizes it, so the belief it leaves is the product of the same
/// factors whatever the order they are sent in. Linearized each at the belief the messages
/// before it moved, as on a fixed base, the sensors sent later see a different point, and
/// the order shows.
#[test]
fn a_pass_of_messages_is_linearized_at_the_prior_whatever_its_order() {
    let model = Model::builtin("arm5").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    for free_base in [true, false] {
        order_of_a_pass(&model, &mut rng, free_base);
    }
}

fn order_of_a_pass(model: &Model, rng: &mut ChaCha8Rng, free_base: bool) {
    let graph = Arc::new(limbtrack_core::imu::ImuGraph::new(model.chain.clone(), true, free_base));
    let mut params = FilterParams::from_model(model);
    params.base = free_base.then_some(limbtrack_core::estimators::process::DEFAULT_BASE);
    params.walk_psd = vec![1e-6; 2];
    let n = 3 * graph.n_blocks();
    for _ in 0..3 {
        let prior = belief(rng, n);
        let mut z = vec![0.0; graph.measurement_dim()];
        graph.predict_all(prior.mean.as_slice(), &mut z, &mut Default::default());
        z.iter_mut().for_each(|v| *v += rng.random_range(-0.3..0.3));
        let after = |sensors: Vec<usize>| {
            let schedule = Schedule { sensors, reapply: Reapply::Add };
            let mut filter = Filter::new(graph.clone(), Algorithm::MessagePassing(schedule), params.clone()).unwrap();
            let mut run = filter.start(prior.clone()).unwrap();
            filter.step(&mut run, 0.0, &z).unwrap();
            run.moment.clone()
        };
        let (leaf_first, root_first) = (after(vec![1, 0]), after(vec![0, 1]));
        let moved = difference(&leaf_first, &prior);
        let error = difference(&leaf_first, &root_first);
        assert!(moved > 1e-3, "the readings should move the belief: {moved:e}");
        if free_base {
            assert!(error < 1e-9 * (1.0 + moved), "the order of a pass changes its belief by {error:e}");
        } else {
            assert!(error > 1e-6, "on a fixed base the second message sees the first's belief: {error:e}");
        }
    }
}
