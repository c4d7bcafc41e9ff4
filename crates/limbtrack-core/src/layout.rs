//! The estimates' layout: the filters keep per-joint blocks [q1, dq1, ddq1, q2, ...], the
//! estimates are written as the CSV columns are, [q1..qn, dq1..dqn, ddq1..ddqn], each with its
//! standard deviation; and each angle is reported as its 2 pi-equivalent inside its joint's
//! range.

use crate::gaussian::Moment;
use crate::kinematics::Chain;
use nalgebra::DVector;

/// Replaces each joint angle of a per-joint-block state by its 2 pi-equivalent inside the
/// joint's range: readings are 2 pi-periodic in every angle, so no prediction changes.
pub fn wrap_angles(chain: &Chain, mean: &mut DVector<f64>) {
    for (j, joint) in chain.joints.iter().enumerate() {
        mean[3 * j] = joint.equivalent_angle(mean[3 * j]);
    }
}

/// For each position of the CSV layout [q1..qn, dq1..dqn, ddq1..ddqn], the index of the same
/// element in the per-joint-block layout [q1, dq1, ddq1, q2, ...] of the filters.
pub fn csv_order(n_joints: usize) -> Vec<usize> {
    (0..3).flat_map(|d| (0..n_joints).map(move |j| 3 * j + d)).collect()
}

/// Mean and standard deviation of the `n` joints of `state` in CSV layout.
pub fn write_csv_layout(state: &Moment, n: usize, mean: &mut [f64], std: &mut [f64]) {
    write_blocks_layout(state, 0..n, mean, std);
}

/// Mean and standard deviation of the `blocks` of `state` in CSV layout: the value of each,
/// then the rate of each, then the acceleration of each (the joints' blocks, a free base's).
pub fn write_blocks_layout(state: &Moment, blocks: std::ops::Range<usize>, mean: &mut [f64], std: &mut [f64]) {
    let n = blocks.len();
    for d in 0..3 {
        for (j, b) in blocks.clone().enumerate() {
            let i = 3 * b + d;
            mean[d * n + j] = state.mean[i];
            std[d * n + j] = state.cov[(i, i)].max(0.0).sqrt();
        }
    }
}

/// Covariance of the `n` joints of `state` in CSV layout, row-major 3n x 3n.
pub fn write_csv_covariance(state: &Moment, n: usize, cov: &mut [f64]) {
    let order = |k: usize| 3 * (k % n) + k / n;
    for r in 0..3 * n {
        for c in 0..3 * n {
            cov[r * 3 * n + c] = state.cov[(order(r), order(c))];
        }
    }
}
