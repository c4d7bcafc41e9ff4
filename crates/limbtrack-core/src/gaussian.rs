//! Gaussian forms (seed eq. 11-12): moment form N(mu, Sigma) and canonical (information)
//! form N(y, Y) with Y = Sigma^-1, y = Y mu, their conversions and marginalization.

use crate::error::{Error, Result};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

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

/// Relative diagonal jitter tried, in order, when a factorization fails. Round-off can push a
/// covariance that is positive definite in exact arithmetic just below zero; a jitter this
/// small changes no estimate measurably, and anything needing more is a real divergence.
const JITTER: [f64; 3] = [1e-12, 1e-10, 1e-8];

/// Makes `m` exactly symmetric, since round-off in products such as `A P A^T` breaks symmetry.
pub fn symmetrize(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for i in 0..n {
        for j in 0..i {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Cholesky factor of a symmetric positive definite matrix, with the jitter recovery above.
pub fn cholesky(m: &DMatrix<f64>, what: &'static str) -> Result<Cholesky<f64, Dyn>> {
    if let Some(c) = Cholesky::new(m.clone()) {
        return Ok(c);
    }
    let scale = (m.trace().abs() / m.nrows().max(1) as f64).max(f64::MIN_POSITIVE);
    for eps in JITTER {
        let mut jittered = m.clone();
        for i in 0..m.nrows() {
            jittered[(i, i)] += eps * scale;
        }
        if let Some(c) = Cholesky::new(jittered) {
            return Ok(c);
        }
    }
    Err(Error::NotPositiveDefinite { what, context: String::new() })
}

/// (A^-1, A^-1 b) for a symmetric positive definite A: the one factorization both form
/// conversions need.
fn inverse_and_solve(a: &DMatrix<f64>, b: &DVector<f64>, what: &'static str) -> Result<(DMatrix<f64>, DVector<f64>)> {
    let chol = cholesky(a, what)?;
    let mut inverse = chol.inverse();
    symmetrize(&mut inverse);
    Ok((inverse, chol.solve(b)))
}

impl Moment {
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Self {
        Moment { mean, cov }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Seed eq. 11-12.
    pub fn to_canonical(&self) -> Result<Canonical> {
        let (info_matrix, info_vector) = inverse_and_solve(&self.cov, &self.mean, "covariance")?;
        Ok(Canonical { info_vector, info_matrix })
    }

    /// Marginal over `keep`: in moment form, simply the sub-vector and sub-matrix.
    pub fn marginal(&self, keep: &[usize]) -> Moment {
        Moment { mean: self.mean.select_rows(keep), cov: self.cov.select_rows(keep).select_columns(keep) }
    }

    pub fn std(&self) -> DVector<f64> {
        self.cov.diagonal().map(|v| v.max(0.0).sqrt())
    }
}

impl Canonical {
    pub fn dim(&self) -> usize {
        self.info_vector.len()
    }

    pub fn to_moment(&self) -> Result<Moment> {
        let (cov, mean) = inverse_and_solve(&self.info_matrix, &self.info_vector, "information matrix")?;
        Ok(Moment { mean, cov })
    }

    /// Marginal over `keep` in canonical form (seed eq. 28-29 as the Schur complement):
    /// Y~ = Y(s,s) - Y(s,t) Y(t,t)^-1 Y(t,s),  y~ = y(s) - Y(s,t) Y(t,t)^-1 y(t),
    /// where t holds the indices not in `keep`.
    pub fn marginalize(&self, keep: &[usize]) -> Result<Canonical> {
        let n = self.dim();
        let drop: Vec<usize> = (0..n).filter(|i| !keep.contains(i)).collect();
        let y_s = self.info_vector.select_rows(keep);
        let y_ss = self.info_matrix.select_rows(keep).select_columns(keep);
        if drop.is_empty() {
            return Ok(Canonical { info_vector: y_s, info_matrix: y_ss });
        }
        let y_st = self.info_matrix.select_rows(keep).select_columns(&drop);
        let y_tt = self.info_matrix.select_rows(&drop).select_columns(&drop);
        let chol = cholesky(&y_tt, "information matrix block")?;
        // Y(t,t)^-1 Y(t,s) and Y(t,t)^-1 y(t) by solves, not an explicit inverse.
        let gain = chol.solve(&y_st.transpose());
        let mut info_matrix = y_ss - &y_st * gain;
        symmetrize(&mut info_matrix);
        let info_vector = y_s - &y_st * chol.solve(&self.info_vector.select_rows(&drop));
        Ok(Canonical { info_vector, info_matrix })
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

    /// Divides out a factor absorbed earlier.
    pub fn remove(&mut self, at: &[usize], message: &Canonical) {
        for (a, &i) in at.iter().enumerate() {
            self.info_vector[i] -= message.info_vector[a];
            for (b, &j) in at.iter().enumerate() {
                self.info_matrix[(i, j)] -= message.info_matrix[(a, b)];
            }
        }
    }
}
