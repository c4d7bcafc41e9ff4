//! Scaled unscented transform (Wan & van der Merwe, seed ref. [9]): sigma points of a Gaussian,
//! pushed through a nonlinear map, give the predicted mean, its covariance and the
//! state-measurement cross-covariance P_xz (the `Y_xz` of seed eq. 14-23).

use crate::error::{Error, Result};
use crate::linalg::{factor, gemv, mirror_lower, unwhiten_columns, whiten_columns};
use nalgebra::{DMatrix, DVector};

/// Sigma-point scaling: spread `alpha`, prior-shape `beta`, secondary scaling `kappa`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtParams {
    pub alpha: f64,
    pub beta: f64,
    pub kappa: f64,
}

impl Default for UtParams {
    /// alpha = 1, kappa = 0 put the points at +-sqrt(n) sigma with equal positive weights and a
    /// zero-weight centre for the mean, so no negative weight can break positive definiteness;
    /// beta = 2 is optimal for a Gaussian prior.
    fn default() -> Self {
        UtParams { alpha: 1.0, beta: 2.0, kappa: 0.0 }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SigmaWeights {
    pub mean_center: f64,
    pub cov_center: f64,
    pub other: f64,
    /// sqrt(n + lambda): distance of the points from the mean in units of the Cholesky factor.
    pub spread: f64,
}

impl UtParams {
    pub fn validate(&self) -> Result<()> {
        if !(self.alpha.is_finite() && self.alpha > 0.0 && self.beta.is_finite() && self.kappa.is_finite()) {
            return Err(Error::Input(format!(
                "unscented parameters need alpha > 0 and finite beta, kappa; got {self:?}"
            )));
        }
        Ok(())
    }

    pub fn weights(&self, n: usize) -> Result<SigmaWeights> {
        let n_f = n as f64;
        let lambda = self.alpha * self.alpha * (n_f + self.kappa) - n_f;
        let c = n_f + lambda;
        if c <= 0.0 {
            return Err(Error::Input(format!(
                "unscented parameters give n + lambda = {c} <= 0 for dimension {n}; raise alpha or kappa"
            )));
        }
        Ok(SigmaWeights {
            mean_center: lambda / c,
            cov_center: lambda / c + 1.0 - self.alpha * self.alpha + self.beta,
            other: 0.5 / c,
            spread: c.sqrt(),
        })
    }
}

/// Result of the unscented transform of x ~ N(mean, cov) through z = f(x).
#[derive(Debug, Clone, PartialEq)]
pub struct Transformed {
    pub mean: DVector<f64>,
    /// Covariance of z, without any measurement noise.
    pub cov: DMatrix<f64>,
    /// Cross-covariance P_xz (n x m).
    pub cross: DMatrix<f64>,
}

/// Preallocated storage of the unscented transform for one input dimension n and one output
/// dimension m, so a transform per sample costs no allocation.
///
/// The sigma points are the mean plus and minus the columns of a Cholesky factor of the
/// covariance taken in a chosen `order` of the coordinates (any square root gives the UT its
/// guarantees). The factor is lower triangular, so the points along the columns of the later
/// coordinates leave the earlier ones at their mean: with the joint angles first, most points
/// share the mean posture, and a model that reuses the work of a posture it has seen (the
/// chain's trigonometry and rotations) does that work for a few points only. The points along
/// later columns are evaluated first, so the shared posture comes in one run.
#[derive(Debug, Clone)]
pub struct Unscented {
    order: Vec<usize>,
    /// sqrt(n + lambda).
    spread: f64,
    /// Per sigma point, its weight in the mean and in the covariance.
    mean_weights: Vec<f64>,
    cov_weights: Vec<f64>,
    permuted: DMatrix<f64>,
    /// Cholesky factor of the permuted covariance (L below the diagonal, L^T above).
    sqrt: DMatrix<f64>,
    point: Vec<f64>,
    /// The input's mean.
    centre: Vec<f64>,
    /// Readings, then their deviations from the predicted mean, one column per point:
    /// column 0 is the mean's, 1 + j and 1 + n + j those of the points along column j of L.
    readings: DMatrix<f64>,
    /// Column j: the reading along column j of L minus the one against it (m x n).
    spread_readings: DMatrix<f64>,
    /// P_zz row storage, one value per point.
    row: Vec<f64>,
    /// P_xz^T in factor order (m x n), and storage of its size.
    cross_t: DMatrix<f64>,
    solved: DMatrix<f64>,
    pub out: Transformed,
}

impl Unscented {
    /// `order` lists the n coordinates in the order the covariance is factored in.
    pub fn new(n: usize, m: usize, params: &UtParams, order: &[usize]) -> Result<Self> {
        let mut sorted = order.to_vec();
        sorted.sort_unstable();
        if sorted != (0..n).collect::<Vec<_>>() {
            return Err(Error::Input(format!("unscented transform: {order:?} is not an order of 0..{n}")));
        }
        let weights = params.weights(n)?;
        let count = 2 * n + 1;
        let weighted = |centre: f64| (0..count).map(|k| if k == 0 { centre } else { weights.other }).collect();
        Ok(Unscented {
            order: order.to_vec(),
            spread: weights.spread,
            mean_weights: weighted(weights.mean_center),
            cov_weights: weighted(weights.cov_center),
            permuted: DMatrix::zeros(n, n),
            sqrt: DMatrix::zeros(n, n),
            point: vec![0.0; n],
            centre: vec![0.0; n],
            readings: DMatrix::zeros(m, count),
            spread_readings: DMatrix::zeros(m, n),
            row: vec![0.0; count],
            cross_t: DMatrix::zeros(m, n),
            solved: DMatrix::zeros(m, n),
            out: Transformed { mean: DVector::zeros(m), cov: DMatrix::zeros(m, m), cross: DMatrix::zeros(n, m) },
        })
    }

    /// Transforms N(mean, cov) through `f`, leaving the result in `self.out`.
    pub fn transform(
        &mut self,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        f: impl FnMut(&[f64], &mut [f64]),
    ) -> Result<()> {
        self.gather(mean, cov, |i| i);
        self.propagate(f)
    }

    /// Transforms the marginal over the states `at` of N(mean, cov) through `f`: the same as
    /// [`Unscented::transform`] of that marginal, read straight into factor order.
    pub fn transform_marginal(
        &mut self,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        at: &[usize],
        f: impl FnMut(&[f64], &mut [f64]),
    ) -> Result<()> {
        self.gather(mean, cov, |i| at[i]);
        self.propagate(f)
    }

    /// Reads the input's mean and its covariance in factor order; `at` maps an input
    /// coordinate to its index in `mean` and `cov`.
    fn gather(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>, at: impl Fn(usize) -> usize) {
        let n = self.order.len();
        for (&j, to) in self.order.iter().zip(self.permuted.as_mut_slice().chunks_exact_mut(n)) {
            let column = &cov.as_slice()[at(j) * cov.nrows()..(at(j) + 1) * cov.nrows()];
            self.order.iter().zip(to).for_each(|(&i, v)| *v = column[at(i)]);
        }
        for (i, c) in self.centre.iter_mut().enumerate() {
            *c = mean[at(i)];
        }
    }

    fn propagate(&mut self, mut f: impl FnMut(&[f64], &mut [f64])) -> Result<()> {
        let n = self.centre.len();
        let m = self.out.mean.len();
        let count = 2 * n + 1;
        factor(&self.permuted, &mut self.sqrt, "covariance of the sigma-point distribution")?;
        let spread = self.spread;
        let mean = &self.centre;
        self.point.copy_from_slice(mean);
        let readings = self.readings.as_mut_slice();
        f(&self.point, &mut readings[..m]);
        for j in (0..n).rev() {
            for (k, sign) in [(1 + j, 1.0), (1 + n + j, -1.0)] {
                // Column j of L is zero above row j: the earlier coordinates stay put.
                let column = &self.sqrt.as_slice()[j * n..(j + 1) * n];
                for (&i, l) in self.order[j..].iter().zip(&column[j..]) {
                    self.point[i] = mean[i] + sign * spread * l;
                }
                f(&self.point, &mut readings[k * m..(k + 1) * m]);
            }
            for a in j..n {
                let i = self.order[a];
                self.point[i] = mean[i];
            }
        }
        let z_mean = self.out.mean.as_mut_slice();
        z_mean.fill(0.0);
        gemv(z_mean, readings, 0, m, &self.mean_weights, 1.0);
        for (j, to) in self.spread_readings.as_mut_slice().chunks_exact_mut(m).enumerate() {
            for r in 0..m {
                to[r] = readings[(1 + j) * m + r] - readings[(1 + n + j) * m + r];
            }
        }
        for reading in readings.chunks_exact_mut(m) {
            reading.iter_mut().zip(z_mean.iter()).for_each(|(v, c)| *v -= c);
        }
        // P_zz = sum_k w_k dz_k dz_k^T, by columns of its lower triangle.
        let cov = &mut self.out.cov;
        for j in 0..m {
            for (k, x) in self.row.iter_mut().enumerate() {
                *x = self.cov_weights[k] * readings[k * m + j];
            }
            let column = &mut cov.as_mut_slice()[j * m + j..(j + 1) * m];
            column.fill(0.0);
            gemv(column, readings, j, m, &self.row[..count], 1.0);
        }
        mirror_lower(cov);
        // P_xz = sum_k w_k dx_k dz_k^T with dx = +-spread L_j and dx = 0 at the centre: in
        // factor order, column i of P_xz^T is the differences of opposite points weighted by
        // row i of L.
        let scale = self.cross_scale();
        for i in 0..n {
            let row_i = &self.sqrt.as_slice()[i * n..i * n + i + 1];
            let column = &mut self.cross_t.as_mut_slice()[i * m..(i + 1) * m];
            column.fill(0.0);
            gemv(column, self.spread_readings.as_slice(), 0, m, row_i, scale);
        }
        for (to, r) in self.out.cross.as_mut_slice().chunks_exact_mut(n).zip(0..m) {
            for (&i, from) in self.order.iter().zip(self.cross_t.as_slice().chunks_exact(m)) {
                to[i] = from[r];
            }
        }
        Ok(())
    }

    /// H^T = P^-1 P_xz (n x m) of the last transform: the statistical linearization
    /// z ~ H x + b that the sigma points fit (the pseudo measurement matrix of seed eq. 26),
    /// solved with the transform's own factor of P, as H = (P_xz^T L^-T) L^-1.
    pub fn linearization(&mut self, h_t: &mut DMatrix<f64>) {
        // P_xz^T L^-T is the scaled differences of opposite points (see the transform), so
        // one triangular solve is left.
        self.solved.copy_from(&self.spread_readings);
        let scale = self.cross_scale();
        self.solved.iter_mut().for_each(|v| *v *= scale);
        unwhiten_columns(&self.sqrt, &mut self.solved);
        for (a, &i) in self.order.iter().enumerate() {
            for r in 0..self.out.mean.len() {
                h_t[(i, r)] = self.solved[(r, a)];
            }
        }
    }
}

impl Unscented {
    /// The order the covariance is factored in (as given to [`Unscented::new`]).
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// b <- b L^-T for rows `b` (k x n) laid out in factor order, L the transform's factor
    /// of its input covariance P = L L^T.
    pub fn whiten_rows(&self, b: &mut DMatrix<f64>) {
        whiten_columns(&self.sqrt, b);
    }

    /// P_xz^T L^-T (m x n, factor order) of the last transform, as a matrix and the factor
    /// it is to be scaled by: the differences of opposite points' readings.
    pub fn whitened_cross(&self) -> (&DMatrix<f64>, f64) {
        (&self.spread_readings, self.cross_scale())
    }

    /// The spread times the points' covariance weight (every point but the centre has the
    /// same): P_xz^T = cross_scale spread_readings L^T.
    fn cross_scale(&self) -> f64 {
        self.spread * self.cov_weights[1]
    }
}
