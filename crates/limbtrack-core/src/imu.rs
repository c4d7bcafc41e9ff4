//! IMU measurement model h(x) (seed eq. 2, 7-10): gyroscope, accelerometer and magnetometer
//! readings of a sensor rigidly attached to a frame of the chain.

use crate::estimators::process::BASE_BLOCKS;
use crate::kinematics::{Chain, Channel, FrameMotion, FrameRates, JointState};
use crate::measurement::MeasurementModel;
use nalgebra::{Matrix3, Vector3};

/// Readings of sensor `s`; `joint(k)` is the state of the k-th joint on the path to its frame.
/// Writes `3 * channels` values into `out` in `Channel::ALL` order.
pub fn sensor_reading(chain: &Chain, s: usize, joint: impl Fn(usize) -> JointState, out: &mut [f64]) {
    let frame = chain.frame_motion(chain.sensors[s].frame, joint);
    reading_at(chain, s, &frame, out);
}

/// Readings of sensor `s` given the motion of the frame it is rigid with.
pub fn reading_at(chain: &Chain, s: usize, frame: &FrameMotion, out: &mut [f64]) {
    SensorPose::new(chain, s, &frame.base_from_frame).reading(&chain.sensors[s].channels, &frame.rates, out);
}

/// What sensor `s` reads with the chain at rest and its frame turned by `base_from_frame`
/// (from [`Chain::frame_orientations`]): the accelerometer's and the magnetometer's readings,
/// in the sensor frame. They are those of [`sensor_reading`] with zero rates, bitwise, without
/// the rates' work: the fit of the initial posture evaluates them some ten thousand times.
pub fn rest_reading(chain: &Chain, s: usize, base_from_frame: &Matrix3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let pose = SensorPose::new(chain, s, base_from_frame);
    (Vector3::zeros() - pose.gravity_sensor, pose.field_sensor)
}

/// What a sensor's reading takes from its frame's orientation alone.
#[derive(Debug, Clone, Copy)]
struct SensorPose {
    base_from_sensor: Matrix3<f64>,
    /// From the frame's origin to the sensor, in the base frame.
    offset_base: Vector3<f64>,
    gravity_sensor: Vector3<f64>,
    field_sensor: Vector3<f64>,
}

impl SensorPose {
    fn new(chain: &Chain, s: usize, base_from_frame: &Matrix3<f64>) -> Self {
        let sensor = &chain.sensors[s];
        let base_from_sensor = base_from_frame * sensor.frame_from_sensor;
        SensorPose {
            base_from_sensor,
            offset_base: base_from_frame * sensor.position,
            gravity_sensor: base_from_sensor.tr_mul(&chain.gravity_base),
            field_sensor: base_from_sensor.tr_mul(&chain.field_base),
        }
    }

    /// Writes `3 * channels.len()` values into `out` in the order of `channels`.
    #[inline]
    fn reading(&self, channels: &[Channel], frame: &FrameRates, out: &mut [f64]) {
        for (k, &channel) in channels.iter().enumerate() {
            let v = match channel {
                Channel::Gyr => self.base_from_sensor.tr_mul(&frame.omega),
                Channel::Acc => {
                    // Specific force: the accelerometer cannot tell gravity from acceleration,
                    // so it reads the sensor point's acceleration minus gravity (+|g| up at rest).
                    let r = &self.offset_base;
                    let accel = frame.accel + frame.omega_dot.cross(r) + frame.omega.cross(&frame.omega.cross(r));
                    self.base_from_sensor.tr_mul(&accel) - self.gravity_sensor
                }
                Channel::Mag => self.field_sensor,
            };
            out[3 * k..3 * k + 3].copy_from_slice(v.as_slice());
        }
    }
}

/// A joint's frame pose as last computed, with what it was computed from.
#[derive(Debug, Clone, Copy)]
struct JointPose {
    q: f64,
    /// Stamp of the parent frame's pose it was computed from.
    parent_stamp: u64,
    stamp: u64,
    base_from_frame: Matrix3<f64>,
    /// From the parent's origin to this frame's, in the base frame.
    offset_base: Vector3<f64>,
}

/// Storage of the chain's forward pass, reused from call to call. Besides the rates of the
/// last pass it keeps, per joint and per sensor, the pose of the posture it last saw: the
/// unscented transform draws most sigma points at the mean joint angles (see
/// [`crate::unscented`]), and the trigonometry and rotations of a posture seen before, bitwise,
/// are reused. A stamp per pose tells its children whether what they were computed from is
/// still current.
#[derive(Debug, Clone, Default)]
pub struct ForwardScratch {
    /// Per frame (the base, then one per joint), the rates of the current pass.
    rates: Vec<FrameRates>,
    joints: Vec<JointPose>,
    /// Per sensor, its pose and the stamp of its frame's pose it was computed from.
    sensors: Vec<(u64, SensorPose)>,
    next_stamp: u64,
    base: Matrix3<f64>,
    /// The last kinematic reading of [`ImuGraph`] and what it was computed from.
    memo: Memo,
}

/// A reading of the chain alone (before the gyroscope biases are added) with its inputs: the
/// sensor it is of (`None`: all sensors), the joints' values and the base's acceleration. The
/// sigma points along a bias's coordinates leave every joint at the mean, and a bias enters its
/// gyroscope's reading by addition, so those points reuse the chain's reading at the mean,
/// bitwise, rather than passing along the chain again.
#[derive(Debug, Clone, Default)]
struct Memo {
    sensor: Option<Option<usize>>,
    joints: Vec<f64>,
    base_accel: Vector3<f64>,
    reading: Vec<f64>,
}

impl Memo {
    /// Writes the reading of `sensor` for `joints` and `base_accel` into `out`: the memo's, if
    /// it is of the same inputs (bitwise; a NaN never matches), else `compute`'s, which the
    /// memo then keeps.
    fn read(
        scratch: &mut ForwardScratch,
        sensor: Option<usize>,
        joints: &[f64],
        base_accel: &Vector3<f64>,
        out: &mut [f64],
        compute: impl FnOnce(&mut ForwardScratch, &mut [f64]),
    ) {
        let memo = &scratch.memo;
        if memo.sensor == Some(sensor) && memo.base_accel == *base_accel && memo.joints == joints {
            out.copy_from_slice(&memo.reading);
            return;
        }
        compute(scratch, out);
        let memo = &mut scratch.memo;
        memo.sensor = Some(sensor);
        memo.joints.clear();
        memo.joints.extend_from_slice(joints);
        memo.base_accel = *base_accel;
        memo.reading.clear();
        memo.reading.extend_from_slice(out);
    }
}

/// Stamp of the base frame's pose, which never changes.
const BASE_STAMP: u64 = 0;

impl ForwardScratch {
    /// Sizes the storage for `chain` on first use; a no-op afterwards.
    fn fit(&mut self, chain: &Chain) {
        if self.rates.len() == chain.n_joints() + 1 && self.sensors.len() == chain.sensors.len() {
            return;
        }
        let unseen = JointPose {
            q: f64::NAN,
            parent_stamp: u64::MAX,
            stamp: u64::MAX,
            base_from_frame: Matrix3::identity(),
            offset_base: Vector3::zeros(),
        };
        self.rates = vec![FrameRates::default(); chain.n_joints() + 1];
        self.joints = vec![unseen; chain.n_joints()];
        let pose = SensorPose {
            base_from_sensor: Matrix3::identity(),
            offset_base: Vector3::zeros(),
            gravity_sensor: Vector3::zeros(),
            field_sensor: Vector3::zeros(),
        };
        self.sensors = vec![(u64::MAX, pose); chain.sensors.len()];
        self.next_stamp = BASE_STAMP + 1;
        self.base = Matrix3::identity();
    }

    /// Orientation and stamp of a frame's pose in the current pass.
    fn frame_pose(&self, frame: usize) -> (&Matrix3<f64>, u64) {
        if frame == 0 {
            (&self.base, BASE_STAMP)
        } else {
            let pose = &self.joints[frame - 1];
            (&pose.base_from_frame, pose.stamp)
        }
    }

    /// Moves the pass across joint `j`, whose parent frame this pass has already reached.
    #[inline]
    fn advance(&mut self, chain: &Chain, j: usize, x: JointState) {
        let joint = &chain.joints[j];
        let (earlier, rest) = self.joints.split_at_mut(j);
        let (parent_from, parent_stamp) = match joint.parent {
            0 => (&self.base, BASE_STAMP),
            p => (&earlier[p - 1].base_from_frame, earlier[p - 1].stamp),
        };
        let pose = &mut rest[0];
        // A NaN angle never equals itself, so it is always recomputed.
        if !(pose.q == x.q && pose.parent_stamp == parent_stamp) {
            let (base_from_frame, offset_base) = joint.link.child_in_base(parent_from, x.q);
            *pose = JointPose { q: x.q, parent_stamp, stamp: self.next_stamp, base_from_frame, offset_base };
            self.next_stamp += 1;
        }
        let axis = parent_from.column(2).into_owned();
        self.rates[j + 1] = self.rates[joint.parent].through(&axis, &pose.offset_base, x.dq, x.ddq);
    }

    /// Reading of sensor `s`, whose frame this pass has reached.
    #[inline]
    fn read(&mut self, chain: &Chain, s: usize, out: &mut [f64]) {
        let frame = chain.sensors[s].frame;
        let (base_from_frame, stamp) = self.frame_pose(frame);
        if self.sensors[s].0 != stamp {
            self.sensors[s] = (stamp, SensorPose::new(chain, s, base_from_frame));
        }
        self.sensors[s].1.reading(&chain.sensors[s].channels, &self.rates[frame], out);
    }
}

fn joint_state(x: &[f64], k: usize) -> JointState {
    JointState { q: x[3 * k], dq: x[3 * k + 1], ddq: x[3 * k + 2] }
}

impl MeasurementModel for Chain {
    type Scratch = ForwardScratch;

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

    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64], scratch: &mut ForwardScratch) {
        self.predict_carried(s, sub_state, &Vector3::zeros(), out, scratch);
    }

    fn predict_all(&self, state: &[f64], out: &mut [f64], scratch: &mut ForwardScratch) {
        self.predict_all_carried(state, &Vector3::zeros(), out, scratch);
    }
}

impl Chain {
    /// [`MeasurementModel::predict`] with the base accelerating by `base_accel` (base frame):
    /// every frame then accelerates with it, and every accelerometer reads it.
    pub fn predict_carried(
        &self,
        s: usize,
        sub_state: &[f64],
        base_accel: &Vector3<f64>,
        out: &mut [f64],
        scratch: &mut ForwardScratch,
    ) {
        scratch.fit(self);
        scratch.rates[0].accel = *base_accel;
        for (k, &j) in Chain::depends_on(self, s).iter().enumerate() {
            scratch.advance(self, j, joint_state(sub_state, k));
        }
        scratch.read(self, s, out);
    }

    /// [`MeasurementModel::predict_all`] with the base accelerating by `base_accel`: one
    /// forward pass over the whole tree, then every sensor reads its frame, so joints shared
    /// by several sensors (the shoulder, for both arm sensors) are evaluated once.
    pub fn predict_all_carried(
        &self,
        state: &[f64],
        base_accel: &Vector3<f64>,
        out: &mut [f64],
        scratch: &mut ForwardScratch,
    ) {
        scratch.fit(self);
        scratch.rates[0].accel = *base_accel;
        for j in 0..self.joints.len() {
            scratch.advance(self, j, joint_state(state, j));
        }
        let mut offset = 0;
        for (s, sensor) in self.sensors.iter().enumerate() {
            let dim = sensor.dim();
            scratch.read(self, s, &mut out[offset..offset + dim]);
            offset += dim;
        }
    }
}

/// The chain as the estimators see it: its joints, plus, when asked for, one gyroscope-bias
/// block per sensor with a gyroscope and a free base's translation. A bias is local to its
/// sensor in the graphical model: it is a neighbour of that sensor only, so message passing
/// keeps the sensor's locality. The base's translation is a neighbour of every accelerometer,
/// as the root joints are of every sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuGraph {
    chain: Chain,
    /// Per sensor, its bias block, if it has one.
    bias_block: Vec<Option<usize>>,
    /// The first of the base translation's blocks (x, y, z), for a free base.
    base_block: Option<usize>,
    depends: Vec<Vec<usize>>,
}

impl ImuGraph {
    pub fn new(chain: Chain, estimate_gyr_bias: bool, free_base: bool) -> Self {
        let n = chain.n_joints();
        let mut next = n;
        let mut bias_block = Vec::with_capacity(chain.sensors.len());
        for sensor in &chain.sensors {
            let block = (estimate_gyr_bias && sensor.channels.contains(&Channel::Gyr)).then(|| {
                next += 1;
                next - 1
            });
            bias_block.push(block);
        }
        let base_block = free_base.then_some(next);
        let depends = chain
            .sensors
            .iter()
            .enumerate()
            .map(|(s, sensor)| {
                let mut blocks = chain.depends_on(s).to_vec();
                blocks.extend(bias_block[s]);
                if let Some(b) = base_block.filter(|_| sensor.channels.contains(&Channel::Acc)) {
                    blocks.extend(b..b + BASE_BLOCKS);
                }
                blocks
            })
            .collect();
        ImuGraph { chain, bias_block, base_block, depends }
    }

    /// Whether the base translates (its translation has state blocks).
    pub fn free_base(&self) -> bool {
        self.base_block.is_some()
    }

    /// The base's acceleration from the translation blocks' values laid out [p, dp, ddp] per
    /// axis.
    fn base_accel(blocks: &[f64]) -> Vector3<f64> {
        Vector3::new(blocks[2], blocks[5], blocks[8])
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
    type Scratch = ForwardScratch;

    fn n_joints(&self) -> usize {
        self.chain.n_joints()
    }

    fn n_blocks(&self) -> usize {
        self.chain.n_joints() + self.n_biases() + self.base_blocks()
    }

    fn base_blocks(&self) -> usize {
        if self.free_base() {
            BASE_BLOCKS
        } else {
            0
        }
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

    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64], scratch: &mut ForwardScratch) {
        let joints = 3 * self.chain.depends_on(s).len();
        let biased = self.bias_block[s].is_some();
        let carried = self.depends[s].len() > self.chain.depends_on(s).len() + usize::from(biased);
        let base_accel = if carried {
            ImuGraph::base_accel(&sub_state[sub_state.len() - 3 * BASE_BLOCKS..])
        } else {
            Vector3::zeros()
        };
        let chain = &self.chain;
        let joint_values = &sub_state[..joints];
        Memo::read(scratch, Some(s), joint_values, &base_accel, out, |scratch, out| {
            chain.predict_carried(s, joint_values, &base_accel, out, scratch)
        });
        if biased {
            self.add_bias(s, &sub_state[joints..joints + 3], out);
        }
    }

    fn predict_all(&self, state: &[f64], out: &mut [f64], scratch: &mut ForwardScratch) {
        let base_accel = match self.base_block {
            Some(b) => ImuGraph::base_accel(&state[3 * b..3 * (b + BASE_BLOCKS)]),
            None => Vector3::zeros(),
        };
        let chain = &self.chain;
        let joint_values = &state[..3 * chain.n_joints()];
        Memo::read(scratch, None, joint_values, &base_accel, out, |scratch, out| {
            chain.predict_all_carried(state, &base_accel, out, scratch)
        });
        for (s, block) in self.bias_block.iter().enumerate() {
            if let Some(b) = block {
                let offset = self.chain.measurement_offset(s);
                self.add_bias(s, &state[3 * b..3 * b + 3], &mut out[offset..]);
            }
        }
    }
}
