//! Initial joint angles from a static posture: the gravity and field directions each sensor
//! sees fix its segment's orientation, and q follows by inverse kinematics of the chain,
//! solved here as a least-squares fit of the rest readings (Levenberg-Marquardt, multi-start).
//! Each direction's residual is weighted by its reading's noise, so a noisy magnetometer
//! bends the fit as little as its noise says, and the fit's covariance (J^T J)^-1 of the
//! weighted residuals tells how well each joint is determined: a joint that only a noisy or
//! absent channel could fix, such as heading without a magnetometer, comes out uncertain.
//!
//! Several postures can explain the same readings: the spherical shoulder's mirror solution
//! (q1 +- pi, pi - q2, q3 + pi, q4, q5) gives exactly the same sensor readings. Among equally
//! good fits the one inside the joints' anatomical ranges wins.

use crate::error::{Error, Result};
use crate::imu::rest_reading;
use crate::kinematics::{Chain, Channel};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};

/// Mean rest direction of gravity and field seen by one sensor (unit vectors, sensor frame),
/// each with the standard deviation of one component of that unit vector.
#[derive(Debug, Clone, PartialEq)]
pub struct RestDirections {
    pub up: Option<Vector3<f64>>,
    pub field: Option<Vector3<f64>>,
    pub up_std: f64,
    pub field_std: f64,
    /// The field this sensor's magnetometer is in, base frame, when known to differ from the
    /// model's (a local field measured earlier).
    pub field_reference: Option<Vector3<f64>>,
}

/// A fitted posture: joint angles and the standard deviation of each from the fit's
/// covariance, at most that of an angle known to be anywhere on the circle.
#[derive(Debug, Clone, PartialEq)]
pub struct Posture {
    pub q: Vec<f64>,
    pub std: Vec<f64>,
    /// Sum of the squared noise-normalized magnetometer residuals at `q`: how far the
    /// magnetometers disagree with one field, about chi-square with 2 degrees of freedom per
    /// magnetometer when they agree.
    pub field_misfit: f64,
}

/// Whether the magnetometers seen in `rest` agree with one field, the model's, at a posture
/// fitted to them whose magnetometer residuals sum to `misfit` ([`Posture::field_misfit`]): a
/// chi-square test at `probability`, 2 degrees of freedom per magnetometer.
pub fn fields_agree(rest: &[RestDirections], misfit: f64, probability: f64) -> bool {
    let seen = rest.iter().filter(|r| r.field.is_some()).count();
    seen == 0 || misfit <= crate::estimators::chi_square::even_quantile(2 * seen, probability)
}

/// Standard deviation of an angle uniform on the circle, pi / sqrt(3): a fit cannot know a
/// joint less than that.
pub const UNKNOWN_ANGLE_STD: f64 = 1.813_799_364_234_217_8;

/// Random restarts beyond the zero posture; enough to reach every basin of a 5-joint arm.
const STARTS: usize = 96;
/// Pulls directions the readings cannot see (e.g. heading without a magnetometer) towards zero
/// without measurably biasing the observable ones.
const REGULARIZATION: f64 = 1e-4;

fn range_violation(chain: &Chain, q: &[f64]) -> f64 {
    chain
        .joints
        .iter()
        .zip(q)
        .map(|(joint, &v)| match joint.range {
            Some((lo, hi)) => (lo - v).max(0.0) + (v - hi).max(0.0),
            None => 0.0,
        })
        .sum()
}

/// `frames` is storage for the frames' orientations.
fn residual(chain: &Chain, rest: &[RestDirections], q: &[f64], out: &mut Vec<f64>, frames: &mut Vec<Matrix3<f64>>) {
    out.clear();
    let g_norm = chain.gravity_base.norm();
    chain.frame_orientations(q, frames);
    for (s, sensor) in chain.sensors.iter().enumerate() {
        let (acc, mag) = rest_reading(chain, s, &frames[sensor.frame]);
        for channel in &sensor.channels {
            let (predicted, seen, norm) = match channel {
                Channel::Acc => (acc, rest[s].up, g_norm),
                Channel::Mag => match &rest[s].field_reference {
                    Some(field) => {
                        let base_from_sensor = frames[sensor.frame] * sensor.frame_from_sensor;
                        (base_from_sensor.tr_mul(field), rest[s].field, field.norm())
                    }
                    None => (mag, rest[s].field, chain.field_base.norm()),
                },
                Channel::Gyr => continue,
            };
            let std = if *channel == Channel::Acc { rest[s].up_std } else { rest[s].field_std };
            if let Some(seen) = seen {
                out.extend(((predicted / norm - seen) / std).iter());
            }
        }
    }
    out.extend(q.iter().map(|v| REGULARIZATION * v));
}

/// The cost of the residuals at `q` without the field directions (`blind` is `rest` without
/// them), and what the field directions add.
fn parts(
    chain: &Chain,
    rest: &[RestDirections],
    blind: &[RestDirections],
    q: &[f64],
    frames: &mut Vec<Matrix3<f64>>,
) -> (f64, f64) {
    let mut r = Vec::new();
    residual(chain, blind, q, &mut r, frames);
    let without = cost(&r);
    residual(chain, rest, q, &mut r, frames);
    (without, cost(&r) - without)
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Central-difference Jacobian of the residuals at `q`.
fn jacobian(
    chain: &Chain,
    rest: &[RestDirections],
    q: &[f64],
    m: usize,
    frames: &mut Vec<Matrix3<f64>>,
) -> DMatrix<f64> {
    let n = q.len();
    let mut jac = DMatrix::zeros(m, n);
    let h = 1e-6;
    let mut qp = q.to_vec();
    let (mut r_plus, mut r_minus) = (Vec::new(), Vec::new());
    for j in 0..n {
        qp[j] = q[j] + h;
        residual(chain, rest, &qp, &mut r_plus, frames);
        qp[j] -= 2.0 * h;
        residual(chain, rest, &qp, &mut r_minus, frames);
        qp[j] = q[j];
        for i in 0..m {
            jac[(i, j)] = (r_plus[i] - r_minus[i]) / (2.0 * h);
        }
    }
    jac
}

fn levenberg_marquardt(
    chain: &Chain,
    rest: &[RestDirections],
    start: Vec<f64>,
    frames: &mut Vec<Matrix3<f64>>,
) -> (Vec<f64>, f64) {
    let n = start.len();
    let mut q = start;
    let mut r = Vec::new();
    residual(chain, rest, &q, &mut r, frames);
    let mut current = cost(&r);
    let mut lambda = 1e-3;
    let mut r_try = Vec::new();
    for _ in 0..100 {
        let jac = jacobian(chain, rest, &q, r.len(), frames);
        let rv = DVector::from_column_slice(&r);
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * rv;
        let mut improved = false;
        while lambda < 1e10 {
            let mut a = jtj.clone();
            for i in 0..n {
                a[(i, i)] += lambda * (1.0 + jtj[(i, i)]);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&jtr);
            let candidate: Vec<f64> = q.iter().zip(step.iter()).map(|(v, d)| v - d).collect();
            residual(chain, rest, &candidate, &mut r_try, frames);
            let c = cost(&r_try);
            if c < current {
                let gain = current - c;
                q = candidate;
                std::mem::swap(&mut r, &mut r_try);
                current = c;
                lambda = (lambda * 0.3).max(1e-12);
                improved = gain > 1e-16 * (1.0 + current);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (q, current)
}

/// Joint angles that best explain the rest directions, preferring the anatomical range, and
/// how well the directions determine each.
pub fn static_posture(chain: &Chain, rest: &[RestDirections]) -> Result<Posture> {
    if rest.len() != chain.sensors.len() {
        return Err(Error::Input("rest directions: one entry per sensor is needed".into()));
    }
    if rest.iter().all(|r| r.up.is_none() && r.field.is_none()) {
        return Err(Error::Input(
            "no accelerometer or magnetometer reading to initialize from; use init 'zero' or give a state".into(),
        ));
    }
    let n = chain.n_joints();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x1157);
    let mut candidates = Vec::with_capacity(STARTS + 1);
    let mut frames = Vec::with_capacity(chain.n_joints() + 1);
    let blind: Vec<RestDirections> = rest.iter().map(|d| RestDirections { field: None, ..d.clone() }).collect();
    for k in 0..=STARTS {
        let start: Vec<f64> = if k == 0 {
            vec![0.0; n]
        } else {
            chain
                .joints
                .iter()
                .map(|j| {
                    let (lo, hi) = j.range.unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
                    rng.random_range(lo..hi)
                })
                .collect()
        };
        let (q, _) = levenberg_marquardt(chain, rest, start, &mut frames);
        let q: Vec<f64> = q.iter().zip(&chain.joints).map(|(v, j)| j.equivalent_angle(*v)).collect();
        // Re-evaluate after wrapping, since the regularization term is not periodic.
        let (gravity, field) = parts(chain, rest, &blind, &q, &mut frames);
        candidates.push(([gravity, field], range_violation(chain, &q), q));
    }
    // Equally good: as good as the best in the gravity and in the field residuals each, so
    // that magnetometers weighted far below the accelerometers still decide what is theirs;
    // the mirror postures match exactly.
    let total = |c: &([f64; 2], f64, Vec<f64>)| c.0[0] + c.0[1];
    candidates.retain(|c| total(c).is_finite());
    let Some(best) = candidates.iter().min_by(|a, b| total(a).total_cmp(&total(b))).map(|c| c.0) else {
        return Err(Error::Input(
            "the start readings give no finite posture (readings beyond any physical value?); check the \
             accelerometer and magnetometer columns or give the start with init 'state'"
                .into(),
        ));
    };
    let chosen = candidates
        .into_iter()
        .filter(|c| c.0.iter().zip(&best).all(|(part, b)| *part <= b + 1e-6 + 0.05 * b))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(total(a).total_cmp(&total(b))))
        .expect("the best candidate passes its own test");
    let q = chosen.2;
    let field_misfit = chosen.0[1];
    let mut r = Vec::new();
    residual(chain, rest, &q, &mut r, &mut frames);
    let jac = jacobian(chain, rest, &q, r.len(), &mut frames);
    // The regularization rows keep J^T J invertible; a joint they alone fix gets a variance of
    // 1 / REGULARIZATION^2, far past the cap.
    let cov = (jac.transpose() * &jac).try_inverse();
    let std = (0..n)
        .map(|j| cov.as_ref().map_or(UNKNOWN_ANGLE_STD, |c| c[(j, j)].max(0.0).sqrt().min(UNKNOWN_ANGLE_STD)))
        .collect();
    Ok(Posture { q, std, field_misfit })
}

/// Mean rest directions of every sensor over the first `count` rows of `z` (row-major,
/// stacked measurement in model order). `noise` is each sensor's measurement noise standard
/// deviation per row (as `FilterParams::measurement_std`): a direction's is its channel's
/// over the norm of gravity or of the field. It is not divided by the number of rows
/// averaged, since a moving limb's acceleration does not average out as noise does.
pub fn rest_directions(
    chain: &Chain,
    noise: &[nalgebra::DVector<f64>],
    z: &[f64],
    count: usize,
) -> Vec<RestDirections> {
    let m: usize = chain.sensors.iter().map(|s| s.dim()).sum();
    let mut offset = 0;
    let mut result = Vec::with_capacity(chain.sensors.len());
    for (s, sensor) in chain.sensors.iter().enumerate() {
        let mut directions =
            RestDirections { up: None, field: None, up_std: 1.0, field_std: 1.0, field_reference: None };
        for (c, channel) in sensor.channels.iter().enumerate() {
            let col = offset + 3 * c;
            let mut sum = Vector3::zeros();
            for row in 0..count {
                let v = Vector3::new(z[row * m + col], z[row * m + col + 1], z[row * m + col + 2]);
                // A missing reading says nothing about the rest direction.
                if v.iter().all(|x| x.is_finite()) {
                    sum += v;
                }
            }
            let direction = sum.try_normalize(1e-12);
            let std = noise[s][3 * c];
            match channel {
                Channel::Acc => (directions.up, directions.up_std) = (direction, std / chain.gravity_base.norm()),
                Channel::Mag => (directions.field, directions.field_std) = (direction, std / chain.field_base.norm()),
                Channel::Gyr => {}
            }
        }
        offset += sensor.dim();
        result.push(directions);
    }
    result
}
