//! Allocation-free dense linear algebra on preallocated matrices: Cholesky factorization with
//! a jitter recovery, and the solves and products built on it. The estimators call these
//! several times per sample, so none of them may touch the heap.
//!
//! The matrices are small (a few to a few tens of rows) and column-major, so what costs is
//! loop overhead more than arithmetic. The kernels are matrix-vector products over contiguous
//! columns, four rows at a time with the sums in registers ([`gemv`]), and dot products of
//! contiguous segments. To have both the rows and the columns of the lower Cholesky factor L
//! contiguous, a factor is stored with L in its lower triangle and L^T mirrored above.
//!
//! The kernels are compiled twice, for any x86-64 and for AVX2, and the processor picks at run
//! time (`multiversion`): AVX2 handles four doubles per instruction where the baseline's SSE2
//! handles two, while one build still runs everywhere. Fused multiply-add is left out on purpose:
//! every lane then rounds as the baseline does, so an estimate has the same bits on any machine.

use crate::error::{Error, Result};
use multiversion::multiversion;
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// Relative diagonal jitter tried, in order, when a factorization fails. Round-off can push a
/// matrix that is positive definite in exact arithmetic just below zero; a jitter this small
/// changes no estimate measurably, and anything needing more is a real divergence.
const JITTER: [f64; 3] = [1e-12, 1e-10, 1e-8];

/// Rows from which a kernel runs in its AVX2 version: below them, the call through the
/// dispatcher and the inlining it prevents cost about what the wider lanes gain (on arm5, whose
/// matrices have 3 to 21 rows, dispatching every kernel was no faster).
const WIDE: usize = 32;

/// Defines a kernel `$name` from its portable body, `$portable`, inlined where it is called,
/// and also compiled for AVX2, chosen at run time where the arguments are large enough
/// (`when`).
macro_rules! wide_for_large {
    ($(#[$doc:meta])* $vis:vis fn $name:ident / $portable:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?, when = $wide:expr, $body:block) => {
        #[inline(always)]
        fn $portable($($arg: $ty),*) $(-> $ret)? $body

        $(#[$doc])*
        #[inline]
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[multiversion(targets("x86_64+avx2"))]
            fn wide($($arg: $ty),*) $(-> $ret)? {
                $portable($($arg),*)
            }
            if $wide { wide($($arg),*) } else { $portable($($arg),*) }
        }
    };
}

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

/// Dot product with four independent sums, which lets the compiler use SIMD lanes (a single
/// running sum forces strict sequential order).
#[inline(always)]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let tail: f64 = xc.remainder().iter().zip(yc.remainder()).map(|(a, b)| a * b).sum();
    for (a, b) in xc.zip(yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// y[r..r + B] <- y[r..r + B] + alpha * sum_i x[i] a_i[r..r + B], for a non-empty x.
#[inline(always)]
fn gemv_block<const B: usize>(y: &mut [f64], a: &[f64], first: usize, stride: usize, x: &[f64], alpha: f64, r: usize) {
    let mut acc = [0.0; B];
    let mut add = |column: &[f64], xi: f64| {
        let c: &[f64; B] = column[..B].try_into().expect("rows of the block");
        for l in 0..B {
            acc[l] += xi * c[l];
        }
    };
    // Whole strides from row r of each column but the last, which may end the matrix.
    let (head, last) = x.split_at(x.len() - 1);
    let start = first + r;
    let end = start + head.len() * stride;
    for (column, &xi) in a[start..end].chunks_exact(stride).zip(head) {
        add(column, xi);
    }
    add(&a[end..], last[0]);
    y[r..r + B].iter_mut().zip(acc).for_each(|(v, s)| *v += alpha * s);
}

wide_for_large! {
    /// y <- y + alpha * sum_i x[i] a_i, where column a_i = a[first + i * stride..][..y.len()]
    /// and `stride >= y.len()`. Eight rows at a time, then four, two and one, so each column's
    /// entries are loaded once per block and the sums stay in registers. Dispatched only from
    /// a thousand products up: most calls are a few rows long.
    pub fn gemv / gemv_portable(y: &mut [f64], a: &[f64], first: usize, stride: usize, x: &[f64], alpha: f64), when = y.len() * x.len() >= WIDE * WIDE, {
        let len = y.len();
        debug_assert!(stride >= len);
        if x.is_empty() {
            return;
        }
        let mut r = 0;
        while r + 8 <= len {
            gemv_block::<8>(y, a, first, stride, x, alpha, r);
            r += 8;
        }
        if r + 4 <= len {
            gemv_block::<4>(y, a, first, stride, x, alpha, r);
            r += 4;
        }
        if r + 2 <= len {
            gemv_block::<2>(y, a, first, stride, x, alpha, r);
            r += 2;
        }
        if r < len {
            gemv_block::<1>(y, a, first, stride, x, alpha, r);
        }
    }
}

wide_for_large! {
    /// Overwrites `l` (holding a symmetric matrix) with its lower Cholesky factor, mirrored into
    /// the upper triangle. Left-looking: column j below the diagonal loses L[j.., ..j] L[j, ..j]^T,
    /// a product whose vector, row j of L, is the mirrored upper part of column j.
    fn cholesky_in_place / cholesky_in_place_portable(l: &mut DMatrix<f64>) -> bool, when = l.nrows() >= WIDE, {
        let n = l.nrows();
        let data = l.as_mut_slice();
        for j in 0..n {
            let (done, rest) = data.split_at_mut(j * n);
            let (row_j, below) = rest[..n].split_at_mut(j);
            gemv_portable(below, done, j, n, row_j, -1.0);
            let d = below[0];
            if !(d > 0.0) || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            below[0] = d;
            let inv = 1.0 / d;
            below[1..].iter_mut().for_each(|v| *v *= inv);
            for i in j + 1..n {
                data[i * n + j] = data[j * n + i];
            }
        }
        true
    }
}

/// Writes the lower Cholesky factor L of the symmetric positive definite `a` into `l`, with
/// L^T mirrored above the diagonal, retrying with the jitter above. `what` names the matrix
/// in the error.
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

/// x <- L^-1 x: forward substitution, row k of L being the upper part of column k.
#[inline(always)]
fn forward(l: &DMatrix<f64>, x: &mut [f64]) {
    let n = l.nrows();
    for k in 0..n {
        let column = &l.as_slice()[k * n..k * n + n];
        x[k] = (x[k] - dot(&column[..k], &x[..k])) / column[k];
    }
}

wide_for_large! {
    /// b <- L^-1 b.
    pub fn forward_solve_vector / forward_solve_vector_portable(l: &DMatrix<f64>, b: &mut DVector<f64>), when = l.nrows() >= WIDE, {
        forward(l, b.as_mut_slice());
    }
}

wide_for_large! {
    /// c <- c L^-T for `c` (n x m) and a factor of m x m: column k of the result is
    /// (c_k - sum_{i<k} L[k,i] result_i) / L[k,k]. With c = P_xz this is the whitened
    /// cross-covariance W, and W W^T = P_xz S^-1 P_xz^T.
    pub fn whiten_columns / whiten_columns_portable(l: &DMatrix<f64>, c: &mut DMatrix<f64>), when = c.nrows() >= WIDE, {
        let (n, m) = (c.nrows(), l.nrows());
        for k in 0..m {
            let row_k = &l.as_slice()[k * m..k * m + k];
            let (done, rest) = c.as_mut_slice().split_at_mut(k * n);
            let column = &mut rest[..n];
            gemv_portable(column, done, 0, n, row_k, -1.0);
            let inv = 1.0 / l[(k, k)];
            column.iter_mut().for_each(|v| *v *= inv);
        }
    }
}

wide_for_large! {
    /// c <- c L^-1 for `c` (n x m) and a factor of m x m: column k of the result is
    /// (c_k - sum_{i>k} L[i,k] result_i) / L[k,k], from the last column back. After
    /// [`whiten_columns`] it completes c (L L^T)^-1.
    pub fn unwhiten_columns / unwhiten_columns_portable(l: &DMatrix<f64>, c: &mut DMatrix<f64>), when = c.nrows() >= WIDE, {
        let (n, m) = (c.nrows(), l.nrows());
        for k in (0..m).rev() {
            let below_k = &l.as_slice()[k * m + k + 1..(k + 1) * m];
            let (head, done) = c.as_mut_slice().split_at_mut((k + 1) * n);
            let column = &mut head[k * n..];
            gemv_portable(column, done, 0, n, below_k, -1.0);
            let inv = 1.0 / l[(k, k)];
            column.iter_mut().for_each(|v| *v *= inv);
        }
    }
}

/// c <- c - w w^T (c symmetric n x n, w n x m) on the lower triangle, then mirrored, so the
/// result is exactly symmetric.
pub fn sub_outer(c: &mut DMatrix<f64>, w: &DMatrix<f64>) {
    add_outer(c, w, w, -1.0);
}

/// c[i0.., j0..][..R, ..C] += alpha y[i0.., ..][..R, ..] w[j0.., ..][..C, ..]^T for y, w column-major
/// with n rows, c with n rows: each of the R x C sums over the columns k of y and w kept in a
/// register, so that each entry of y and w is loaded once per tile. Every sum is that of
/// [`gemv_block`] (k in order from zero, then scaled by alpha and added), to the bit.
#[inline(always)]
fn outer_tile<const R: usize, const C: usize>(
    c: &mut [f64],
    y: &[f64],
    w: &[f64],
    n: usize,
    i0: usize,
    j0: usize,
    alpha: f64,
) {
    let mut acc = [[0.0; R]; C];
    for (y_k, w_k) in y.chunks_exact(n).zip(w.chunks_exact(n)) {
        let rows: &[f64; R] = y_k[i0..i0 + R].try_into().expect("rows of the tile");
        let columns: &[f64; C] = w_k[j0..j0 + C].try_into().expect("columns of the tile");
        for (sums, &x) in acc.iter_mut().zip(columns) {
            for (sum, &v) in sums.iter_mut().zip(rows) {
                *sum += x * v;
            }
        }
    }
    for (cc, sums) in acc.iter().enumerate() {
        let column = &mut c[(j0 + cc) * n + i0..(j0 + cc) * n + i0 + R];
        for (v, s) in column.iter_mut().zip(sums) {
            *v += alpha * s;
        }
    }
}

/// Columns j0..j0 + C of the lower triangle of [`add_outer`], from row j0 down: eight rows at
/// a time, then four, two and one. The few entries above the diagonal in the first tile are
/// overwritten by the mirror.
#[inline(always)]
fn outer_columns<const C: usize>(c: &mut [f64], y: &[f64], w: &[f64], n: usize, j0: usize, alpha: f64) {
    let mut i = j0;
    while i + 8 <= n {
        outer_tile::<8, C>(c, y, w, n, i, j0, alpha);
        i += 8;
    }
    if i + 4 <= n {
        outer_tile::<4, C>(c, y, w, n, i, j0, alpha);
        i += 4;
    }
    if i + 2 <= n {
        outer_tile::<2, C>(c, y, w, n, i, j0, alpha);
        i += 2;
    }
    if i < n {
        outer_tile::<1, C>(c, y, w, n, i, j0, alpha);
    }
}

wide_for_large! {
    /// c <- c + alpha y w^T for y, w (n x m) whose product is known to be symmetric (y = w, or
    /// y = G D and w = G with D symmetric): the lower triangle, in tiles of 8 rows by 4
    /// columns, then mirrored, so the result is exactly symmetric.
    pub fn add_outer / add_outer_portable(c: &mut DMatrix<f64>, y: &DMatrix<f64>, w: &DMatrix<f64>, alpha: f64), when = c.nrows() >= WIDE, {
        let n = c.nrows();
        if y.ncols() > 0 {
            let (cs, ys, ws) = (c.as_mut_slice(), y.as_slice(), w.as_slice());
            let mut j0 = 0;
            while j0 + 4 <= n {
                outer_columns::<4>(cs, ys, ws, n, j0, alpha);
                j0 += 4;
            }
            match n - j0 {
                3 => outer_columns::<3>(cs, ys, ws, n, j0, alpha),
                2 => outer_columns::<2>(cs, ys, ws, n, j0, alpha),
                1 => outer_columns::<1>(cs, ys, ws, n, j0, alpha),
                _ => {}
            }
        }
        mirror_lower(c);
    }
}

/// The columns of a product A X: A's `len` columns, column k at `a[first + k * n..]` (n rows),
/// and X's entry (k, r) at `x[r * stride + offset + k]`.
#[derive(Debug, Clone, Copy)]
pub struct Factors<'a> {
    pub a: &'a [f64],
    pub n: usize,
    pub first: usize,
    pub len: usize,
    pub x: &'a [f64],
    pub stride: usize,
    pub offset: usize,
}

/// out[i0.., r0..][..R, ..C] += alpha A[i0.., ..][..R, ..] X[.., r0..][.., ..C], the sums over k
/// in registers; each is that of [`gemv_block`] to the bit.
#[inline(always)]
fn product_tile<const R: usize, const C: usize>(out: &mut [f64], f: &Factors<'_>, i0: usize, r0: usize, alpha: f64) {
    let xs: [&[f64]; C] =
        std::array::from_fn(|cc| &f.x[(r0 + cc) * f.stride + f.offset..(r0 + cc) * f.stride + f.offset + f.len]);
    let mut acc = [[0.0; R]; C];
    for (k, a_k) in f.a[f.first..f.first + f.len * f.n].chunks_exact(f.n).enumerate() {
        let rows: &[f64; R] = a_k[i0..i0 + R].try_into().expect("rows of the tile");
        for (sums, x) in acc.iter_mut().zip(&xs) {
            let x = x[k];
            for (sum, &v) in sums.iter_mut().zip(rows) {
                *sum += x * v;
            }
        }
    }
    for (cc, sums) in acc.iter().enumerate() {
        let column = &mut out[(r0 + cc) * f.n + i0..(r0 + cc) * f.n + i0 + R];
        for (v, s) in column.iter_mut().zip(sums) {
            *v += alpha * s;
        }
    }
}

/// [`mul_add_rows`] for C columns of X from r0: eight rows at a time, then four, two and one.
#[inline(always)]
fn product_columns<const C: usize>(out: &mut [f64], f: &Factors<'_>, rows: &Range<usize>, r0: usize, alpha: f64) {
    let mut i = rows.start;
    while i + 8 <= rows.end {
        product_tile::<8, C>(out, f, i, r0, alpha);
        i += 8;
    }
    if i + 4 <= rows.end {
        product_tile::<4, C>(out, f, i, r0, alpha);
        i += 4;
    }
    if i + 2 <= rows.end {
        product_tile::<2, C>(out, f, i, r0, alpha);
        i += 2;
    }
    if i < rows.end {
        product_tile::<1, C>(out, f, i, r0, alpha);
    }
}

wide_for_large! {
    /// out[rows, ..m] += alpha (A X)[rows, ..m], out column-major with A's n rows, in tiles of 8
    /// rows by 4 columns of X, so that each entry of A is loaded once per four columns; each
    /// entry is what `gemv` of A's columns with X's column adds, to the bit.
    pub fn mul_add_rows / mul_add_rows_portable(out: &mut [f64], f: &Factors<'_>, rows: Range<usize>, m: usize, alpha: f64), when = rows.len() * f.len * m >= WIDE * WIDE * 4, {
        if f.len > 0 {
            let mut r0 = 0;
            while r0 + 4 <= m {
                product_columns::<4>(out, f, &rows, r0, alpha);
                r0 += 4;
            }
            match m - r0 {
                3 => product_columns::<3>(out, f, &rows, r0, alpha),
                2 => product_columns::<2>(out, f, &rows, r0, alpha),
                1 => product_columns::<1>(out, f, &rows, r0, alpha),
                _ => {}
            }
        }
    }
}

/// Copies the lower triangle of the square `m` onto the upper.
pub fn mirror_lower(m: &mut DMatrix<f64>) {
    for j in 0..m.ncols() {
        for i in 0..j {
            m[(i, j)] = m[(j, i)];
        }
    }
}

wide_for_large! {
    /// c <- a^T b, as dot products of contiguous columns.
    pub fn tr_mul / tr_mul_portable(c: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>), when = a.nrows() >= WIDE, {
        let k = a.nrows();
        for j in 0..b.ncols() {
            let b_j = &b.as_slice()[j * k..(j + 1) * k];
            for i in 0..a.ncols() {
                c[(i, j)] = dot(&a.as_slice()[i * k..(i + 1) * k], b_j);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The blocked rank update equals the product formed by nalgebra, on sizes that leave
    /// rows beyond the last whole block, and keeps the result exactly symmetric.
    #[test]
    fn add_outer_equals_the_dense_product() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (n, m) in [(1, 1), (3, 2), (4, 4), (7, 3), (21, 9), (30, 18), (37, 5), (153, 9)] {
            let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
            let (a, g, d) = (random(n, n), random(n, m), random(m, m));
            let c0 = &a + a.transpose();
            let d = &d + d.transpose();
            let y = &g * &d;
            let mut c = c0.clone();
            add_outer(&mut c, &y, &g, 0.5);
            let expected = &c0 + (&y * g.transpose()) * 0.5;
            assert!((&c - &expected).amax() < 1e-12, "n = {n}, m = {m}");
            assert_eq!(c, c.transpose(), "n = {n}, m = {m}");
            let mut c = c0.clone();
            sub_outer(&mut c, &g);
            assert!((&c - (&c0 - &g * g.transpose())).amax() < 1e-12, "n = {n}, m = {m}");
        }
    }

    /// The tiled products add to each entry what `gemv` adds, to the bit, on row ranges and
    /// sizes that leave tails of rows and columns: A's columns with X's column, and the rank
    /// update's y rows with w's row.
    #[test]
    fn tiled_products_add_what_gemv_adds() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for (n, first, len, m, rows) in [(5, 1, 3, 2, 0..5), (40, 7, 12, 9, 3..38), (153, 20, 33, 9, 0..153)] {
            let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
            let (a, x_t, out0) = (random(n, n), random(len + 4, m), random(n, m));
            let factors =
                Factors { a: a.as_slice(), n, first: first * n, len, x: x_t.as_slice(), stride: len + 4, offset: 2 };
            let mut tiled = out0.clone();
            mul_add_rows(tiled.as_mut_slice(), &factors, rows.clone(), m, 0.7);
            let mut portable = out0.clone();
            mul_add_rows_portable(portable.as_mut_slice(), &factors, rows.clone(), m, 0.7);
            let mut by_columns = out0.clone();
            for r in 0..m {
                let column = &mut by_columns.as_mut_slice()[r * n + rows.start..r * n + rows.end];
                gemv(column, a.as_slice(), first * n + rows.start, n, &x_t.column(r).as_slice()[2..2 + len], 0.7);
            }
            assert_eq!(tiled, by_columns, "n = {n}");
            assert_eq!(portable, by_columns, "n = {n}");
        }
        // The rank update: each column of the lower triangle as gemv of y's rows with w's row.
        for (n, m) in [(7, 3), (40, 9), (153, 9), (61, 35)] {
            let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
            let (a, y, w) = (random(n, n), random(n, m), random(n, m));
            let c0 = &a + a.transpose();
            let mut tiled = c0.clone();
            add_outer(&mut tiled, &y, &w, -0.3);
            let mut by_columns = c0.clone();
            for j in 0..n {
                let row: Vec<f64> = (0..m).map(|k| w[(j, k)]).collect();
                gemv(&mut by_columns.as_mut_slice()[j * n + j..(j + 1) * n], y.as_slice(), j, n, &row, -0.3);
            }
            mirror_lower(&mut by_columns);
            assert_eq!(tiled, by_columns, "n = {n}, m = {m}");
        }
    }

    /// The kernels as dispatched (AVX2 where the processor has it) give the same bits as their
    /// portable bodies, compiled for any x86-64: the wider lanes do the same operations in the
    /// same order.
    #[test]
    fn dispatched_kernels_round_as_the_portable_ones() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for n in [5, 40, 153] {
            let mut random = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
            let m = n.min(9);
            let (g, b, w) = (random(n, n + 2), random(n, 3), random(n, m));
            let mut l = DMatrix::zeros(n, n);
            factor(&(&g * g.transpose()), &mut l, "test").unwrap();
            let (mut x, mut y) = (l.clone(), l.clone());
            assert_eq!(cholesky_in_place(&mut x), cholesky_in_place_portable(&mut y));
            assert_eq!(x, y, "cholesky, n = {n}");
            let small = l.view((0, 0), (m, m)).into_owned();
            let (mut x, mut y) = (w.clone(), w.clone());
            whiten_columns(&small, &mut x);
            whiten_columns_portable(&small, &mut y);
            assert_eq!(x, y, "whiten_columns, n = {n}");
            unwhiten_columns(&small, &mut x);
            unwhiten_columns_portable(&small, &mut y);
            assert_eq!(x, y, "unwhiten_columns, n = {n}");
            let v = b.column(0).into_owned();
            let (mut x, mut y) = (v.clone(), v);
            forward_solve_vector(&l, &mut x);
            forward_solve_vector_portable(&l, &mut y);
            assert_eq!(x, y, "forward_solve_vector, n = {n}");
            let (mut x, mut y) = (l.clone(), l.clone());
            add_outer(&mut x, &w, &w, -0.5);
            add_outer_portable(&mut y, &w, &w, -0.5);
            assert_eq!(x, y, "add_outer, n = {n}");
            let (mut x, mut y) = (DMatrix::zeros(3, m), DMatrix::zeros(3, m));
            tr_mul(&mut x, &b, &w);
            tr_mul_portable(&mut y, &b, &w);
            assert_eq!(x, y, "tr_mul, n = {n}");
        }
    }
}
