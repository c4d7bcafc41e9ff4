//! Gaussian forms (seed eq. 11-12): the belief is kept in moment form N(mu, Sigma) and
//! conditioned on an observation in place, into preallocated storage, so the per-sample path
//! never allocates. The information form of the seed is that of a sensor's message
//! ([`crate::estimators::message_passing::Message`]); multiplying it into the moment form by the
//! matrix inversion lemma equals adding canonical forms (tested against that sum).

use crate::error::Result;
use crate::linalg::{factor, forward_solve_vector, gemv, sub_outer, whiten_columns};
use nalgebra::{DMatrix, DVector};

pub use crate::linalg::symmetrize;

/// Moment form: mean and covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
}

impl Moment {
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Self {
        Moment { mean, cov }
    }

    pub fn zeros(n: usize) -> Self {
        Moment { mean: DVector::zeros(n), cov: DMatrix::zeros(n, n) }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    pub fn std(&self) -> DVector<f64> {
        self.cov.diagonal().map(|v| v.max(0.0).sqrt())
    }
}

/// Storage for conditioning a Gaussian of dimension n on an observation of dimension m.
#[derive(Debug, Clone)]
pub struct Conditioner {
    factor: DMatrix<f64>,
    /// C L^-T (n x m), L the Cholesky factor of the innovation covariance.
    whitened: DMatrix<f64>,
}

impl Conditioner {
    pub fn new(n: usize, m: usize) -> Self {
        Conditioner { factor: DMatrix::zeros(m, m), whitened: DMatrix::zeros(n, m) }
    }

    /// Conditions `state` on an observation with innovation `nu`, innovation covariance `s`
    /// and state-observation cross-covariance `cross` (n x m): mu += C S^-1 nu,
    /// P -= C S^-1 C^T. With S = L L^T and W = C L^-T these are W (L^-1 nu) and W W^T: one
    /// triangular solve, no inverse, and an exactly symmetric covariance. `nu` is overwritten.
    pub fn condition(
        &mut self,
        state: &mut Moment,
        cross: &DMatrix<f64>,
        s: &DMatrix<f64>,
        nu: &mut DVector<f64>,
    ) -> Result<()> {
        factor(s, &mut self.factor, "innovation covariance")?;
        self.whitened.copy_from(cross);
        whiten_columns(&self.factor, &mut self.whitened);
        forward_solve_vector(&self.factor, nu);
        let n = state.dim();
        gemv(state.mean.as_mut_slice(), self.whitened.as_slice(), 0, n, nu.as_slice(), 1.0);
        sub_outer(&mut state.cov, &self.whitened);
        Ok(())
    }
}

/// Lower Cholesky factor of a symmetric positive definite matrix (allocating; for one-off
/// use).
pub fn cholesky_factor(m: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>> {
    let mut l = DMatrix::zeros(m.nrows(), m.ncols());
    factor(m, &mut l, what)?;
    Ok(l.lower_triangle())
}
