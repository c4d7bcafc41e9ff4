//! The user-facing tracker: a model, an estimator and an initialization policy, driven one
//! sample at a time or over a whole recording. Estimates leave in the CSV layout of the
//! project (all q, then all dq, then all ddq) rather than the filters' per-joint blocks.

use crate::error::{Error, Result};
use crate::estimators::init::{rest_directions, static_posture, Posture};
use crate::estimators::{process, Algorithm, Filter, FilterParams};
use crate::gaussian::Moment;
use crate::imu::ImuGraph;
use crate::kinematics::Chain;
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use crate::model::Model;
use crate::unscented::UtParams;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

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

/// Default random walk of a gyroscope bias [rad/s/sqrt(s)], for front ends that estimate
/// the biases unless told not to: on simulated arm5 recordings with 0.02 rad/s biases it gave
/// the lowest joint error of the walks tried (1e-4 to 1e-3; docs/results.md), and it is of
/// the order of a MEMS gyroscope's bias instability.
pub const DEFAULT_GYR_BIAS_WALK: f64 = 1e-4;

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

/// Default initialization window [s].
pub const DEFAULT_INIT_WINDOW: f64 = 0.1;

impl FilterParams {
    /// The model's default noise and the default sigma-point scaling.
    pub fn from_model(model: &Model) -> Self {
        FilterParams {
            jerk_psd: model.jerk.clone(),
            measurement_std: model
                .sensor_noise
                .iter()
                .map(|noise| DVector::from_iterator(3 * noise.std.len(), noise.std.iter().flat_map(|(_, s)| [*s; 3])))
                .collect(),
            ut: UtParams::default(),
            linearization_error: true,
            gating: None,
            walk_psd: Vec::new(),
        }
    }
}

/// Where [`Tracker::run`] writes its estimates, row-major, one row per sample, CSV layout.
#[derive(Debug)]
pub struct Outputs<'a> {
    /// N x 3n means.
    pub mean: &'a mut [f64],
    /// N x 3n marginal standard deviations.
    pub std: &'a mut [f64],
    /// N x 3n x 3n full covariances, when wanted (consistency checks such as NEES need them).
    pub cov: Option<&'a mut [f64]>,
    /// N x channels flags, when wanted: whether a channel's reading was left out (missing, or
    /// rejected by the gate). Channels in model order: sensors, then gyr, acc, mag.
    pub rejected: Option<&'a mut [bool]>,
    /// N x 3b estimated gyroscope biases [rad/s] of the b sensors with a bias state, in sensor
    /// order, when biases are estimated and wanted.
    pub bias: Option<&'a mut [f64]>,
}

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

#[derive(Debug, Clone)]
pub struct Tracker {
    model: Arc<Model>,
    graph: Arc<ImuGraph>,
    algorithm: Algorithm,
    params: FilterParams,
    init: Init,
    init_std: InitStd,
    filter: Option<Filter<ImuGraph>>,
    samples_seen: usize,
    columns: Vec<String>,
    /// Treat non-finite readings as missing (left out of the update) instead of an error.
    skip_missing: bool,
    /// How long the readings lag the motion [s]; the estimates are reported this far ahead.
    latency: f64,
    /// The state predicted `latency` ahead, when reported.
    ahead: Moment,
    /// Re-acquisitions since the last [`Tracker::take_reacquisitions`].
    reacquisitions: Vec<Reacquisition>,
    /// The joints found lost and the channels present when a fit last could not help them
    /// (a joint no present channel determines); the fit is not repeated until either changes.
    fruitless: Option<(Vec<usize>, Vec<bool>)>,
}

impl Tracker {
    pub fn new(
        model: Arc<Model>,
        algorithm: Algorithm,
        params: FilterParams,
        init: Init,
        init_std: Option<InitStd>,
    ) -> Result<Self> {
        // Bias states exist exactly when a random-walk density is given for them.
        let graph = Arc::new(ImuGraph::new(model.chain.clone(), !params.walk_psd.is_empty()));
        params.validate(graph.as_ref())?;
        let chain = graph.chain();
        let init_std = init_std.unwrap_or_else(|| init.default_std());
        if ![init_std.q, init_std.dq, init_std.ddq, init_std.bias].iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(Error::Input(format!("initial standard deviations must be positive, got {init_std:?}")));
        }
        match &init {
            Init::FromSamples { window } if !(window.is_finite() && *window >= 0.0) => {
                return Err(Error::Input(format!("init window must be >= 0 s, got {window}")))
            }
            Init::State(x) if x.len() != 3 * chain.n_joints() => {
                return Err(Error::Input(format!(
                    "initial state: expected {} values, got {}",
                    3 * chain.n_joints(),
                    x.len()
                )))
            }
            _ => {}
        }
        let columns = model.measurement_columns();
        let ahead = Moment::zeros(3 * graph.n_blocks());
        Ok(Tracker {
            model,
            graph,
            algorithm,
            params,
            init,
            init_std,
            filter: None,
            samples_seen: 0,
            columns,
            skip_missing: false,
            latency: 0.0,
            ahead,
            reacquisitions: Vec::new(),
            fruitless: None,
        })
    }

    /// With `true`, a NaN or infinite reading leaves its channel out of that sample's update
    /// (reported as rejected) instead of stopping with an error.
    pub fn set_skip_missing(&mut self, skip: bool) {
        self.skip_missing = skip;
    }

    /// Sensor latency compensation: when the readings lag the motion by `latency` seconds
    /// (an IMU's internal filtering, a clock offset), each estimate is the filtered state
    /// predicted that far ahead by the process model, mean and covariance, so it refers to
    /// the sample's time stamp. The filter itself is unchanged. 0 turns it off.
    pub fn set_latency(&mut self, latency: f64) -> Result<()> {
        if !(latency.is_finite() && latency >= 0.0) {
            return Err(Error::Input(format!("latency must be >= 0 s, got {latency}")));
        }
        self.latency = latency;
        Ok(())
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Current estimate (per-joint blocks), once the first sample has been processed.
    pub fn state(&self) -> Option<&Moment> {
        self.filter.as_ref().map(|f| f.state())
    }

    pub fn time(&self) -> Option<f64> {
        self.filter.as_ref().and_then(|f| f.time())
    }

    /// Number of gyroscope-bias states (0 when biases are not estimated).
    pub fn n_biases(&self) -> usize {
        self.graph.n_biases()
    }

    pub fn samples_seen(&self) -> usize {
        self.samples_seen
    }

    /// Re-acquisitions since the last call: the samples where a gap in the time stamps or
    /// a dropout had left joints less certain than a fresh fit, and a fit replaced them.
    pub fn take_reacquisitions(&mut self) -> Vec<Reacquisition> {
        std::mem::take(&mut self.reacquisitions)
    }

    fn initial_state(&self, t: &[f64], z: &[f64]) -> Result<Moment> {
        let chain = self.graph.chain();
        let n = chain.n_joints();
        let m = chain.measurement_dim();
        let dim = 3 * self.graph.n_blocks();
        let mut mean = DVector::zeros(dim);
        match &self.init {
            Init::Zero => {}
            Init::State(x) => mean.rows_mut(0, 3 * n).copy_from(x),
            Init::FromSamples { window } => {
                let count = t.iter().take_while(|&&ti| ti - t[0] <= *window).count().max(1);
                // Validated rows only: past the first invalid one the batch will stop anyway.
                let count = (0..count)
                    .take_while(|&r| {
                        t[r].is_finite() && (self.skip_missing || z[r * m..(r + 1) * m].iter().all(|v| v.is_finite()))
                    })
                    .count()
                    .max(1);
                // The start keeps the set spread even where the fit knows a joint less: a wide
                // spread over the angles of a joint that no reading fixes (without
                // magnetometers, the arm's heading is spread over the shoulder's three) sends
                // the first sigma points far into other basins.
                let posture = static_posture(chain, &rest_directions(chain, &self.params.measurement_std, z, count))?;
                for (j, v) in posture.q.iter().enumerate() {
                    mean[3 * j] = *v;
                }
            }
        }
        let var = [self.init_std.q.powi(2), self.init_std.dq.powi(2), self.init_std.ddq.powi(2)];
        let bias_var = self.init_std.bias.powi(2);
        let cov = DMatrix::from_diagonal(&DVector::from_fn(dim, |i, _| if i < 3 * n { var[i % 3] } else { bias_var }));
        Ok(Moment::new(mean, cov))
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
    fn reacquire(&mut self, state: &mut Moment, z: &[f64]) -> Option<Vec<usize>> {
        let chain = self.graph.chain();
        let n = chain.n_joints();
        let floor = self.init_std.q.powi(2);
        // The common case costs n comparisons and allocates nothing.
        if (0..n).all(|j| state.cov[(3 * j, 3 * j)] <= floor) {
            self.fruitless = None;
            return None;
        }
        // While a joint stays lost and unfittable (heading without a magnetometer) this runs
        // at every sample: the comparison reuses the last key's storage.
        let mut key = self.fruitless.take().unwrap_or_default();
        let same = key.0.iter().copied().eq((0..n).filter(|&j| state.cov[(3 * j, 3 * j)] > floor))
            && key.1.iter().copied().eq(z.chunks_exact(CHANNEL_DIM).map(|c| c.iter().all(|v| v.is_finite())));
        if same {
            self.fruitless = Some(key);
            return None;
        }
        key.0.clear();
        key.0.extend((0..n).filter(|&j| state.cov[(3 * j, 3 * j)] > floor));
        key.1.clear();
        key.1.extend(z.chunks_exact(CHANNEL_DIM).map(|c| c.iter().all(|v| v.is_finite())));
        let rest = rest_directions(chain, &self.params.measurement_std, z, 1);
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
            self.fruitless = Some(key);
            None
        } else {
            self.fruitless = None;
            Some(replaced)
        }
    }

    fn check_finite(&self, index: usize, t: f64, z: &[f64]) -> Result<()> {
        if !t.is_finite() {
            return Err(Error::NotFinite { index, what: "t".into(), value: t });
        }
        if self.skip_missing {
            return Ok(());
        }
        if let Some(k) = z.iter().position(|v| !v.is_finite()) {
            return Err(Error::NotFinite { index, what: self.columns[k].clone(), value: z[k] });
        }
        Ok(())
    }
}

/// Puts the absolute sample index into errors raised by a filter step.
fn with_index(e: Error, index: usize) -> Error {
    match e {
        Error::NonIncreasingTime { previous, t, .. } => Error::NonIncreasingTime { index, previous, t },
        Error::NotPositiveDefinite { what, .. } => {
            Error::NotPositiveDefinite { what, context: format!(" at sample {index}") }
        }
        other => other,
    }
}

impl Tracker {
    /// Processes samples `t` (length N) with readings `z` (N x m, row-major), writing each
    /// sample's estimate into `out` when given. Stops at the first bad sample; the samples
    /// before it stay processed.
    pub fn run(&mut self, t: &[f64], z: &[f64], mut out: Option<Outputs<'_>>) -> Result<()> {
        let chain = self.graph.chain();
        let (m, n) = (chain.measurement_dim(), chain.n_joints());
        let n3 = 3 * n;
        let b3 = 3 * self.graph.n_biases();
        if z.len() != t.len() * m {
            return Err(Error::Input(format!(
                "readings: expected {} rows of {m} values ({} values), got {} values",
                t.len(),
                t.len() * m,
                z.len()
            )));
        }
        if let Some(out) = &out {
            let cov_ok = out.cov.as_ref().is_none_or(|c| c.len() == t.len() * n3 * n3);
            let rejected_ok = out.rejected.as_ref().is_none_or(|r| r.len() == t.len() * m / CHANNEL_DIM);
            let bias_ok = out.bias.as_ref().is_none_or(|b| b.len() == t.len() * b3);
            if out.mean.len() != t.len() * n3 || out.std.len() != t.len() * n3 || !cov_ok || !rejected_ok || !bias_ok {
                return Err(Error::Input("output buffers do not match the number of samples".into()));
            }
        }
        for (k, &tk) in t.iter().enumerate() {
            let index = self.samples_seen;
            let zk = &z[k * m..(k + 1) * m];
            self.check_finite(index, tk, zk)?;
            if self.filter.is_none() {
                let initial = self.initial_state(&t[k..], &z[k * m..])?;
                self.filter =
                    Some(Filter::new(self.graph.clone(), self.algorithm.clone(), self.params.clone(), initial)?);
            }
            let mut filter = self.filter.take().expect("initialized above");
            let previous = filter.time();
            let mut replaced = None;
            let outcome = filter.step_with(tk, zk, |state| replaced = self.reacquire(state, zk));
            self.filter = Some(filter);
            outcome.map_err(|e| with_index(e, index))?;
            if let (Some(joints), Some(previous)) = (replaced, previous) {
                self.reacquisitions.push(Reacquisition { index, t: tk, gap: tk - previous, joints });
            }
            let filter = self.filter.as_mut().expect("put back above");
            wrap_angles(self.graph.chain(), &mut filter.state_mut().mean);
            self.samples_seen += 1;
            if let Some(out) = &mut out {
                let filter = self.filter.as_ref().expect("initialized");
                let mut state = filter.state();
                if self.latency > 0.0 {
                    let (ahead, params) = (&mut self.ahead, filter.params());
                    ahead.mean.copy_from(&state.mean);
                    ahead.cov.copy_from(&state.cov);
                    process::predict_mean(&mut ahead.mean, self.latency, n);
                    process::predict_covariance(&mut ahead.cov, self.latency, &params.jerk_psd, &params.walk_psd);
                    wrap_angles(self.graph.chain(), &mut ahead.mean);
                    state = &self.ahead;
                }
                if let Some(rejected) = out.rejected.as_deref_mut() {
                    let c = m / CHANNEL_DIM;
                    rejected[k * c..(k + 1) * c].copy_from_slice(filter.rejected());
                }
                write_csv_layout(state, n, &mut out.mean[k * n3..(k + 1) * n3], &mut out.std[k * n3..(k + 1) * n3]);
                if let Some(cov) = out.cov.as_deref_mut() {
                    write_csv_covariance(state, n, &mut cov[k * n3 * n3..(k + 1) * n3 * n3]);
                }
                if let Some(bias) = out.bias.as_deref_mut() {
                    bias[k * b3..(k + 1) * b3].copy_from_slice(&state.mean.as_slice()[n3..n3 + b3]);
                }
            }
        }
        Ok(())
    }

    /// One sample; returns mean and standard deviation in CSV layout.
    pub fn step(&mut self, t: f64, z: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        let n3 = 3 * self.graph.chain().n_joints();
        let (mut mean, mut std) = (vec![0.0; n3], vec![0.0; n3]);
        self.run(&[t], z, Some(Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None }))?;
        Ok((mean, std))
    }
}

/// Replaces each joint angle of a per-joint-block state by its 2 pi-equivalent inside the
/// joint's range: readings are 2 pi-periodic in every angle, so no prediction changes.
fn wrap_angles(chain: &Chain, mean: &mut DVector<f64>) {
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
    for d in 0..3 {
        for j in 0..n {
            let i = 3 * j + d;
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
