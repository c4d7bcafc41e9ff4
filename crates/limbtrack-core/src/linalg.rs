//! Allocation-free dense linear algebra on preallocated matrices: Cholesky factorization with
//! a jitter recovery, and the solves and inverse built on it. The estimators call these once
//! or more per sample, so none of them may touch the heap.

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Relative diagonal jitter tried, in order, when a factorization fails. Round-off can push a
/// matrix that is positive definite in exact arithmetic just below zero; a jitter this small
/// changes no estimate measurably, and anything needing more is a real divergence.
const JITTER: [f64; 3] = [1e-12, 1e-10, 1e-8];

/// Makes `m` exactly symmetric, since round-off in products such as `A P A^T` breaks symmetry.
pub fn symmetrize(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for j in 0..n {
        for i in 0..j {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Overwrites `l` (holding a symmetric matrix) with its lower Cholesky factor, zeros above.
fn cholesky_in_place(l: &mut DMatrix<f64>) -> bool {
    let n = l.nrows();
    for j in 0..n {
        let mut d = l[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..n {
            let mut v = l[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    true
}

/// Writes the lower Cholesky factor of the symmetric positive definite `a` into `l`, retrying
/// with the jitter above. `what` names the matrix in the error.
pub fn factor(a: &DMatrix<f64>, l: &mut DMatrix<f64>, what: &'static str) -> Result<()> {
    l.copy_from(a);
    if cholesky_in_place(l) {
        return Ok(());
    }
    let n = a.nrows();
    let scale = (a.trace().abs() / n.max(1) as f64).max(f64::MIN_POSITIVE);
    for eps in JITTER {
        l.copy_from(a);
        for i in 0..n {
            l[(i, i)] += eps * scale;
        }
        if cholesky_in_place(l) {
            return Ok(());
        }
    }
    Err(Error::NotPositiveDefinite { what, context: String::new() })
}

/// b <- (L L^T)^-1 b for every column of `b`.
pub fn solve(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    l.solve_lower_triangular_unchecked_mut(b);
    l.tr_solve_lower_triangular_unchecked_mut(b);
}

/// b <- (L L^T)^-1 b.
pub fn solve_vector(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    l.solve_lower_triangular_unchecked_mut(b);
    l.tr_solve_lower_triangular_unchecked_mut(b);
}

/// out <- (L L^T)^-1, exactly symmetric.
pub fn inverse(l: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    out.fill_with_identity();
    solve(l, out);
    symmetrize(out);
}

/// c <- beta c + alpha a b, by column updates. nalgebra's `gemm` hands larger products to a
/// packing kernel that allocates; the matrices here are small enough that plain loops win.
pub fn mul_add(c: &mut DMatrix<f64>, alpha: f64, a: &DMatrix<f64>, b: &DMatrix<f64>, beta: f64) {
    let rows = a.nrows();
    for j in 0..b.ncols() {
        let column = &mut c.as_mut_slice()[j * rows..(j + 1) * rows];
        if beta != 1.0 {
            column.iter_mut().for_each(|v| *v *= beta);
        }
        for k in 0..a.ncols() {
            let scale = alpha * b[(k, j)];
            let a_k = &a.as_slice()[k * rows..(k + 1) * rows];
            column.iter_mut().zip(a_k).for_each(|(v, x)| *v += scale * x);
        }
    }
}

/// Dot product with four independent sums, which lets the compiler use SIMD lanes (a single
/// running sum forces strict sequential order).
#[inline]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let tail: f64 = xc.remainder().iter().zip(yc.remainder()).map(|(a, b)| a * b).sum();
    for (a, b) in xc.zip(yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    acc[0] + acc[1] + acc[2] + acc[3] + tail
}

/// c <- a^T b, as dot products of contiguous columns.
pub fn tr_mul(c: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let k = a.nrows();
    for j in 0..b.ncols() {
        let b_j = &b.as_slice()[j * k..(j + 1) * k];
        for i in 0..a.ncols() {
            c[(i, j)] = dot(&a.as_slice()[i * k..(i + 1) * k], b_j);
        }
    }
}

/// c <- a^T b for a product known to be symmetric (such as W^T A with W = A D): the upper
/// triangle is computed and mirrored, so the result is exactly symmetric for half the work.
pub fn tr_mul_symmetric(c: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let k = a.nrows();
    for j in 0..b.ncols() {
        let b_j = &b.as_slice()[j * k..(j + 1) * k];
        for i in 0..=j {
            let v = dot(&a.as_slice()[i * k..(i + 1) * k], b_j);
            c[(i, j)] = v;
            c[(j, i)] = v;
        }
    }
}
