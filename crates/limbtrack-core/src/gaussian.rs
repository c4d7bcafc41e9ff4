//! Gaussian forms (seed eq. 11-12): moment form N(mu, Sigma) and canonical (information)
//! form N(y, Y) with Y = Sigma^-1, y = Y mu, their conversions and marginalization. The `_into`
//! variants write into preallocated storage so the per-sample path never allocates.

use crate::error::Result;
use crate::linalg::{factor, inverse, solve, solve_vector};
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

    /// Marginal over `keep`: in moment form, simply the sub-vector and sub-matrix.
    pub fn marginal(&self, keep: &[usize]) -> Moment {
        let mut out = Moment::zeros(keep.len());
        self.marginal_into(keep, &mut out);
        out
    }

    pub fn marginal_into(&self, keep: &[usize], out: &mut Moment) {
        for (a, &i) in keep.iter().enumerate() {
            out.mean[a] = self.mean[i];
            for (b, &j) in keep.iter().enumerate() {
                out.cov[(a, b)] = self.cov[(i, j)];
            }
        }
    }

    pub fn std(&self) -> DVector<f64> {
        self.cov.diagonal().map(|v| v.max(0.0).sqrt())
    }
}

/// Storage for marginalizing a canonical form onto one fixed set of indices.
#[derive(Debug, Clone)]
pub struct Marginalizer {
    keep: Vec<usize>,
    drop: Vec<usize>,
    y_tt: DMatrix<f64>,
    l_tt: DMatrix<f64>,
    /// Y(t,t)^-1 Y(t,s)
    gain: DMatrix<f64>,
    y_t: DVector<f64>,
}

impl Marginalizer {
    pub fn new(n: usize, keep: &[usize]) -> Self {
        let drop: Vec<usize> = (0..n).filter(|i| !keep.contains(i)).collect();
        let (s, t) = (keep.len(), drop.len());
        Marginalizer {
            keep: keep.to_vec(),
            drop,
            y_tt: DMatrix::zeros(t, t),
            l_tt: DMatrix::zeros(t, t),
            gain: DMatrix::zeros(t, s),
            y_t: DVector::zeros(t),
        }
    }

    pub fn keep(&self) -> &[usize] {
        &self.keep
    }

    /// Marginal of `joint` over the kept indices in canonical form (seed eq. 28-29 as the Schur
    /// complement): Y~ = Y(s,s) - Y(s,t) Y(t,t)^-1 Y(t,s),  y~ = y(s) - Y(s,t) Y(t,t)^-1 y(t).
    pub fn marginalize(&mut self, joint: &Canonical, out: &mut Canonical) -> Result<()> {
        let (y, v) = (&joint.info_matrix, &joint.info_vector);
        for (a, &i) in self.keep.iter().enumerate() {
            out.info_vector[a] = v[i];
            for (b, &j) in self.keep.iter().enumerate() {
                out.info_matrix[(a, b)] = y[(i, j)];
            }
        }
        if self.drop.is_empty() {
            return Ok(());
        }
        for (a, &i) in self.drop.iter().enumerate() {
            self.y_t[a] = v[i];
            for (b, &j) in self.drop.iter().enumerate() {
                self.y_tt[(a, b)] = y[(i, j)];
            }
            for (b, &j) in self.keep.iter().enumerate() {
                self.gain[(a, b)] = y[(i, j)];
            }
        }
        factor(&self.y_tt, &mut self.l_tt, "information matrix block")?;
        // Solves rather than an explicit inverse of Y(t,t).
        solve(&self.l_tt, &mut self.gain);
        solve_vector(&self.l_tt, &mut self.y_t);
        // Y(s,t) Y(t,t)^-1 Y(t,s) = Y(s,t) gain, with Y(s,t) read from `joint` directly.
        for a in 0..self.keep.len() {
            for b in 0..self.keep.len() {
                let mut v = 0.0;
                for (c, &k) in self.drop.iter().enumerate() {
                    v += y[(self.keep[a], k)] * self.gain[(c, b)];
                }
                out.info_matrix[(a, b)] -= v;
            }
            let mut w = 0.0;
            for (c, &k) in self.drop.iter().enumerate() {
                w += y[(self.keep[a], k)] * self.y_t[c];
            }
            out.info_vector[a] -= w;
        }
        symmetrize(&mut out.info_matrix);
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

    /// Marginal over `keep` (seed eq. 28-29); see [`Marginalizer::marginalize`].
    pub fn marginalize(&self, keep: &[usize]) -> Result<Canonical> {
        let mut out = Canonical::zeros(keep.len());
        Marginalizer::new(self.dim(), keep).marginalize(self, &mut out)?;
        Ok(out)
    }

    /// Multiplies in a factor over the state indices `at` (a message, in canonical form).
    pub fn absorb(&mut self, at: &[usize], message: &Canonical) {
        self.add_scaled(at, message, 1.0);
    }

    /// Divides out a factor absorbed earlier.
    pub fn remove(&mut self, at: &[usize], message: &Canonical) {
        self.add_scaled(at, message, -1.0);
    }

    fn add_scaled(&mut self, at: &[usize], message: &Canonical, sign: f64) {
        for (a, &i) in at.iter().enumerate() {
            self.info_vector[i] += sign * message.info_vector[a];
            for (b, &j) in at.iter().enumerate() {
                self.info_matrix[(i, j)] += sign * message.info_matrix[(a, b)];
            }
        }
    }
}

/// Cholesky factor of a symmetric positive definite matrix (allocating; for one-off use).
pub fn cholesky_factor(m: &DMatrix<f64>, what: &'static str) -> Result<DMatrix<f64>> {
    let mut l = DMatrix::zeros(m.nrows(), m.ncols());
    factor(m, &mut l, what)?;
    Ok(l)
}
