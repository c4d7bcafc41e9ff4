//! The structure the estimators see: joints as state blocks `[q, dq, ddq]` (seed eq. 4) and
//! sensors as observed nodes, each a function of the blocks it depends on (seed eq. 9-10).
//! Keeping this a trait lets the estimators run on the IMU chain and on test models alike.

/// Rows of one channel: a 3-axis modality (gyr, acc or mag) of one sensor, the unit that
/// gating keeps or leaves out.
pub const CHANNEL_DIM: usize = 3;

/// Range of a measurement noise standard deviation, in a model file or in the settings. A
/// reading's residual is weighted by 1 / std, squared and differentiated in the posture fit: a
/// std of 1e-300, or of 1e308, turns the fit's costs into infinities or zeros. No sensor is
/// that exact, and a channel that noisy tells nothing.
pub const MIN_NOISE_STD: f64 = 1e-9;
pub const MAX_NOISE_STD: f64 = 1e6;

pub trait MeasurementModel {
    /// Reusable storage for [`MeasurementModel::predict`] and [`MeasurementModel::predict_all`],
    /// so they need not allocate and may keep work from one call to reuse in the next.
    type Scratch: Default + Clone + std::fmt::Debug + Send;

    fn n_joints(&self) -> usize;
    /// State blocks of 3: the joints `0..n_joints`, then blocks that follow a random walk
    /// (gyroscope biases), then the last [`MeasurementModel::base_blocks`] blocks, a free
    /// base's translation. A sensor's `depends_on` may name any kind.
    fn n_blocks(&self) -> usize {
        self.n_joints()
    }
    /// The blocks of a free base's translation (0 for a fixed base).
    fn base_blocks(&self) -> usize {
        0
    }
    fn n_sensors(&self) -> usize;
    fn sensor_name(&self, s: usize) -> &str;
    /// Rows of sensor `s`'s reading: a multiple of [`CHANNEL_DIM`], one channel per modality.
    fn sensor_dim(&self, s: usize) -> usize;
    /// Block indices (ascending) that sensor `s` depends on.
    fn depends_on(&self, s: usize) -> &[usize];
    /// Predicted reading of sensor `s`. `sub_state` holds the 3 values of each block of
    /// `depends_on(s)` in that order; `out` has length `sensor_dim(s)`.
    fn predict(&self, s: usize, sub_state: &[f64], out: &mut [f64], scratch: &mut Self::Scratch);

    /// Modality of channel `c` of sensor `s`, for models whose channels have one.
    fn channel_kind(&self, _s: usize, _c: usize) -> Option<crate::kinematics::Channel> {
        None
    }

    /// Predicted readings of all sensors, stacked in model order, from the full state
    /// (per-joint blocks). Implementations share the work common to several sensors.
    fn predict_all(&self, state: &[f64], out: &mut [f64], scratch: &mut Self::Scratch);

    /// Offset of sensor `s` in the stacked measurement vector (sensors in model order).
    fn measurement_offset(&self, s: usize) -> usize {
        (0..s).map(|k| self.sensor_dim(k)).sum()
    }

    fn measurement_dim(&self) -> usize {
        (0..self.n_sensors()).map(|s| self.sensor_dim(s)).sum()
    }

    fn sensor_index(&self, name: &str) -> Option<usize> {
        (0..self.n_sensors()).find(|&s| self.sensor_name(s) == name)
    }
}

/// State indices of the blocks of `joints` in a full per-joint-block state vector.
pub fn block_indices(joints: &[usize]) -> Vec<usize> {
    joints.iter().flat_map(|&j| 3 * j..3 * j + 3).collect()
}

/// Order in which the unscented transform factors the covariance of a sub-state made of
/// `blocks` (laid out as [`MeasurementModel::predict`] takes it): the joint angles first, in
/// block order, then everything else. The readings are nonlinear in the angles, and the
/// sigma points along the later coordinates keep the angles at their mean, which the chain's
/// forward pass reuses (see [`crate::unscented::Unscented`]).
pub fn angles_first(blocks: &[usize], n_joints: usize) -> Vec<usize> {
    let is_angle = |i: usize| i % 3 == 0 && blocks[i / 3] < n_joints;
    let all = 0..3 * blocks.len();
    all.clone().filter(|&i| is_angle(i)).chain(all.filter(|&i| !is_angle(i))).collect()
}
