//! IMU measurement model h(x) (seed eq. 2, 7-10): gyroscope, accelerometer and magnetometer
//! readings of a sensor rigidly attached to a frame of the chain.

use crate::kinematics::{Chain, Channel, FrameMotion, JointState};
use crate::measurement::MeasurementModel;
use nalgebra::Vector3;

/// Readings of sensor `s`; `joint(k)` is the state of the k-th joint on the path to its frame.
/// Writes `3 * channels` values into `out` in `Channel::ALL` order.
pub fn sensor_reading(chain: &Chain, s: usize, joint: impl Fn(usize) -> JointState, out: &mut [f64]) {
    let frame = chain.frame_motion(chain.sensors[s].frame, joint);
    reading_at(chain, s, &frame, out);
}

/// Readings of sensor `s` given the motion of the frame it is rigid with.
pub fn reading_at(chain: &Chain, s: usize, frame: &FrameMotion, out: &mut [f64]) {
    let sensor = &chain.sensors[s];
    let base_from_sensor = frame.base_from_frame * sensor.frame_from_sensor;
    let mut k = 0;
    for &channel in &sensor.channels {
        let v_base: Vector3<f64> = match channel {
            Channel::Gyr => frame.omega_base,
            Channel::Acc => {
                // Specific force: the accelerometer cannot tell gravity from acceleration, so it
                // reads the sensor point's acceleration minus gravity (+|g| up at rest).
                let r = frame.base_from_frame * sensor.position;
                let accel = frame.accel_base
                    + frame.omega_dot_base.cross(&r)
                    + frame.omega_base.cross(&frame.omega_base.cross(&r));
                accel - chain.gravity_base
            }
            Channel::Mag => chain.field_base,
        };
        let v = base_from_sensor.tr_mul(&v_base);
        out[k..k + 3].copy_from_slice(v.as_slice());
        k += 3;
    }
}

impl MeasurementModel for Chain {
    type Scratch = Vec<FrameMotion>;

    fn n_joints(&self) -> usize {
        self.joints.len()
    }

    fn n_sensors(&self) -> usize {
        self.sensors.len()
    }

    fn sensor_name(&self, s: usize) -> &str {
        &self.sensors[s].name
    }

    fn sensor_dim(&self, s: usize) -> usize {
        self.sensors[s].dim()
    }

    fn depends_on(&self, s: usize) -> &[usize] {
        Chain::depends_on(self, s)
    }

    fn channel_kind(&self, s: usize, c: usize) -> Option<Channel> {
        self.sensors[s].channels.get(c).copied()
    }

    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64]) {
        sensor_reading(
            self,
            s,
            |k| JointState { q: sub_state[3 * k], dq: sub_state[3 * k + 1], ddq: sub_state[3 * k + 2] },
            out,
        );
    }

    /// One forward pass over the whole tree, then every sensor reads its frame: joints shared
    /// by several sensors (the shoulder, for both arm sensors) are evaluated once.
    fn predict_all(&self, state: &[f64], out: &mut [f64], frames: &mut Vec<FrameMotion>) {
        frames.clear();
        frames.push(FrameMotion::base());
        for (j, joint) in self.joints.iter().enumerate() {
            let x = JointState { q: state[3 * j], dq: state[3 * j + 1], ddq: state[3 * j + 2] };
            let next = frames[joint.parent].through(&joint.link, x);
            frames.push(next);
        }
        let mut offset = 0;
        for (s, sensor) in self.sensors.iter().enumerate() {
            let dim = sensor.dim();
            reading_at(self, s, &frames[sensor.frame], &mut out[offset..offset + dim]);
            offset += dim;
        }
    }
}

/// The chain as the estimators see it: its joints, plus, when asked for, one gyroscope-bias
/// block per sensor with a gyroscope. A bias is local to its sensor in the graphical model:
/// it is a neighbour of that sensor only, so message passing keeps the sensor's locality.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuGraph {
    chain: Chain,
    /// Per sensor, its bias block, if it has one.
    bias_block: Vec<Option<usize>>,
    depends: Vec<Vec<usize>>,
}

impl ImuGraph {
    pub fn new(chain: Chain, estimate_gyr_bias: bool) -> Self {
        let n = chain.n_joints();
        let mut next = n;
        let mut bias_block = Vec::with_capacity(chain.sensors.len());
        let mut depends = Vec::with_capacity(chain.sensors.len());
        for (s, sensor) in chain.sensors.iter().enumerate() {
            let mut blocks = chain.depends_on(s).to_vec();
            let block = (estimate_gyr_bias && sensor.channels.contains(&Channel::Gyr)).then(|| {
                next += 1;
                next - 1
            });
            blocks.extend(block);
            bias_block.push(block);
            depends.push(blocks);
        }
        ImuGraph { chain, bias_block, depends }
    }

    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Number of gyroscope-bias blocks (0 when biases are not estimated).
    pub fn n_biases(&self) -> usize {
        self.bias_block.iter().flatten().count()
    }

    /// Gyroscope rows within sensor `s`'s reading: gyr is the first channel when present.
    fn add_bias(&self, s: usize, bias: &[f64], out: &mut [f64]) {
        out[..3].iter_mut().zip(bias).for_each(|(v, b)| *v += b);
        debug_assert_eq!(self.chain.sensors[s].channels[0], Channel::Gyr);
    }
}

impl MeasurementModel for ImuGraph {
    type Scratch = Vec<FrameMotion>;

    fn n_joints(&self) -> usize {
        self.chain.n_joints()
    }

    fn n_blocks(&self) -> usize {
        self.chain.n_joints() + self.n_biases()
    }

    fn n_sensors(&self) -> usize {
        self.chain.sensors.len()
    }

    fn sensor_name(&self, s: usize) -> &str {
        &self.chain.sensors[s].name
    }

    fn sensor_dim(&self, s: usize) -> usize {
        self.chain.sensors[s].dim()
    }

    fn depends_on(&self, s: usize) -> &[usize] {
        &self.depends[s]
    }

    fn channel_kind(&self, s: usize, c: usize) -> Option<Channel> {
        self.chain.sensors[s].channels.get(c).copied()
    }

    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64]) {
        let joints = 3 * self.chain.depends_on(s).len();
        self.chain.predict(s, &sub_state[..joints], out);
        if self.bias_block[s].is_some() {
            self.add_bias(s, &sub_state[joints..joints + 3], out);
        }
    }

    fn predict_all(&self, state: &[f64], out: &mut [f64], frames: &mut Vec<FrameMotion>) {
        self.chain.predict_all(state, out, frames);
        for (s, block) in self.bias_block.iter().enumerate() {
            if let Some(b) = block {
                let offset = self.chain.measurement_offset(s);
                self.add_bias(s, &state[3 * b..3 * b + 3], &mut out[offset..]);
            }
        }
    }
}
