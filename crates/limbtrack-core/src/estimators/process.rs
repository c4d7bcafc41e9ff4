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
pub fn predict_covariance(cov: &mut DMatrix<f64>, dt: f64, jerk_psd: &[f64], walk_psd: &[f64]) {
    let a = transition(dt);
    let joints = jerk_psd.len();
    let blocks = joints + walk_psd.len();
    for i in 0..blocks {
        for j in 0..blocks {
            let mut block = cov.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
            if i < joints {
                block = a * block;
            }
            if j < joints {
                block *= a.transpose();
            }
            cov.fixed_view_mut::<3, 3>(3 * i, 3 * j).copy_from(&block);
        }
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
