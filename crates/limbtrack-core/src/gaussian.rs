//! Gaussian forms (seed eq. 11-12): moment form N(mu, Sigma) and canonical (information)
//! form N(y, Y) with Y = Sigma^-1, y = Y mu, their conversions, marginals, and conditioning of
//! a moment form on an observation. The `_into` variants write into preallocated storage so the
//! per-sample path never allocates.

use crate::error::Result;
use crate::linalg::{factor, forward_solve_vector, gemv, inverse, solve_vector, sub_outer, whiten_columns};
use nalgebra::{DMatrix, DVector};

pub use crate::linalg::symmetrize;

/// Moment form: mean and covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
}

/// Canonical (information) form: information vector y and information matrix Y.
#[derive(Debug, Clone, PartialEq)]
pub struct Canonical {
    pub info_vector: DVector<f64>,
    pub info_matrix: DMatrix<f64>,
}

/// (A^-1, A^-1 b) for a symmetric positive definite A, written into `inv` and `sol`, using `l`
/// for the factor: the one computation both form conversions are.
fn inverse_and_solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    what: &'static str,
    l: &mut DMatrix<f64>,
    inv: &mut DMatrix<f64>,
    sol: &mut DVector<f64>,
) -> Result<()> {
    factor(a, l, what)?;
    inverse(l, inv);
    sol.copy_from(b);
    solve_vector(l, sol);
    Ok(())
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

    /// Seed eq. 11-12.
    pub fn to_canonical(&self) -> Result<Canonical> {
        let mut out = Canonical::zeros(self.dim());
        self.to_canonical_into(&mut out, &mut DMatrix::zeros(self.dim(), self.dim()))?;
        Ok(out)
    }

    /// Seed eq. 11-12 into `out`; `factor_storage` receives the Cholesky factor of the covariance.
    pub fn to_canonical_into(&self, out: &mut Canonical, factor_storage: &mut DMatrix<f64>) -> Result<()> {
        inverse_and_solve(
            &self.cov,
            &self.mean,
            "covariance",
            factor_storage,
            &mut out.info_matrix,
            &mut out.info_vector,
        )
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

impl Canonical {
    pub fn zeros(n: usize) -> Self {
        Canonical { info_vector: DVector::zeros(n), info_matrix: DMatrix::zeros(n, n) }
    }

    pub fn dim(&self) -> usize {
        self.info_vector.len()
    }

    pub fn to_moment(&self) -> Result<Moment> {
        let mut out = Moment::zeros(self.dim());
        self.to_moment_into(&mut out, &mut DMatrix::zeros(self.dim(), self.dim()))?;
        Ok(out)
    }

    pub fn to_moment_into(&self, out: &mut Moment, factor_storage: &mut DMatrix<f64>) -> Result<()> {
        inverse_and_solve(
            &self.info_matrix,
            &self.info_vector,
            "information matrix",
            factor_storage,
            &mut out.cov,
            &mut out.mean,
        )
    }

    /// Multiplies in a factor over the state indices `at` (a message, in canonical form).
    pub fn absorb(&mut self, at: &[usize], message: &Canonical) {
        for (a, &i) in at.iter().enumerate() {
            self.info_vector[i] += message.info_vector[a];
            for (b, &j) in at.iter().enumerate() {
                self.info_matrix[(i, j)] += message.info_matrix[(a, b)];
            }
        }
    }
}

/// Lower Cholesky factor of a symmetric positive definite matrix (allocating; for one-off
/// use).
pub fn cholesky_factor(m: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>> {
    let mut l = DMatrix::zeros(m.nrows(), m.ncols());
    factor(m, &mut l, what)?;
    Ok(l.lower_triangle())
}
