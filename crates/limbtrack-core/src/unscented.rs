//! Scaled unscented transform (Wan & van der Merwe, seed ref. [9]): sigma points of a Gaussian,
//! pushed through a nonlinear map, give the predicted mean, its covariance and the
//! state-measurement cross-covariance P_xz (the `Y_xz` of seed eq. 14-23).

use crate::error::{Error, Result};
use crate::gaussian::Moment;
use crate::linalg::{factor, tr_mul, tr_mul_symmetric};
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
#[derive(Debug, Clone)]
pub struct Unscented {
    weights: SigmaWeights,
    sqrt: DMatrix<f64>,
    point: Vec<f64>,
    reading: Vec<f64>,
    /// Sigma-point deviations from the mean, one row per point (row 0 is the mean itself).
    dx: DMatrix<f64>,
    /// Predicted readings, then their deviations from the predicted mean, one row per point.
    dz: DMatrix<f64>,
    weighted_dz: DMatrix<f64>,
    pub out: Transformed,
}

impl Unscented {
    pub fn new(n: usize, m: usize, params: &UtParams) -> Result<Self> {
        let weights = params.weights(n)?;
        let count = 2 * n + 1;
        Ok(Unscented {
            weights,
            sqrt: DMatrix::zeros(n, n),
            point: vec![0.0; n],
            reading: vec![0.0; m],
            dx: DMatrix::zeros(count, n),
            dz: DMatrix::zeros(count, m),
            weighted_dz: DMatrix::zeros(count, m),
            out: Transformed { mean: DVector::zeros(m), cov: DMatrix::zeros(m, m), cross: DMatrix::zeros(n, m) },
        })
    }

    fn weight_mean(&self, k: usize) -> f64 {
        if k == 0 {
            self.weights.mean_center
        } else {
            self.weights.other
        }
    }

    fn weight_cov(&self, k: usize) -> f64 {
        if k == 0 {
            self.weights.cov_center
        } else {
            self.weights.other
        }
    }

    /// Transforms N(mean, cov) through `f`, leaving the result in `self.out`.
    pub fn transform(
        &mut self,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        mut f: impl FnMut(&[f64], &mut [f64]),
    ) -> Result<()> {
        let n = mean.len();
        let m = self.reading.len();
        factor(cov, &mut self.sqrt, "covariance of the sigma-point distribution")?;
        let spread = self.weights.spread;
        for i in 0..n {
            self.dx[(0, i)] = 0.0;
        }
        for j in 0..n {
            for i in 0..n {
                let d = spread * self.sqrt[(i, j)];
                self.dx[(1 + j, i)] = d;
                self.dx[(1 + n + j, i)] = -d;
            }
        }
        self.out.mean.fill(0.0);
        for k in 0..2 * n + 1 {
            for i in 0..n {
                self.point[i] = mean[i] + self.dx[(k, i)];
            }
            f(&self.point, &mut self.reading);
            let w = self.weight_mean(k);
            for r in 0..m {
                self.dz[(k, r)] = self.reading[r];
                self.out.mean[r] += w * self.reading[r];
            }
        }
        for k in 0..2 * n + 1 {
            let w = self.weight_cov(k);
            for r in 0..m {
                let d = self.dz[(k, r)] - self.out.mean[r];
                self.dz[(k, r)] = d;
                self.weighted_dz[(k, r)] = w * d;
            }
        }
        tr_mul_symmetric(&mut self.out.cov, &self.weighted_dz, &self.dz);
        tr_mul(&mut self.out.cross, &self.dx, &self.weighted_dz);
        Ok(())
    }
}

/// One-off unscented transform of `x` through `f` with `m` outputs.
pub fn transform(x: &Moment, params: &UtParams, m: usize, f: impl FnMut(&[f64], &mut [f64])) -> Result<Transformed> {
    let mut ut = Unscented::new(x.dim(), m, params)?;
    ut.transform(&x.mean, &x.cov, f)?;
    Ok(ut.out)
}
