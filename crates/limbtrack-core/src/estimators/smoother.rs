//! Rauch-Tung-Striebel backward pass over the moments of a forward pass. The temporal update
//! is linear (every block's transition A(dt) and noise R(dt) are exact), so the moments each
//! correction started from and ended with are all the backward pass needs: the measurement
//! model, whichever estimator linearized it, is not evaluated again. Derivation and the map
//! from equations to code: `docs/estimators.md`, "Smoothing".

use crate::error::Result;
use crate::estimators::process::{transition, Blocks};
use crate::gaussian::Moment;
use crate::linalg::{add_outer, factor, gemv, unwhiten_columns, whiten_columns};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use std::f64::consts::{PI, TAU};

/// What the backward pass keeps of one sample of the forward pass.
#[derive(Debug, Clone, PartialEq)]
pub struct StepMoments {
    pub t: f64,
    /// The mean the correction started from: the prediction from the sample before, as the
    /// caller left it (a re-acquisition replaces joints of it).
    pub predicted_mean: DVector<f64>,
    /// The correction's result, its mean before any 2 pi wrap of the angles, so that it
    /// differs from `predicted_mean` by the correction alone.
    pub filtered: Moment,
    /// State components whose prediction the caller replaced by a fresh start, uncorrelated
    /// with every other component and with the past, and the variance it gave each.
    pub fresh: Vec<(usize, f64)>,
}

impl StepMoments {
    pub fn zeros(dim: usize) -> Self {
        StepMoments { t: 0.0, predicted_mean: DVector::zeros(dim), filtered: Moment::zeros(dim), fresh: Vec::new() }
    }
}

/// The step from one sample to the next as the backward pass sees it. Readings after the
/// step do not change it, so a fixed-lag smoother computes it once.
#[derive(Debug, Clone)]
pub struct Interval {
    /// P' = A P A^T + R over the step, as the next correction started from it.
    pub predicted_cov: DMatrix<f64>,
    /// The smoothing gain G = C P'^-1, C = P A^T S being the covariance of the state at the
    /// earlier sample with the prediction at the later one (S zeroes the components started
    /// afresh).
    pub gain: DMatrix<f64>,
}

impl Interval {
    pub fn zeros(dim: usize) -> Self {
        Interval { predicted_cov: DMatrix::zeros(dim, dim), gain: DMatrix::zeros(dim, dim) }
    }
}

/// One step of the backward pass: from a sample to the next, whose smoothed moment is known.
#[derive(Debug, Clone, Copy)]
pub struct BackStep<'a> {
    pub interval: &'a Interval,
    pub from: &'a StepMoments,
    pub next: &'a StepMoments,
    pub next_smoothed: &'a Moment,
}

/// Storage of the backward pass.
#[derive(Debug, Clone)]
pub struct Backward {
    factor: DMatrix<f64>,
    correction: Correction,
    /// The prediction to a time between two samples, and its gain.
    between: Moment,
    between_gain: DMatrix<f64>,
}

#[derive(Debug, Clone)]
struct Correction {
    innovation: DVector<f64>,
    difference: DMatrix<f64>,
    product: DMatrix<f64>,
}

impl Backward {
    pub fn new(dim: usize) -> Self {
        let square = || DMatrix::zeros(dim, dim);
        Backward {
            factor: square(),
            correction: Correction { innovation: DVector::zeros(dim), difference: square(), product: square() },
            between: Moment::zeros(dim),
            between_gain: square(),
        }
    }

    /// The step from `from` to `next`: P' and the gain G = P A^T S P'^-1, by a Cholesky factor
    /// L of P' and two triangular solves, G = (C L^-T) L^-1.
    pub fn interval(
        &mut self,
        blocks: &Blocks,
        from: &StepMoments,
        next: &StepMoments,
        out: &mut Interval,
    ) -> Result<()> {
        let dt = next.t - from.t;
        let dim = from.filtered.dim();
        out.gain.copy_from(&from.filtered.cov);
        blocks.transition_columns(&mut out.gain, dt);
        out.predicted_cov.copy_from(&out.gain);
        blocks.transition_rows(out.predicted_cov.as_mut_slice(), dim, dt);
        blocks.add_noise(&mut out.predicted_cov, dt);
        for &(i, variance) in &next.fresh {
            // A fresh start: its row and column of P' hold only its variance, and its column
            // of C (its covariance with the earlier state) is zero.
            out.predicted_cov.row_mut(i).fill(0.0);
            out.predicted_cov.column_mut(i).fill(0.0);
            out.predicted_cov[(i, i)] = variance;
        }
        gain(&mut self.factor, &out.predicted_cov, &next.fresh, &mut out.gain)
    }

    /// The smoothed moment at the step's earlier sample from the smoothed moment at the later:
    /// x^s = x + G (x^s' - x'), P^s = P + G (P^s' - P') G^T.
    pub fn smooth(&mut self, step: &BackStep<'_>, out: &mut Moment) {
        self.correction.apply(&step.interval.gain, &step.from.filtered, step, out);
    }

    /// The smoothed moment at a time `at` strictly between `from`'s sample and `next`'s: the
    /// prediction to `at`, N(A(a) x, A(a) P A(a)^T + R(a)) with a = at - from.t, corrected as
    /// a sample's is, with P(at) A(b)^T S, the covariance of x(at) with the prediction at
    /// `next`, b = next.t - at. Since A(b) A(a) = A(dt) and A(b) R(a) A(b)^T + R(b) = R(dt),
    /// `interval`'s P' is the prediction from `at` as well.
    pub fn interpolate(&mut self, blocks: &Blocks, step: &BackStep<'_>, at: f64, out: &mut Moment) -> Result<()> {
        let BackStep { interval, from, next, .. } = *step;
        self.between.mean.copy_from(&from.filtered.mean);
        self.between.cov.copy_from(&from.filtered.cov);
        blocks.predict_mean(&mut self.between.mean, at - from.t);
        blocks.predict_covariance(&mut self.between.cov, at - from.t);
        self.between_gain.copy_from(&self.between.cov);
        blocks.transition_columns(&mut self.between_gain, next.t - at);
        gain(&mut self.factor, &interval.predicted_cov, &next.fresh, &mut self.between_gain)?;
        self.correction.apply(&self.between_gain, &self.between, step, out);
        Ok(())
    }
}

/// C <- C S P'^-1, with `factor_storage` for the Cholesky factor of P'.
fn gain(
    factor_storage: &mut DMatrix<f64>,
    predicted_cov: &DMatrix<f64>,
    fresh: &[(usize, f64)],
    cross: &mut DMatrix<f64>,
) -> Result<()> {
    for &(i, _) in fresh {
        cross.column_mut(i).fill(0.0);
    }
    factor(predicted_cov, factor_storage, "predicted covariance")?;
    whiten_columns(factor_storage, cross);
    unwhiten_columns(factor_storage, cross);
    Ok(())
}

impl Correction {
    /// out = prior + G (x^s' - x'), prior's P + G (P^s' - P') G^T.
    fn apply(&mut self, gain: &DMatrix<f64>, prior: &Moment, step: &BackStep<'_>, out: &mut Moment) {
        let BackStep { interval, next, next_smoothed, .. } = *step;
        let dim = prior.dim();
        self.innovation.copy_from(&next_smoothed.mean);
        self.innovation -= &next.predicted_mean;
        out.mean.copy_from(&prior.mean);
        gemv(out.mean.as_mut_slice(), gain.as_slice(), 0, dim, self.innovation.as_slice(), 1.0);
        self.difference.copy_from(&next_smoothed.cov);
        self.difference -= &interval.predicted_cov;
        self.product.fill(0.0);
        for (column, d) in
            self.product.as_mut_slice().chunks_exact_mut(dim).zip(self.difference.as_slice().chunks_exact(dim))
        {
            gemv(column, gain.as_slice(), 0, dim, d, 1.0);
        }
        // G D G^T is symmetric, and so, exactly, is its sum with the prior's.
        out.cov.copy_from(&prior.cov);
        add_outer(&mut out.cov, &self.product, gain, 1.0);
    }
}

/// What a smoothed trajectory says of each joint's white-jerk density: the statistics of the
/// M-step of expectation maximization over the density (`docs/estimators.md`, "Estimating
/// the jerk density"). Over each step, the jerk's increment to a joint's block is
/// w = x' - A x, of covariance psd Q1(dt) (Q1 the noise of unit density), so the expected
/// log-likelihood is highest at psd = mean over steps of tr(Q1^-1 E[w w^T]) / 3, E taken
/// under the smoothed distribution of the two consecutive states.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JerkEvidence {
    /// Per joint: the sum over steps of tr(Q1^-1 E[w w^T]), and the number of steps.
    energy: Vec<f64>,
    steps: Vec<usize>,
}

impl JerkEvidence {
    pub fn new(joints: usize) -> Self {
        JerkEvidence { energy: vec![0.0; joints], steps: vec![0; joints] }
    }

    /// Adds the step of `step`, `smoothed` being the smoothed moment at its earlier sample.
    /// E[w w^T] = d d^T + P's - C A^T - A C^T + A Ps A^T, with d the difference of the
    /// smoothed means and C = Cov(x', x) = P's G^T, the smoothed covariance of the later
    /// state times the step's gain. A joint started afresh at the later sample, which the
    /// process did not carry there, adds nothing.
    pub fn add(&mut self, step: &BackStep<'_>, smoothed: &Moment) {
        let dt = step.next.t - step.from.t;
        if !(dt > 0.0) {
            return;
        }
        let a = transition(dt);
        let information = unit_jerk_information(dt);
        let (later, gain) = (step.next_smoothed, &step.interval.gain);
        let dim = smoothed.dim();
        for j in 0..self.energy.len() {
            if step.next.fresh.iter().any(|&(i, _)| i / 3 == j) {
                continue;
            }
            let r = 3 * j;
            let block = |m: &DVector<f64>| Vector3::new(m[r], m[r + 1], m[r + 2]);
            let mut d = block(&later.mean) - a * block(&smoothed.mean);
            // The angles are wrapped into their ranges between samples: a turn by 2 pi is
            // no motion.
            d[0] = (d[0] + PI).rem_euclid(TAU) - PI;
            let mut c = Matrix3::zeros();
            for l in 0..dim {
                let (p, g) = (later.cov.column(l), gain.column(l));
                for u in 0..3 {
                    for v in 0..3 {
                        c[(u, v)] += p[r + u] * g[r + v];
                    }
                }
            }
            let p_later = later.cov.fixed_view::<3, 3>(r, r);
            let p_earlier = smoothed.cov.fixed_view::<3, 3>(r, r);
            let e = d * d.transpose() + p_later - c * a.transpose() - a * c.transpose() + a * p_earlier * a.transpose();
            self.energy[j] += (information * e).trace();
            self.steps[j] += 1;
        }
    }

    /// Per joint, the density the evidence gives [rad^2/s^5]; `None` for a joint that no step
    /// carried.
    pub fn density(&self) -> Vec<Option<f64>> {
        self.energy.iter().zip(&self.steps).map(|(&e, &k)| (k > 0).then(|| e / (3 * k) as f64)).collect()
    }
}

/// Q1(dt)^-1, the inverse of the noise of unit white-jerk density over `dt`, in closed form:
/// Q1 spans twelve orders of magnitude at 100 Hz, too many to invert numerically.
pub fn unit_jerk_information(dt: f64) -> Matrix3<f64> {
    let (t2, t3) = (dt * dt, dt * dt * dt);
    let (t4, t5) = (t2 * t2, t2 * t3);
    Matrix3::new(
        720.0 / t5,
        -360.0 / t4,
        60.0 / t3,
        -360.0 / t4,
        192.0 / t3,
        -36.0 / t2,
        60.0 / t3,
        -36.0 / t2,
        9.0 / dt,
    )
}
