//! Where a run starts: the start policy ([`Init`], [`InitStd`]), the rows of the first batch a
//! posture is fitted to, and the heading the reported spread adds while no reading tells it.

use super::Tracker;
use crate::error::Result;
use crate::estimators::heading::DISTURBANCE_PROBABILITY;
use crate::estimators::init::{fields_agree, rest_directions, static_posture, UNKNOWN_ANGLE_STD};
use crate::estimators::process;
use crate::gaussian::Moment;
use crate::measurement::MeasurementModel;
use crate::turns::UnknownHeading;
use nalgebra::{DMatrix, DVector};

/// Where the state starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Init {
    /// Joint angles fitted to the mean accelerometer and magnetometer directions over the first
    /// `window` seconds of the first batch (a single sample when streaming); dq, ddq zero.
    FromSamples { window: f64 },
    /// q = dq = ddq = 0, the seed's choice.
    Zero,
    /// A given state, per-joint blocks [q, dq, ddq].
    State(DVector<f64>),
}

/// Initial standard deviations of q [rad], dq [rad/s] and ddq [rad/s^2].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitStd {
    pub q: f64,
    pub dq: f64,
    pub ddq: f64,
    /// Of each gyroscope-bias component [rad/s], when biases are estimated.
    pub bias: f64,
}

/// Default initial standard deviation of a gyroscope bias [rad/s]: a few times the bias of a
/// typical MEMS gyroscope after power-up (about 0.02 rad/s).
pub const DEFAULT_BIAS_STD: f64 = 0.05;

impl Init {
    /// Defaults: a fitted posture is trusted to a few degrees, a zero or given one much less.
    pub fn default_std(&self) -> InitStd {
        match self {
            Init::FromSamples { .. } => InitStd { q: 0.1, dq: 1.0, ddq: 5.0, bias: DEFAULT_BIAS_STD },
            Init::Zero | Init::State(_) => InitStd { q: 0.5, dq: 1.0, ddq: 5.0, bias: DEFAULT_BIAS_STD },
        }
    }
}

/// The most samples a start is fitted to: its directions average the readings' noise
/// down by sqrt(1000) already, and a window of a fast recording (1 s at 1 kHz and more) need
/// not be held whole.
pub const MAX_START_SAMPLES: usize = 1000;

/// Default initialization window [s].
pub const DEFAULT_INIT_WINDOW: f64 = 0.1;

/// Factor on a magnetometer's standard deviation in the start fit when each sensor's own
/// field is yet to be measured. At 10, with arm5's noise, a magnetometer counts some 400
/// times less than an accelerometer, so fields 30 degrees apart tilt the fit by a tenth of a
/// degree and the magnetometers decide only what the accelerometers leave open. Far larger
/// factors leave that open part so flat that the fit stops short in it wherever it started.
const UNKNOWN_FIELD_WEIGHT: f64 = 10.0;

impl Tracker {
    pub(super) fn initial_state(&mut self, t: &[f64], z: &[f64]) -> Result<Moment> {
        let chain = self.graph.chain();
        let n = chain.n_joints();
        let dim = 3 * self.graph.n_blocks();
        let mut mean = DVector::zeros(dim);
        let rows = self.window_rows(t, z);
        match &self.init {
            Init::Zero => {}
            Init::State(x) => mean.rows_mut(0, 3 * n).copy_from(x),
            Init::FromSamples { .. } => {
                // The start keeps the set spread even where the fit knows a joint less: a wide
                // spread over the angles of a joint that no reading fixes (without
                // magnetometers, the arm's heading is spread over the shoulder's three) sends
                // the first sigma points far into other basins.
                let mut rest = rest_directions(chain, &self.params.measurement_std, z, rows);
                let mut posture = static_posture(chain, &rest)?;
                // Read as headings, magnetometers that disagree are in fields of their own,
                // which may differ by tens of degrees: they then only set what the
                // accelerometers leave open (the chain's heading) and cannot twist it. Read
                // as vectors they are not spared: the start would then disagree with the
                // update that follows, which pulls towards the model's field (measured worse
                // in benchmarks/robustness.py).
                if self.heading.is_some() && !fields_agree(&rest, posture.field_misfit, DISTURBANCE_PROBABILITY) {
                    rest.iter_mut().for_each(|r| r.field_std *= UNKNOWN_FIELD_WEIGHT);
                    posture = static_posture(chain, &rest)?;
                }
                for (j, v) in posture.q.iter().enumerate() {
                    mean[3 * j] = *v;
                }
            }
        }
        if let (Some(heading), Some(fields)) = (&mut self.heading, &mut self.state.field_references) {
            let q: Vec<f64> = (0..n).map(|j| mean[3 * j]).collect();
            heading.set_references(fields, chain, &q, z, rows);
        }
        self.know_references();
        let var = [self.init_std.q.powi(2), self.init_std.dq.powi(2), self.init_std.ddq.powi(2)];
        let bias_var = self.init_std.bias.powi(2);
        let mut cov =
            DMatrix::from_diagonal(&DVector::from_fn(dim, |i, _| if i < 3 * n { var[i % 3] } else { bias_var }));
        // Where the base is and how it moves, nobody knows better at the start than its
        // process's stationary spread.
        if let Some(base) = &self.params.base {
            let first = self.graph.n_blocks() - process::BASE_BLOCKS;
            for b in first..self.graph.n_blocks() {
                cov.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(&base.stationary_covariance());
            }
        }
        Ok(Moment::new(mean, cov))
    }

    /// The heading the reported spread adds, from the start and from the magnetometers'
    /// references as far as they are measured. A fitted start cannot know a heading no
    /// magnetometer sees; a given one is as sure of it as of any angle. A free base has no such
    /// heading: its acceleration, seen through a branch turned alone, tells.
    pub(super) fn know_references(&mut self) {
        if self.params.base.is_some() {
            return;
        }
        let start_std = if matches!(self.init, Init::State(_)) { self.init_std.q } else { UNKNOWN_ANGLE_STD };
        let references = match (&self.heading, &self.state.field_references) {
            (Some(heading), Some(fields)) => heading.sensor_variances(fields),
            _ => Vec::new(),
        };
        self.unknown_heading = UnknownHeading::of(self.graph.chain(), start_std, &references);
    }

    /// Rows at the start of `t`, `z` that the start is fitted to: those of the init window,
    /// at most MAX_START_SAMPLES (the first alone when the start is given), up to the first
    /// invalid one, past which the batch will stop anyway.
    fn window_rows(&self, t: &[f64], z: &[f64]) -> usize {
        let m = self.graph.chain().measurement_dim();
        let window = match self.init {
            Init::FromSamples { window } => window,
            Init::Zero | Init::State(_) => 0.0,
        };
        let count = t.iter().take_while(|&&ti| ti - t[0] <= window).count().clamp(1, MAX_START_SAMPLES);
        (0..count)
            .take_while(|&r| {
                t[r].is_finite() && (self.skip_missing || z[r * m..(r + 1) * m].iter().all(|v| v.is_finite()))
            })
            .count()
            .max(1)
    }
}
