//! Scaled unscented transform (Wan & van der Merwe, seed ref. [9]): sigma points of a Gaussian,
//! pushed through a nonlinear map, give the predicted mean, its covariance and the
//! state-measurement cross-covariance P_xz (the `Y_xz` of seed eq. 14-23).

use crate::error::{Error, Result};
use crate::gaussian::{cholesky, symmetrize, Moment};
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

/// Sigma points as the columns of an n x (2n + 1) matrix: mean, mean + spread L_i, mean - spread L_i.
pub fn sigma_points(x: &Moment, weights: &SigmaWeights) -> Result<DMatrix<f64>> {
    let n = x.dim();
    let l = cholesky(&x.cov, "covariance of the sigma-point distribution")?.unpack();
    let mut points = DMatrix::zeros(n, 2 * n + 1);
    points.column_mut(0).copy_from(&x.mean);
    for i in 0..n {
        let d = l.column(i) * weights.spread;
        points.column_mut(1 + i).copy_from(&(&x.mean + &d));
        points.column_mut(1 + n + i).copy_from(&(&x.mean - &d));
    }
    Ok(points)
}

pub fn transform(
    x: &Moment,
    params: &UtParams,
    m: usize,
    mut f: impl FnMut(&[f64], &mut [f64]),
) -> Result<Transformed> {
    let n = x.dim();
    let w = params.weights(n)?;
    let points = sigma_points(x, &w)?;
    let count = 2 * n + 1;
    let mut z = DMatrix::zeros(m, count);
    for k in 0..count {
        f(points.column(k).as_slice(), z.column_mut(k).as_mut_slice());
    }
    let weight_mean = |k: usize| if k == 0 { w.mean_center } else { w.other };
    let weight_cov = |k: usize| if k == 0 { w.cov_center } else { w.other };
    let mut mean = DVector::zeros(m);
    for k in 0..count {
        mean.axpy(weight_mean(k), &z.column(k), 1.0);
    }
    let mut cov = DMatrix::zeros(m, m);
    let mut cross = DMatrix::zeros(n, m);
    for k in 0..count {
        let dz = z.column(k) - &mean;
        let dx = points.column(k) - &x.mean;
        cov.ger(weight_cov(k), &dz, &dz, 1.0);
        cross.ger(weight_cov(k), &dx, &dz, 1.0);
    }
    symmetrize(&mut cov);
    Ok(Transformed { mean, cov, cross })
}
