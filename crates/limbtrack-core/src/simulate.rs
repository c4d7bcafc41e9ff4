//! Simulator: joint trajectories with analytic derivatives, pushed through the same
//! measurement model the estimators use, plus Gaussian noise and gyroscope bias.

use crate::error::{Error, Result};
use crate::imu::sensor_reading;
use crate::kinematics::{Channel, JointState};
use crate::measurement::MeasurementModel;
use crate::model::{Model, Mounting};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal, UnitSphere};
use std::f64::consts::{PI, TAU};

/// One joint's trajectory: q(t) = offset + sum of sinusoids + sum of bumps, all analytic.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTrajectory {
    pub offset: f64,
    /// (amplitude, angular frequency [rad/s], phase): amplitude * cos(omega t + phase).
    pub sinusoids: Vec<(f64, f64, f64)>,
    /// (start [s], duration [s], amplitude): a sin^4 excursion out and back, smooth up to jerk.
    pub bumps: Vec<(f64, f64, f64)>,
}

impl JointTrajectory {
    pub fn at(&self, t: f64) -> JointState {
        let mut x = JointState { q: self.offset, dq: 0.0, ddq: 0.0 };
        for &(a, w, phase) in &self.sinusoids {
            let (s, c) = (w * t + phase).sin_cos();
            x.q += a * c;
            x.dq -= a * w * s;
            x.ddq -= a * w * w * c;
        }
        for &(start, duration, a) in &self.bumps {
            let tau = (t - start) / duration;
            if (0.0..=1.0).contains(&tau) {
                let rate = PI / duration;
                let (s, c) = (PI * tau).sin_cos();
                x.q += a * s.powi(4);
                x.dq += a * 4.0 * s.powi(3) * c * rate;
                x.ddq += a * (12.0 * s * s * c * c - 4.0 * s.powi(4)) * rate * rate;
            }
        }
        x
    }
}

/// What the simulated subject does.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// Seed eq. 30 with the given gamma [rad/s] (5-joint chains only).
    Paper { gamma: f64 },
    /// A fixed posture.
    Static { pose: Vec<f64> },
    /// Single-joint movements, one joint after the other: out to 80 degrees (or 80 % of the
    /// range if smaller; half as far for a free base's root joints) and back in 4 s, 1 s
    /// pause, from a relaxed posture.
    Functional,
    /// Band-limited random motion: per joint, a sum of sinusoids below `bandwidth` [Hz], of
    /// at most 0.5 rad (or 45 % of the range if smaller) about the relaxed posture moved
    /// inside the range, so that every joint of any chain or tree stays within its range; a
    /// free base's root joints move half as far, at half the frequencies.
    Random { bandwidth: f64 },
}

pub const SCENARIOS: [&str; 4] = ["paper", "static", "functional", "random"];

/// Default gamma of the paper's motion [rad/s] and bandwidth of the random one [Hz].
pub const DEFAULT_GAMMA: f64 = 0.5;
pub const DEFAULT_BANDWIDTH: f64 = 0.5;

impl Scenario {
    /// The scenario of [`SCENARIOS`] named `name` for a chain of `n_joints` joints, with those
    /// of `gamma`, `pose` (all zero unless given) and `bandwidth` it takes.
    pub fn named(
        name: &str,
        gamma: Option<f64>,
        pose: Option<Vec<f64>>,
        bandwidth: Option<f64>,
        n_joints: usize,
    ) -> Result<Scenario> {
        Ok(match name {
            "paper" => Scenario::Paper { gamma: gamma.unwrap_or(DEFAULT_GAMMA) },
            "static" => Scenario::Static { pose: pose.unwrap_or_else(|| vec![0.0; n_joints]) },
            "functional" => Scenario::Functional,
            "random" => Scenario::Random { bandwidth: bandwidth.unwrap_or(DEFAULT_BANDWIDTH) },
            other => {
                return Err(Error::Input(format!("unknown scenario '{other}'; choose one of {}", SCENARIOS.join(", "))))
            }
        })
    }
}

/// Largest excursion of a joint in the random scenario [rad], about its centre.
const RANDOM_EXCURSION: f64 = 0.5;

/// What the root's orientation joints move of a limb joint's excursion and speed: a body
/// leans and turns less, and slower, than it swings its arms and legs.
const ROOT_SHARE: f64 = 0.5;

/// The joints of a free base's root segment: on a free base, those every sensor depends on
/// (the pelvis of a body, the hand-held segment of chain9). None on a base that stays put.
fn root_joints(model: &Model) -> Vec<bool> {
    let chain = &model.chain;
    (0..chain.n_joints())
        .map(|j| model.base.is_some() && (0..chain.sensors.len()).all(|s| chain.depends_on(s).contains(&j)))
        .collect()
}

/// Relaxed posture of the scenarios: zero (the arm hanging, away from the shoulder's gimbal
/// lock at q2 = +-90 degrees), moved into each joint's range.
fn relaxed(model: &Model) -> Vec<f64> {
    model
        .chain
        .joints
        .iter()
        .map(|joint| match joint.range {
            Some((lo, hi)) => 0f64.clamp(lo, hi),
            None => 0.0,
        })
        .collect()
}

impl Scenario {
    pub fn trajectories(&self, model: &Model, duration: f64, seed: u64) -> Result<Vec<JointTrajectory>> {
        let n = model.chain.n_joints();
        match self {
            Scenario::Paper { gamma } => {
                if n != 5 {
                    return Err(Error::Input(format!("scenario 'paper' needs a 5-joint chain, the model has {n}")));
                }
                let g = *gamma;
                let cos = |a: f64, w: f64| (a, w, 0.0);
                // Eq. 30 rewritten as sums of cosines:
                // cos^2(gt) + sin^2(2gt) = 1 + cos(2gt)/2 - cos(4gt)/2, etc.
                Ok(vec![
                    JointTrajectory {
                        offset: 1.0,
                        sinusoids: vec![cos(0.5, 2.0 * g), cos(-0.5, 4.0 * g)],
                        ..Default::default()
                    },
                    JointTrajectory { offset: 0.0, sinusoids: vec![cos(1.0, g)], ..Default::default() },
                    JointTrajectory::default(),
                    JointTrajectory {
                        offset: 1.0,
                        sinusoids: vec![cos(0.5, 2.0 * g), cos(0.5, 4.0 * g)],
                        ..Default::default()
                    },
                    JointTrajectory { offset: 0.0, sinusoids: vec![(1.0, g, PI / 2.0)], ..Default::default() },
                ])
            }
            Scenario::Static { pose } => {
                if pose.len() != n {
                    return Err(Error::Input(format!("static pose: expected {n} joint angles, got {}", pose.len())));
                }
                Ok(pose.iter().map(|&q| JointTrajectory { offset: q, ..Default::default() }).collect())
            }
            Scenario::Functional => {
                let base = relaxed(model);
                let root = root_joints(model);
                let mut trajectories: Vec<JointTrajectory> =
                    base.iter().map(|&q| JointTrajectory { offset: q, ..Default::default() }).collect();
                let (move_s, pause_s) = (4.0, 1.0);
                let mut start = 1.0;
                let mut j = 0;
                while start + move_s <= duration {
                    let joint = &model.chain.joints[j];
                    let limit = 80f64.to_radians() * if root[j] { ROOT_SHARE } else { 1.0 };
                    let amplitude = match joint.range {
                        Some((_, hi)) => limit.min(0.8 * (hi - base[j])),
                        None => limit,
                    };
                    trajectories[j].bumps.push((start, move_s, amplitude));
                    start += move_s + pause_s;
                    j = (j + 1) % n;
                }
                Ok(trajectories)
            }
            Scenario::Random { bandwidth } => {
                if !(bandwidth.is_finite() && *bandwidth > 0.0) {
                    return Err(Error::Input(format!("random bandwidth must be > 0 Hz, got {bandwidth}")));
                }
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6e64);
                let base = relaxed(model);
                let root = root_joints(model);
                Ok(base
                    .iter()
                    .zip(&model.chain.joints)
                    .zip(root)
                    .map(|((&q, joint), root)| {
                        let share = if root { ROOT_SHARE } else { 1.0 };
                        // The sum of |amplitudes| bounds the excursion (0.5 rad, keeping the
                        // shoulder clear of gimbal lock), and within the range its centre
                        // moves off the relaxed posture as far as the range needs: an elbow
                        // or knee, straight when relaxed, bends about a few degrees' flexion.
                        let (excursion, centre) = match joint.range {
                            Some((lo, hi)) => {
                                let excursion = (share * RANDOM_EXCURSION).min(0.45 * (hi - lo));
                                (excursion, q.clamp(lo + excursion, hi - excursion))
                            }
                            None => (share * RANDOM_EXCURSION, q),
                        };
                        let weights: Vec<f64> = (0..6).map(|_| rng.random_range(0.2..1.0)).collect();
                        let total: f64 = weights.iter().sum();
                        let sinusoids = weights
                            .iter()
                            .map(|w| {
                                let f = rng.random_range(0.05 * bandwidth..*bandwidth);
                                (excursion * w / total, TAU * f * share, rng.random_range(0.0..TAU))
                            })
                            .collect();
                        JointTrajectory { offset: centre, sinusoids, bumps: Vec::new() }
                    })
                    .collect())
            }
        }
    }
}

/// Gyroscope bias of the simulated sensors, constant over the recording.
#[derive(Debug, Clone, PartialEq)]
pub enum GyroBias {
    None,
    /// The same bias vector [rad/s] on every sensor.
    Fixed([f64; 3]),
    /// Each axis of each sensor drawn from N(0, std^2) [rad/s].
    Random {
        std: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimulationParams {
    pub duration: f64,
    pub rate_hz: f64,
    pub seed: u64,
    /// Noise standard deviation per channel (gyr, acc, mag); `None` takes the model's.
    pub noise: [Option<f64>; 3],
    pub gyr_bias: GyroBias,
    /// Random offset of each time stamp, as a fraction of the nominal step (< 0.5), so that
    /// estimators meet irregular sampling.
    pub time_jitter: f64,
    /// Magnetometer distortion of every sensor, reading = soft_iron * field + hard_iron.
    pub mag_distortion: Option<MagDistortion>,
    /// The local field each sensor's magnetometer reads, in the base frame, one per sensor,
    /// in place of the model's: near a body the field differs from sensor to sensor in
    /// heading, dip and strength. Empty: the model's field everywhere.
    pub sensor_fields: Vec<nalgebra::Vector3<f64>>,
    /// Bursts of magnetic disturbance (a magnet or a steel tool passing by).
    pub mag_disturbances: Vec<MagDisturbance>,
    /// Iron in the room, each piece a magnetic dipole fixed in the base frame: its field adds
    /// to every sensor's local field and changes as the sensor moves, so that a segment
    /// carried past it reads another field at every posture.
    pub magnetic_dipoles: Vec<MagneticDipole>,
    /// Translation of the base (a hand-held or walking root), which every accelerometer
    /// reads; none: the base stays put.
    pub base_motion: Option<BaseMotion>,
    /// Soft-tissue wobble of every sensor's mount; none: the sensors sit rigidly.
    pub mount_wobble: Option<MountWobble>,
    /// Sensors strapped on off the model's mounting; none: each sits where the model says.
    pub mounting_error: Option<MountingError>,
}

/// Sensors strapped on by hand: each sits turned by `angle` [rad] about an axis drawn
/// uniformly on the sphere, in its own frame, from the model's mounting rotation, and moved
/// by `offset` [m] in a direction drawn likewise from the model's position. The readings are
/// those of the sensors where they sit; a tracker knows only the model's mountings.
#[derive(Debug, Clone, PartialEq)]
pub struct MountingError {
    pub angle: f64,
    pub offset: f64,
}

impl MountingError {
    /// Each sensor's true mounting, drawn from `seed` on a stream of its own, so that every
    /// other draw of a simulation, and so its readings' noise, stays as without the error.
    pub fn mountings(&self, model: &Model, seed: u64) -> Result<Vec<Mounting>> {
        if !(self.angle.is_finite() && (0.0..=PI).contains(&self.angle)) {
            return Err(Error::Input(format!("mounting error: angle must be in [0, pi] rad, got {}", self.angle)));
        }
        if !(self.offset.is_finite() && self.offset >= 0.0) {
            return Err(Error::Input(format!("mounting error: offset must be >= 0 m, got {}", self.offset)));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d6f_756e);
        let mut direction = || nalgebra::Unit::new_normalize(nalgebra::Vector3::from(UnitSphere.sample(&mut rng)));
        Ok(model
            .mountings()
            .into_iter()
            .map(|nominal| {
                let [w, x, y, z] = nominal.rotation;
                let rotation = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
                    * nalgebra::UnitQuaternion::from_axis_angle(&direction(), self.angle);
                let position = nalgebra::Vector3::from(nominal.position) + direction().into_inner() * self.offset;
                Mounting { position: position.into(), rotation: [rotation.w, rotation.i, rotation.j, rotation.k] }
            })
            .collect())
    }
}

/// Smooth random translation of the base along each axis: a sum of sines of random
/// frequency up to `bandwidth` [Hz] and random phase, of peak displacement about `amplitude`
/// [m].
#[derive(Debug, Clone, PartialEq)]
pub struct BaseMotion {
    pub amplitude: f64,
    pub bandwidth: f64,
}

/// Soft tissue under each sensor's mount: the sensor turns against its segment by a small
/// random angle about each of its axes, a sum of sines of random frequency between
/// `bandwidth / 2` and `bandwidth` [Hz], of peak angle about `amplitude` [rad]. The gyroscope
/// reads the wobble's rate (`amplitude` 0.01 rad at 10 Hz is about 0.5 rad/s), and every
/// channel is read in the turned frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MountWobble {
    pub amplitude: f64,
    pub bandwidth: f64,
}

/// Sines per axis of a [`Wave`].
const SINES: usize = 4;

/// A smooth random signal per axis: (amplitude, angular frequency, phase) of each sine.
#[derive(Debug, Clone)]
struct Wave([[(f64, f64, f64); SINES]; 3]);

impl Wave {
    /// Sines of random frequency in [`low`, `high`] Hz summing to a peak of about `amplitude`.
    fn random(amplitude: f64, low: f64, high: f64, what: &str, rng: &mut ChaCha8Rng) -> Result<Self> {
        if !(amplitude.is_finite() && amplitude >= 0.0 && high.is_finite() && high > 0.0) {
            return Err(Error::Input(format!(
                "{what} needs amplitude >= 0 and bandwidth > 0 Hz, got {amplitude}, {high}"
            )));
        }
        let each = amplitude / SINES as f64;
        Ok(Wave(std::array::from_fn(|_| {
            std::array::from_fn(|_| {
                let f = rng.random_range(low..high);
                (each, 2.0 * std::f64::consts::PI * f, rng.random_range(0.0..2.0 * std::f64::consts::PI))
            })
        })))
    }

    /// The `derivative`-th time derivative at `t` (0, 1 or 2).
    fn at(&self, t: f64, derivative: i32) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::from_fn(|axis, _| {
            self.0[axis]
                .iter()
                .map(|(a, w, p)| {
                    let phase = w * t + p;
                    let d = match derivative {
                        0 => phase.sin(),
                        1 => phase.cos(),
                        _ => -phase.sin(),
                    };
                    a * w.powi(derivative) * d
                })
                .sum()
        })
    }
}

/// A field added to one sensor's local field, in the base frame, from `start` to `end` [s].
#[derive(Debug, Clone, PartialEq)]
pub struct MagDisturbance {
    pub sensor: usize,
    pub start: f64,
    pub end: f64,
    pub field: nalgebra::Vector3<f64>,
}

/// A magnetic dipole at `position` [m, base frame] of moment `moment` (base frame, in field
/// units times m^3): its field at r from it is (3 (m . u) u - m) / |r|^3, u = r / |r|.
#[derive(Debug, Clone, PartialEq)]
pub struct MagneticDipole {
    pub position: nalgebra::Vector3<f64>,
    pub moment: nalgebra::Vector3<f64>,
}

impl MagneticDipole {
    /// The field at `point` [m, base frame].
    pub fn field_at(&self, point: &nalgebra::Vector3<f64>) -> nalgebra::Vector3<f64> {
        let r = point - self.position;
        let distance = r.norm();
        let u = r / distance;
        (3.0 * self.moment.dot(&u) * u - self.moment) / distance.powi(3)
    }
}

/// Hard and soft iron: what nearby ferromagnetic material and offsets do to a magnetometer.
#[derive(Debug, Clone, PartialEq)]
pub struct MagDistortion {
    pub soft_iron: nalgebra::Matrix3<f64>,
    pub hard_iron: nalgebra::Vector3<f64>,
}

impl Default for SimulationParams {
    fn default() -> Self {
        SimulationParams {
            duration: 60.0,
            rate_hz: 100.0,
            seed: 0,
            noise: [None; 3],
            gyr_bias: GyroBias::None,
            time_jitter: 0.0,
            mag_distortion: None,
            sensor_fields: Vec::new(),
            mag_disturbances: Vec::new(),
            magnetic_dipoles: Vec::new(),
            base_motion: None,
            mount_wobble: None,
            mounting_error: None,
        }
    }
}

/// A simulated recording: time (N), readings (N x m, row-major, model order) and truth
/// (N x 3n, CSV layout: all q, all dq, all ddq).
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    pub t: Vec<f64>,
    pub z: Vec<f64>,
    pub truth: Vec<f64>,
    /// Gyroscope bias applied to each sensor (zeros for sensors without a gyroscope).
    pub gyr_bias: Vec<[f64; 3]>,
    /// The base's translation at each sample, with a base motion (empty without): N x 9,
    /// row-major, in the CSV layout of the joints' truth, its position x, y, z [m] about its
    /// mean, then its velocity [m/s], then its acceleration [m/s^2], in the base frame.
    pub base: Vec<f64>,
    /// Where each sensor sat, in model order: the model's mountings, or with a mounting
    /// error the true ones the readings come from.
    pub mountings: Vec<Mounting>,
}

pub fn simulate(model: &Model, scenario: &Scenario, params: &SimulationParams) -> Result<Simulation> {
    if !(params.duration.is_finite() && params.duration > 0.0) {
        return Err(Error::Input(format!("duration must be > 0 s, got {}", params.duration)));
    }
    if !(params.rate_hz.is_finite() && params.rate_hz > 0.0) {
        return Err(Error::Input(format!("rate must be > 0 Hz, got {}", params.rate_hz)));
    }
    if !(0.0..0.5).contains(&params.time_jitter) {
        return Err(Error::Input(format!("time jitter must be in [0, 0.5), got {}", params.time_jitter)));
    }
    if let Some(v) = params.noise.iter().flatten().find(|v| !(v.is_finite() && **v >= 0.0)) {
        return Err(Error::Input(format!("noise must be >= 0, got {v}")));
    }
    let mounted;
    let model = match &params.mounting_error {
        Some(error) => {
            mounted = model.with_mountings(&error.mountings(model, params.seed)?)?;
            &mounted
        }
        None => model,
    };
    let chain = &model.chain;
    let n = chain.n_joints();
    let m = chain.measurement_dim();
    if !params.sensor_fields.is_empty() && params.sensor_fields.len() != chain.sensors.len() {
        return Err(Error::Input(format!(
            "sensor fields: expected one per sensor ({}), got {}",
            chain.sensors.len(),
            params.sensor_fields.len()
        )));
    }
    if params.magnetic_dipoles.iter().any(|d| !(d.position.iter().chain(d.moment.iter()).all(|v| v.is_finite()))) {
        return Err(Error::Input("magnetic dipoles: position and moment must be finite".into()));
    }
    if let Some(d) = params.mag_disturbances.iter().find(|d| d.sensor >= chain.sensors.len() || !(d.start < d.end)) {
        return Err(Error::Input(format!(
            "magnetic disturbance {d:?}: no such sensor, or it does not start before it ends"
        )));
    }
    let trajectories = scenario.trajectories(model, params.duration, params.seed)?;
    let mut angles = vec![0.0; n];
    // Its own stream, so that a recording with a moving base has the same noise as without.
    let mut base_rng = ChaCha8Rng::seed_from_u64(params.seed ^ 0xba5e);
    let base_wave = match &params.base_motion {
        Some(b) => Some(Wave::random(b.amplitude, 0.1 * b.bandwidth, b.bandwidth, "base motion", &mut base_rng)?),
        None => None,
    };
    let wobbles = match &params.mount_wobble {
        Some(w) => (0..chain.sensors.len())
            .map(|_| Wave::random(w.amplitude, 0.5 * w.bandwidth, w.bandwidth, "mount wobble", &mut base_rng))
            .collect::<Result<Vec<_>>>()?,
        None => Vec::new(),
    };
    let mut base_truth = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let gyr_bias: Vec<[f64; 3]> = chain
        .sensors
        .iter()
        .map(|sensor| {
            if !sensor.channels.contains(&Channel::Gyr) {
                return Ok([0.0; 3]);
            }
            match &params.gyr_bias {
                GyroBias::None => Ok([0.0; 3]),
                GyroBias::Fixed(b) => Ok(*b),
                GyroBias::Random { std } => {
                    let normal = Normal::new(0.0, *std)
                        .map_err(|_| Error::Input(format!("gyroscope bias std must be >= 0, got {std}")))?;
                    Ok([normal.sample(&mut rng), normal.sample(&mut rng), normal.sample(&mut rng)])
                }
            }
        })
        .collect::<Result<_>>()?;
    let noise_std: Vec<Vec<f64>> = chain
        .sensors
        .iter()
        .zip(&model.sensor_noise)
        .map(|(sensor, defaults)| {
            sensor
                .channels
                .iter()
                .map(|&c| {
                    let k = Channel::ALL.iter().position(|a| *a == c).expect("known channel");
                    params.noise[k].unwrap_or_else(|| defaults.get(c).expect("noise for every channel"))
                })
                .collect()
        })
        .collect();

    let count = (params.duration * params.rate_hz).floor() as usize;
    let mut t = Vec::with_capacity(count);
    let mut z = vec![0.0; count * m];
    let mut truth = vec![0.0; count * 3 * n];
    let mut states = vec![JointState::default(); n];
    for k in 0..count {
        let jitter =
            if params.time_jitter > 0.0 { rng.random_range(-params.time_jitter..params.time_jitter) } else { 0.0 };
        let tk = (k as f64 + jitter) / params.rate_hz;
        t.push(tk);
        for (j, trajectory) in trajectories.iter().enumerate() {
            states[j] = trajectory.at(tk);
            let row = &mut truth[k * 3 * n..(k + 1) * 3 * n];
            row[j] = states[j].q;
            row[n + j] = states[j].dq;
            row[2 * n + j] = states[j].ddq;
        }
        if let Some(wave) = &base_wave {
            for derivative in 0..3 {
                base_truth.extend_from_slice(wave.at(tk, derivative).as_slice());
            }
        }
        let base = base_wave.as_ref().map(|wave| wave.at(tk, 2));
        let row = &mut z[k * m..(k + 1) * m];
        for (s, sensor) in chain.sensors.iter().enumerate() {
            let offset = chain.measurement_offset(s);
            let joints = chain.depends_on(s);
            let out = &mut row[offset..offset + sensor.dim()];
            sensor_reading(chain, s, |i| states[joints[i]], out);
            let local = params.sensor_fields.get(s).copied().unwrap_or(chain.field_base);
            let mut field = params
                .mag_disturbances
                .iter()
                .filter(|d| d.sensor == s && (d.start..d.end).contains(&tk))
                .fold(local, |f, d| f + d.field);
            let mut pose = None;
            if sensor.channels.contains(&Channel::Mag) && !params.magnetic_dipoles.is_empty() {
                angles.iter_mut().zip(&states).for_each(|(a, x)| *a = x.q);
                let carried = base_wave.as_ref().map_or_else(nalgebra::Vector3::zeros, |wave| wave.at(tk, 0));
                let at = *pose.insert(chain.sensor_pose(s, &angles));
                let at = at.translation.vector + carried;
                field = params.magnetic_dipoles.iter().fold(field, |f, d| f + d.field_at(&at));
            }
            let mag = sensor.channels.iter().position(|c| *c == Channel::Mag).filter(|_| field != chain.field_base);
            let acc = sensor.channels.iter().position(|c| *c == Channel::Acc).filter(|_| base.is_some());
            if mag.is_some() || acc.is_some() {
                let pose = pose.unwrap_or_else(|| {
                    angles.iter_mut().zip(&states).for_each(|(a, x)| *a = x.q);
                    chain.sensor_pose(s, &angles)
                });
                let sensor_from_base = pose.rotation.inverse();
                if let Some(c) = mag {
                    out[3 * c..3 * c + 3].copy_from_slice((sensor_from_base * field).as_slice());
                }
                if let (Some(c), Some(base)) = (acc, &base) {
                    let a = sensor_from_base * base;
                    out[3 * c..3 * c + 3].iter_mut().zip(a.iter()).for_each(|(v, a)| *v += a);
                }
            }
            if let Some(wave) = wobbles.get(s) {
                // The mount turned by the wobble angle: every vector is read in the turned
                // frame, and the gyroscope adds the turn's own rate.
                let turned = nalgebra::Rotation3::new(wave.at(tk, 0)).inverse();
                let rate = wave.at(tk, 1);
                for (c, channel) in sensor.channels.iter().enumerate() {
                    let mut v = turned * nalgebra::Vector3::from_column_slice(&out[3 * c..3 * c + 3]);
                    if *channel == Channel::Gyr {
                        v += rate;
                    }
                    out[3 * c..3 * c + 3].copy_from_slice(v.as_slice());
                }
            }
            for (c, channel) in sensor.channels.iter().enumerate() {
                if let (Channel::Mag, Some(d)) = (channel, &params.mag_distortion) {
                    let v =
                        d.soft_iron * nalgebra::Vector3::new(out[3 * c], out[3 * c + 1], out[3 * c + 2]) + d.hard_iron;
                    out[3 * c..3 * c + 3].copy_from_slice(v.as_slice());
                }
                for axis in 0..3 {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    out[3 * c + axis] += noise_std[s][c] * e;
                    if *channel == Channel::Gyr {
                        out[3 * c + axis] += gyr_bias[s][axis];
                    }
                }
            }
        }
    }
    Ok(Simulation { t, z, truth, gyr_bias, base: base_truth, mountings: model.mountings() })
}
