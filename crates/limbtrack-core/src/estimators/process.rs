//! Process model: every joint follows a constant-acceleration model (seed eq. 24-25) driven by
//! white jerk, so the process noise is the exact discretization of that jerk over the step.

use nalgebra::{DMatrix, Matrix3};

/// Transition of one joint block [q, dq, ddq] over `dt` (seed eq. 24).
pub fn transition(dt: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0)
}

/// Covariance of the state change over `dt` caused by white jerk of spectral density `psd`
/// [rad^2/s^5]: psd * integral of A(s) b b^T A(s)^T ds with b = [0, 0, 1]^T.
pub fn white_jerk_covariance(dt: f64, psd: f64) -> Matrix3<f64> {
    let (t2, t3) = (dt * dt, dt * dt * dt);
    let (t4, t5) = (t2 * t2, t2 * t3);
    Matrix3::new(t5 / 20.0, t4 / 8.0, t3 / 6.0, t4 / 8.0, t3 / 3.0, t2 / 2.0, t3 / 6.0, t2 / 2.0, dt) * psd
}

/// Temporal update of the full covariance (seed eq. 25), P <- A P A^T + R, exploiting that
/// A is block diagonal: one constant-acceleration block per joint (`jerk_psd`), then an
/// identity block per random-walk state such as a gyroscope bias (`walk_psd`, [unit^2/s]).
/// A joint's block adds to its angle dt times its rate and dt^2/2 times its acceleration, and
/// to its rate dt times its acceleration: those row operations give A P, the same on the
/// columns gives A P A^T.
pub fn predict_covariance(cov: &mut DMatrix<f64>, dt: f64, jerk_psd: &[f64], walk_psd: &[f64]) {
    let n = cov.nrows();
    let (h, g) = (dt, 0.5 * dt * dt);
    for c in 0..n {
        let column = &mut cov.as_mut_slice()[c * n..(c + 1) * n];
        for block in column.chunks_exact_mut(3).take(jerk_psd.len()) {
            let (q, dq, ddq) = (block[0], block[1], block[2]);
            block[0] = q + h * dq + g * ddq;
            block[1] = dq + h * ddq;
        }
    }
    for i in 0..jerk_psd.len() {
        let (before, rest) = cov.as_mut_slice().split_at_mut((3 * i + 1) * n);
        let (rate, acceleration) = rest.split_at_mut(n);
        let angle = &mut before[3 * i * n..];
        for ((p, v), a) in angle.iter_mut().zip(rate.iter_mut()).zip(&acceleration[..n]) {
            *p += h * *v + g * a;
            *v += h * a;
        }
    }
    let joints = jerk_psd.len();
    for i in 0..joints + walk_psd.len() {
        let q = if i < joints {
            white_jerk_covariance(dt, jerk_psd[i])
        } else {
            Matrix3::identity() * (walk_psd[i - joints] * dt)
        };
        let mut d = cov.fixed_view_mut::<3, 3>(3 * i, 3 * i);
        d += q;
    }
    crate::gaussian::symmetrize(cov);
}

/// Temporal update of the mean (seed eq. 24); random-walk blocks keep their value.
pub fn predict_mean(mean: &mut nalgebra::DVector<f64>, dt: f64, joints: usize) {
    let a = transition(dt);
    for i in 0..joints {
        let x = a * mean.fixed_rows::<3>(3 * i);
        mean.fixed_rows_mut::<3>(3 * i).copy_from(&x);
    }
}
