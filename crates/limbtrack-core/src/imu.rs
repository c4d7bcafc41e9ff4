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
