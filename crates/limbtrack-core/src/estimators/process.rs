//! Process model: every joint follows a constant-acceleration model (seed eq. 24-25) driven by
//! white jerk, so the process noise is the exact discretization of that jerk over the step.
//! Gyroscope biases follow random walks, and a free base translates as a stationary process
//! ([`BaseProcess`]).

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector, Matrix3};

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

/// Translation of a free base along each base axis, a block [p, dp, ddp] per axis: a hand
/// or a trunk carries the chain about, but stays near where it was. A constant-acceleration
/// model would let the base accelerate one way for ever, and then any lasting tilt of the
/// accelerometers could be read as acceleration instead of gravity; here the position is a
/// stationary process of standard deviation `excursion`, so only brief accelerations are
/// believed, which is what tells gravity from motion.
///
/// The process is white jerk through a triple pole at `-w`: the third derivative of p is
/// -w^3 p - 3 w^2 dp - 3 w ddp plus white noise, with w = sqrt(acceleration / excursion) so
/// that the acceleration's standard deviation is `acceleration`, since the variances of p, dp
/// and ddp of a stationary triple-pole process stand as 1 to w^2 / 3 to w^4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseProcess {
    /// Standard deviation of the base's position about its mean, per axis [m].
    pub excursion: f64,
    /// Standard deviation of the base's acceleration, per axis [m/s^2].
    pub acceleration: f64,
}

/// A hand-held or carried root: some 0.3 m about its mean, accelerating by some 3 m/s^2 (a
/// walking trunk's vertical acceleration, a waved hand's); the pole is then at 3.2 rad/s
/// (0.5 Hz), the motion's correlation time about a third of a second.
pub const DEFAULT_BASE: BaseProcess = BaseProcess { excursion: 0.3, acceleration: 3.0 };

impl BaseProcess {
    pub fn validate(&self) -> Result<()> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !(positive(self.excursion) && positive(self.acceleration) && positive(self.pole())) {
            return Err(Error::Input(format!(
                "a free base needs excursion > 0 m and acceleration > 0 m/s^2, got {} and {}",
                self.excursion, self.acceleration
            )));
        }
        Ok(())
    }

    /// The triple pole's frequency w [rad/s].
    pub fn pole(&self) -> f64 {
        (self.acceleration / self.excursion).sqrt()
    }

    /// The continuous dynamics d/dt [p, dp, ddp] = A [p, dp, ddp] + [0, 0, noise].
    pub fn dynamics(&self) -> Matrix3<f64> {
        let w = self.pole();
        Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -w * w * w, -3.0 * w * w, -3.0 * w)
    }

    /// Spectral density of the driving jerk [m^2/s^5] that gives the set excursion.
    pub fn jerk_psd(&self) -> f64 {
        16.0 / 3.0 * self.pole().powi(5) * self.excursion.powi(2)
    }

    /// The stationary covariance of [p, dp, ddp]: where the base is, as far as anyone knows,
    /// before the first reading, and what the prediction tends to over a long gap.
    pub fn stationary_covariance(&self) -> Matrix3<f64> {
        let (w, var) = (self.pole(), self.excursion.powi(2));
        let rate = var * w * w / 3.0;
        Matrix3::new(var, 0.0, -rate, 0.0, rate, 0.0, -rate, 0.0, self.acceleration.powi(2))
    }

    /// exp(A dt): A + w I is nilpotent of order 3 (A's characteristic polynomial is
    /// (s + w)^3), so its exponential series stops after the square.
    pub fn transition(&self, dt: f64) -> Matrix3<f64> {
        let m = self.dynamics() + Matrix3::identity() * self.pole();
        (Matrix3::identity() + m * dt + m * m * (0.5 * dt * dt)) * (-self.pole() * dt).exp()
    }

    /// Covariance of the state change over `dt`: for a stationary process, what keeps the
    /// stationary covariance stationary, P - F P F^T.
    pub fn noise(&self, dt: f64) -> Matrix3<f64> {
        let (f, p) = (self.transition(dt), self.stationary_covariance());
        let q = p - f * p * f.transpose();
        (q + q.transpose()) * 0.5
    }
}

/// What the temporal update knows of every state block: one constant-acceleration block per
/// joint, then one random-walk block per gyroscope bias, then, for a free base, three
/// translation blocks.
#[derive(Debug, Clone, Copy)]
pub struct Blocks<'a> {
    /// White-jerk spectral density per joint [rad^2/s^5].
    pub jerk_psd: &'a [f64],
    /// Random-walk spectral density per bias block [(rad/s)^2/s].
    pub walk_psd: &'a [f64],
    pub base: Option<&'a BaseProcess>,
}

/// State blocks of a free base's translation, one per axis.
pub const BASE_BLOCKS: usize = 3;

impl Blocks<'_> {
    fn first_base_block(&self) -> usize {
        self.jerk_psd.len() + self.walk_psd.len()
    }

    /// Temporal update of the mean (seed eq. 24); random-walk blocks keep their value.
    pub fn predict_mean(&self, mean: &mut DVector<f64>, dt: f64) {
        let n = mean.len();
        self.transition_rows(mean.as_mut_slice(), n, dt);
    }

    /// Temporal update of the full covariance (seed eq. 25), P <- A P A^T + R: A's rows, then
    /// its columns, then the noise.
    pub fn predict_covariance(&self, cov: &mut DMatrix<f64>, dt: f64) {
        let n = cov.nrows();
        self.transition_rows(cov.as_mut_slice(), n, dt);
        self.transition_columns(cov, dt);
        self.add_noise(cov, dt);
    }

    /// M <- A M for the whole state's transition A over `dt`, M column-major with `dim` rows
    /// (the state's dimension), exploiting that A is block diagonal. A joint's block adds to
    /// its angle dt times its rate and dt^2/2 times its acceleration, and to its rate dt times
    /// its acceleration; random-walk blocks keep their rows; the base's few blocks take their
    /// 3 x 3 transition whole. The backward pass of a smoother needs A P alone (the cross
    /// covariance of consecutive states), the prediction A P A^T.
    pub fn transition_rows(&self, m: &mut [f64], dim: usize, dt: f64) {
        let (h, g) = (dt, 0.5 * dt * dt);
        let joints = self.jerk_psd.len();
        let base = self.base.map(|b| b.transition(dt));
        for column in m.chunks_exact_mut(dim) {
            for block in column.chunks_exact_mut(3).take(joints) {
                let (q, dq, ddq) = (block[0], block[1], block[2]);
                block[0] = q + h * dq + g * ddq;
                block[1] = dq + h * ddq;
            }
            if let Some(f) = &base {
                let first = 3 * self.first_base_block();
                for block in column[first..first + 3 * BASE_BLOCKS].chunks_exact_mut(3) {
                    let x = f * nalgebra::Vector3::new(block[0], block[1], block[2]);
                    block.copy_from_slice(x.as_slice());
                }
            }
        }
    }

    /// M <- M A^T for a square M over the state: [`Blocks::transition_rows`] on the columns.
    pub fn transition_columns(&self, m: &mut DMatrix<f64>, dt: f64) {
        let n = m.nrows();
        let (h, g) = (dt, 0.5 * dt * dt);
        for i in 0..self.jerk_psd.len() {
            let (before, rest) = m.as_mut_slice().split_at_mut((3 * i + 1) * n);
            let (rate, acceleration) = rest.split_at_mut(n);
            let angle = &mut before[3 * i * n..];
            for ((p, v), a) in angle.iter_mut().zip(rate.iter_mut()).zip(&acceleration[..n]) {
                *p += h * *v + g * a;
                *v += h * a;
            }
        }
        if let Some(base) = self.base {
            let f = base.transition(dt);
            // Row by row, three entries at a time, so that a step allocates nothing.
            for i in self.first_base_block()..self.first_base_block() + BASE_BLOCKS {
                for r in 0..n {
                    let x = m.fixed_view::<1, 3>(r, 3 * i) * f.transpose();
                    m.fixed_view_mut::<1, 3>(r, 3 * i).copy_from(&x);
                }
            }
        }
    }

    /// P <- P + R(dt), the noise of every block over `dt`, then symmetrized.
    pub fn add_noise(&self, cov: &mut DMatrix<f64>, dt: f64) {
        let joints = self.jerk_psd.len();
        for i in 0..joints {
            let mut d = cov.fixed_view_mut::<3, 3>(3 * i, 3 * i);
            d += white_jerk_covariance(dt, self.jerk_psd[i]);
        }
        for (k, psd) in self.walk_psd.iter().enumerate() {
            let mut d = cov.fixed_view_mut::<3, 3>(3 * (joints + k), 3 * (joints + k));
            d += Matrix3::identity() * (psd * dt);
        }
        if let Some(base) = self.base {
            let q = base.noise(dt);
            for i in self.first_base_block()..self.first_base_block() + BASE_BLOCKS {
                let mut d = cov.fixed_view_mut::<3, 3>(3 * i, 3 * i);
                d += q;
            }
        }
        crate::gaussian::symmetrize(cov);
    }
}
