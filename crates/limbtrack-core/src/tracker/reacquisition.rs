//! Re-acquisition: after a gap in the time stamps or a dropout, a joint the prediction knows
//! less than a fresh start would is fitted again to the sample's readings.

use super::Tracker;
use crate::estimators::init::{rest_directions, static_posture, Posture};
use crate::gaussian::Moment;
use crate::measurement::CHANNEL_DIM;

/// A re-acquisition: at sample `index` (time `t`), the prediction of `joints` knew less than
/// a fresh fit of the posture to that sample, which replaced it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reacquisition {
    pub index: usize,
    pub t: f64,
    /// Time since the previous sample [s].
    pub gap: f64,
    pub joints: Vec<usize>,
}

impl Tracker {
    /// Re-acquisitions since the last call: the samples where a gap in the time stamps or
    /// a dropout had left joints less certain than a fresh fit, and a fit replaced them.
    pub fn take_reacquisitions(&mut self) -> Vec<Reacquisition> {
        std::mem::take(&mut self.reacquisitions)
    }

    /// Standard deviation of each re-fitted angle: the fit's own where it knows a joint less
    /// than the set start spread (a joint only a noisy or absent channel determines).
    fn start_std(&self, posture: &Posture) -> Vec<f64> {
        posture.std.iter().map(|s| s.max(self.init_std.q)).collect()
    }

    /// Called with the state predicted to sample `z`: when some joint angle is less certain
    /// than a fresh start would be (after a gap in the time stamps, or a dropout of the
    /// sensors that see it), the posture is fitted to `z` alone and replaces the prediction of
    /// every such joint the fit knows better, angle, rate and acceleration, uncorrelated with
    /// the rest. Returns the joints replaced.
    pub(super) fn reacquire(&mut self, state: &mut Moment, z: &[f64]) -> Option<Vec<usize>> {
        let chain = self.graph.chain();
        let n = chain.n_joints();
        let floor = self.init_std.q.powi(2);
        // The common case costs n comparisons and allocates nothing.
        if (0..n).all(|j| state.cov[(3 * j, 3 * j)] <= floor) {
            self.state.fruitless = None;
            return None;
        }
        // While a joint stays lost and unfittable (heading without a magnetometer) this runs
        // at every sample: the comparison reuses the last key's storage.
        let mut key = self.state.fruitless.take().unwrap_or_default();
        let same = key.0.iter().copied().eq((0..n).filter(|&j| state.cov[(3 * j, 3 * j)] > floor))
            && key.1.iter().copied().eq(z.chunks_exact(CHANNEL_DIM).map(|c| c.iter().all(|v| v.is_finite())));
        if same {
            self.state.fruitless = Some(key);
            return None;
        }
        key.0.clear();
        key.0.extend((0..n).filter(|&j| state.cov[(3 * j, 3 * j)] > floor));
        key.1.clear();
        key.1.extend(z.chunks_exact(CHANNEL_DIM).map(|c| c.iter().all(|v| v.is_finite())));
        let mut rest = rest_directions(chain, &self.params.measurement_std, z, 1);
        if let (Some(heading), Some(fields)) = (&self.heading, &self.state.field_references) {
            rest.iter_mut().enumerate().for_each(|(s, r)| r.field_reference = heading.reference(fields, s));
        }
        let replaced: Vec<usize> = match static_posture(chain, &rest) {
            Ok(posture) => {
                let start = self.start_std(&posture);
                let better: Vec<usize> =
                    key.0.iter().copied().filter(|&j| start[j].powi(2) < state.cov[(3 * j, 3 * j)]).collect();
                for &j in &better {
                    let block = 3 * j..3 * j + 3;
                    for i in block.clone() {
                        state.cov.row_mut(i).fill(0.0);
                        state.cov.column_mut(i).fill(0.0);
                    }
                    let values = [(posture.q[j], start[j]), (0.0, self.init_std.dq), (0.0, self.init_std.ddq)];
                    for (i, (mean, std)) in block.zip(values) {
                        state.mean[i] = mean;
                        state.cov[(i, i)] = std * std;
                    }
                }
                better
            }
            // No direction to fit to: nothing to re-acquire from.
            Err(_) => Vec::new(),
        };
        if replaced.is_empty() {
            self.state.fruitless = Some(key);
            None
        } else {
            self.state.fruitless = None;
            Some(replaced)
        }
    }
}
