//! The user-facing tracker: a model, an estimator and an initialization policy, driven one
//! sample at a time or over a whole recording. Estimates leave in the CSV layout of the
//! project (all q, then all dq, then all ddq) rather than the filters' per-joint blocks.

use crate::error::{Error, Result};
use crate::estimators::heading::{FieldCandidate, MagnetometerHeading, DISTURBANCE_PROBABILITY, HEADING_WARMUP};
use crate::estimators::init::{fields_agree, rest_directions, static_posture, Posture, UNKNOWN_ANGLE_STD};
use crate::estimators::smoother::{JerkEvidence, StepMoments};
use crate::estimators::{process, Algorithm, Filter, FilterParams};
use crate::gaussian::Moment;
use crate::imu::ImuGraph;
use crate::kinematics::Channel;
use crate::layout::{wrap_angles, write_blocks_layout, write_csv_covariance, write_csv_layout};
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use crate::model::Model;
use crate::smoothing::{Context, Ready, Replay, Smoother, Smoothing};
use crate::turns::UnknownHeading;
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

/// The longest latency the estimates are predicted over [s].
pub const MAX_LATENCY: f64 = 0.5;

/// The most samples a start is fitted to: its directions average the readings' noise
/// down by sqrt(1000) already, and a window of a fast recording (1 s at 1 kHz and more) need
/// not be held whole.
pub const MAX_START_SAMPLES: usize = 1000;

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
            base: model.base,
        }
    }

    /// Gyroscope-bias states: a random walk of `walk` rad/s/sqrt(s) for each of the model's
    /// sensors with a gyroscope; 0 leaves them out (the seed's model).
    pub fn set_gyr_bias_walk(&mut self, model: &Model, walk: f64) {
        let gyroscopes = model.chain.sensors.iter().filter(|s| s.channels.contains(&Channel::Gyr)).count();
        self.walk_psd = if walk > 0.0 { vec![walk * walk; gyroscopes] } else { Vec::new() };
    }
}

/// Factor on a magnetometer's standard deviation in the start fit when each sensor's own
/// field is yet to be measured. At 10, with arm5's noise, a magnetometer counts some 400
/// times less than an accelerometer, so fields 30 degrees apart tilt the fit by a tenth of a
/// degree and the magnetometers decide only what the accelerometers leave open. Far larger
/// factors leave that open part so flat that the fit stops short in it wherever it started.
const UNKNOWN_FIELD_WEIGHT: f64 = 10.0;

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
    /// N x 9 means and N x 9 marginal standard deviations of a free base's state, when it is
    /// free and they are wanted: in the joints' CSV layout, the positions x, y, z [m], then the
    /// velocities, then the accelerations, along the base axes ([`BASE_DIM`]).
    pub base: Option<(&'a mut [f64], &'a mut [f64])>,
}

/// Values per sample of a free base's state in [`Outputs::base`]: [p, dp, ddp] per axis.
pub const BASE_DIM: usize = 3 * process::BASE_BLOCKS;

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
    /// The heading no reading tells, which the reported spread adds ([`UnknownHeading`]), and
    /// the state so reported.
    unknown_heading: Option<UnknownHeading>,
    reported: Moment,
    /// Re-acquisitions since the last [`Tracker::take_reacquisitions`].
    reacquisitions: Vec<Reacquisition>,
    /// The joints found lost and the channels present when a fit last could not help them
    /// (a joint no present channel determines); the fit is not repeated until either changes.
    fruitless: Option<(Vec<usize>, Vec<bool>)>,
    /// Magnetometers read as headings, when so set; `reading` holds a sample's readings so read.
    heading: Option<MagnetometerHeading>,
    reading: Vec<f64>,
    /// Smoothed estimates, when so set: the backward pass and what it keeps of the forward.
    smoother: Option<Smoother<TrackerState>>,
    /// Per channel (model order), the readings left out of the updates since the tracker was
    /// made, by cause: what a user needs to trust an estimate, not a state to resume.
    left_out: Vec<LeftOut>,
}

/// How many readings of one channel were left out of the updates, by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LeftOut {
    /// Missing: NaN or empty in the recording (with `skip_missing`).
    pub missing: u64,
    /// Magnetometers read as headings: a strength or dip their reference field does not
    /// explain (a disturbance), or a field without a heading.
    pub disturbed: u64,
    /// Refused by the innovation gate.
    pub gated: u64,
}

/// How magnetometer readings enter the update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Magnetometer {
    /// As the field vector of the model (the seed's measurement model).
    Vector,
    /// As a heading only, in each sensor's own field measured at the start and followed with
    /// the given time constant [s] ([`crate::estimators::heading`]).
    Heading { field_time_constant: f64 },
}

impl Tracker {
    pub fn new(
        model: Arc<Model>,
        algorithm: Algorithm,
        params: FilterParams,
        init: Init,
        init_std: Option<InitStd>,
    ) -> Result<Self> {
        // Bias states exist exactly when a random-walk density is given for them, translation
        // states when the base's process is.
        let graph = Arc::new(ImuGraph::new(model.chain.clone(), !params.walk_psd.is_empty(), params.base.is_some()));
        params.validate(graph.as_ref())?;
        let chain = graph.chain();
        let channels = chain.measurement_dim() / CHANNEL_DIM;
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
        let reported = Moment::zeros(3 * graph.n_blocks());
        let mut tracker = Tracker {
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
            unknown_heading: None,
            reported,
            reacquisitions: Vec::new(),
            fruitless: None,
            heading: None,
            reading: Vec::new(),
            smoother: None,
            left_out: vec![LeftOut::default(); channels],
        };
        tracker.know_references();
        Ok(tracker)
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
        if !(latency.is_finite() && (0.0..=MAX_LATENCY).contains(&latency)) {
            return Err(Error::Input(format!(
                "latency must be within [0, {MAX_LATENCY}] s, got {latency}: sensors' filters and clock \
                 offsets lag by milliseconds to tens of them, and a constant-acceleration prediction \
                 further ahead says nothing of the motion"
            )));
        }
        self.latency = latency;
        Ok(())
    }

    /// How magnetometer readings enter the update; [`Magnetometer::Vector`] unless set. Set it
    /// before the first sample: a heading needs the references measured at the start.
    pub fn set_magnetometer(&mut self, mode: Magnetometer) -> Result<()> {
        if self.filter.is_some() {
            return Err(Error::Input("the magnetometer mode is set before the first sample".into()));
        }
        self.heading = match mode {
            Magnetometer::Vector => None,
            Magnetometer::Heading { field_time_constant } => {
                if !(field_time_constant > 0.0) {
                    return Err(Error::Input(format!(
                        "the field time constant must be > 0 s (infinite: references fixed), got {field_time_constant}"
                    )));
                }
                Some(MagnetometerHeading::new(self.graph.chain(), &self.params.measurement_std, field_time_constant))
            }
        };
        self.reading = vec![0.0; self.graph.chain().measurement_dim()];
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

    /// Dimension of the filters' state: the joints' blocks, then the biases' and the base's.
    pub fn state_dim(&self) -> usize {
        3 * self.graph.n_blocks()
    }

    /// Number of gyroscope-bias states (0 when biases are not estimated).
    pub fn n_biases(&self) -> usize {
        self.graph.n_biases()
    }

    /// Whether the base's translation is part of the state.
    pub fn free_base(&self) -> bool {
        self.params.base.is_some()
    }

    /// Values per sample of [`Outputs::base`]: [`BASE_DIM`] on a free base, else none.
    pub fn base_dim(&self) -> usize {
        if self.free_base() {
            BASE_DIM
        } else {
            0
        }
    }

    pub fn samples_seen(&self) -> usize {
        self.samples_seen
    }

    /// Per channel (sensors in model order, then gyr, acc, mag), the readings left out of the
    /// updates since the tracker was made.
    pub fn left_out(&self) -> &[LeftOut] {
        &self.left_out
    }

    /// Re-acquisitions since the last call: the samples where a gap in the time stamps or
    /// a dropout had left joints less certain than a fresh fit, and a fit replaced them.
    pub fn take_reacquisitions(&mut self) -> Vec<Reacquisition> {
        std::mem::take(&mut self.reacquisitions)
    }

    fn initial_state(&mut self, t: &[f64], z: &[f64]) -> Result<Moment> {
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
        if let Some(heading) = &mut self.heading {
            let q: Vec<f64> = (0..n).map(|j| mean[3 * j]).collect();
            heading.set_references(chain, &q, z, rows);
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
    fn know_references(&mut self) {
        if self.params.base.is_some() {
            return;
        }
        let start_std = if matches!(self.init, Init::State(_)) { self.init_std.q } else { UNKNOWN_ANGLE_STD };
        let references = self.heading.as_ref().map(MagnetometerHeading::sensor_variances).unwrap_or_default();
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
        let mut rest = rest_directions(chain, &self.params.measurement_std, z, 1);
        if let Some(heading) = &self.heading {
            rest.iter_mut().enumerate().for_each(|(s, r)| r.field_reference = heading.reference(s));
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

/// Refuses readings `z` that are not one row of `m` values per time in `t`.
fn check_rows(t: &[f64], z: &[f64], m: usize) -> Result<()> {
    if z.len() != t.len() * m {
        return Err(Error::Input(format!(
            "readings: expected {} rows of {m} values ({} values), got {} values",
            t.len(),
            t.len() * m,
            z.len()
        )));
    }
    Ok(())
}

/// Puts the absolute sample index into errors raised by a filter step.
fn with_index(e: Error, index: usize) -> Error {
    match e {
        Error::NonIncreasingTime { previous, t, .. } => Error::NonIncreasingTime { index, previous, t },
        Error::TimeGap { previous, t, .. } => Error::TimeGap { index, previous, t },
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
        let base_dim = self.base_dim();
        let base_blocks = n + self.graph.n_biases()..n + self.graph.n_biases() + base_dim / 3;
        check_rows(t, z, m)?;
        if let Some(out) = &out {
            let cov_ok = out.cov.as_ref().is_none_or(|c| c.len() == t.len() * n3 * n3);
            let rejected_ok = out.rejected.as_ref().is_none_or(|r| r.len() == t.len() * m / CHANNEL_DIM);
            let bias_ok = out.bias.as_ref().is_none_or(|b| b.len() == t.len() * b3);
            let base_ok = out
                .base
                .as_ref()
                .is_none_or(|(mean, std)| mean.len() == t.len() * base_dim && std.len() == t.len() * base_dim);
            if out.mean.len() != t.len() * n3
                || out.std.len() != t.len() * n3
                || !cov_ok
                || !rejected_ok
                || !bias_ok
                || !base_ok
            {
                return Err(Error::Input("output buffers do not match the number of samples".into()));
            }
        }
        if self.smoother.is_some() {
            return Err(Error::Input(
                "this tracker smooths: its estimates come from run_smoothed and finish, not run".into(),
            ));
        }
        for k in 0..t.len() {
            self.process(t, z, k, None)?;
            if let Some(out) = &mut out {
                let filter = self.filter.as_ref().expect("initialized");
                let mut state = filter.state();
                if self.latency > 0.0 {
                    let (ahead, blocks) = (&mut self.ahead, filter.params().blocks());
                    ahead.mean.copy_from(&state.mean);
                    ahead.cov.copy_from(&state.cov);
                    blocks.predict_mean(&mut ahead.mean, self.latency);
                    blocks.predict_covariance(&mut ahead.cov, self.latency);
                    wrap_angles(self.graph.chain(), &mut ahead.mean);
                    state = &self.ahead;
                }
                if let Some(unknown) = &self.unknown_heading {
                    self.reported.mean.copy_from(&state.mean);
                    self.reported.cov.copy_from(&state.cov);
                    unknown.widen(self.graph.chain(), &mut self.reported);
                    state = &self.reported;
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
                if let Some((mean, std)) = &mut out.base {
                    let rows = k * base_dim..(k + 1) * base_dim;
                    write_blocks_layout(state, base_blocks.clone(), &mut mean[rows.clone()], &mut std[rows]);
                }
            }
        }
        Ok(())
    }

    /// Processes sample `k` of `t`, `z` (the rest of the batch, from which a start is fitted),
    /// keeping in `record`, when given, what a backward pass needs of it.
    pub(crate) fn process(&mut self, t: &[f64], z: &[f64], k: usize, record: Option<&mut StepMoments>) -> Result<()> {
        let m = self.graph.chain().measurement_dim();
        let index = self.samples_seen;
        let zk = &z[k * m..(k + 1) * m];
        self.check_finite(index, t[k], zk)?;
        if self.filter.is_none() {
            let initial = self.initial_state(&t[k..], &z[k * m..])?;
            self.filter = Some(Filter::new(self.graph.clone(), self.algorithm.clone(), self.params.clone(), initial)?);
        }
        let mut filter = self.filter.take().expect("initialized above");
        let outcome = self.step_filter(&mut filter, index, t[k], zk, record);
        self.filter = Some(filter);
        outcome.map_err(|e| with_index(e, index))?;
        let filter = self.filter.as_mut().expect("put back above");
        wrap_angles(self.graph.chain(), &mut filter.state_mut().mean);
        self.samples_seen += 1;
        Ok(())
    }

    /// Advances `filter` to the sample, re-acquires what the prediction lost, reads the
    /// magnetometers as headings if so set, and corrects; `record` receives the prediction
    /// the correction started from and its result, before the angles are wrapped.
    fn step_filter(
        &mut self,
        filter: &mut Filter<ImuGraph>,
        index: usize,
        t: f64,
        z_raw: &[f64],
        mut record: Option<&mut StepMoments>,
    ) -> Result<()> {
        let z = z_raw;
        let previous = filter.time();
        filter.advance(t)?;
        let replaced = self.reacquire(filter.state_mut(), z);
        if let Some(record) = record.as_deref_mut() {
            let state = filter.state();
            record.predicted_mean.copy_from(&state.mean);
            record.fresh.clear();
            for i in replaced.iter().flatten().flat_map(|&j| 3 * j..3 * j + 3) {
                record.fresh.push((i, state.cov[(i, i)]));
            }
        }
        let z = match &mut self.heading {
            Some(heading) => {
                let warmup = self.params.gating.map_or(HEADING_WARMUP, |g| g.warmup);
                let warming_up = filter.start_time().is_none_or(|start| t - start < warmup);
                heading.readings(self.graph.chain(), &filter.state().mean, z, &mut self.reading, warming_up);
                &self.reading
            }
            None => z,
        };
        filter.correct_with_headings(z, self.heading.as_ref().map_or(&[], |h| h.axes()))?;
        let used = if self.heading.is_some() { &self.reading[..] } else { z_raw };
        for (c, _) in filter.rejected().iter().enumerate().filter(|(_, &out)| out) {
            let rows = CHANNEL_DIM * c..CHANNEL_DIM * (c + 1);
            let finite = |z: &[f64]| z[rows.clone()].iter().all(|v| v.is_finite());
            let count = &mut self.left_out[c];
            if !finite(z_raw) {
                count.missing += 1;
            } else if !finite(used) {
                count.disturbed += 1;
            } else {
                count.gated += 1;
            }
        }
        if let Some(record) = record {
            record.t = t;
            record.filtered.clone_from(filter.state());
        }
        if let (Some(heading), Some(previous)) = (&mut self.heading, previous) {
            if heading.follow(self.graph.chain(), &filter.state().mean, z_raw, &self.reading, t - previous) {
                self.know_references();
            }
        }
        if let Some(joints) = replaced {
            let gap = previous.map_or(0.0, |p| t - p);
            self.reacquisitions.push(Reacquisition { index, t, gap, joints });
        }
        Ok(())
    }

    /// One sample; returns mean and standard deviation in CSV layout.
    pub fn step(&mut self, t: f64, z: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        let n3 = 3 * self.graph.chain().n_joints();
        let (mut mean, mut std) = (vec![0.0; n3], vec![0.0; n3]);
        let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
        self.run(&[t], z, Some(out))?;
        Ok((mean, std))
    }
}

impl Tracker {
    /// Whether each estimate uses the readings after its sample, and how; [`Smoothing::Off`]
    /// unless set. A change waits for what the current smoothing holds: call
    /// [`Tracker::finish`] first.
    pub fn set_smoothing(&mut self, smoothing: Smoothing) -> Result<()> {
        if self.smoother.as_ref().is_some_and(Smoother::<TrackerState>::pending) {
            return Err(Error::Input(
                "the smoothing holds estimates not yet reported; finish it before changing it".into(),
            ));
        }
        let channels = self.graph.chain().measurement_dim() / CHANNEL_DIM;
        self.smoother = match smoothing {
            Smoothing::Off => None,
            mode => Some(Smoother::new(mode, 3 * self.graph.n_blocks(), channels)?),
        };
        Ok(())
    }

    pub fn smoothing(&self) -> Smoothing {
        self.smoother.as_ref().map_or(Smoothing::Off, Smoother::<TrackerState>::mode)
    }

    /// As [`Tracker::run`] for a smoothing tracker: processes samples `t` with readings `z`
    /// and appends to `ready` the estimates that are now final, in sample order from the
    /// first not yet reported. With a lag, those of the samples at least the lag before the
    /// last processed one; for a whole recording, none until [`Tracker::finish`]. At a bad
    /// sample it stops with the error, the samples before it processed and what they made
    /// ready in `ready`.
    pub fn run_smoothed(&mut self, t: &[f64], z: &[f64], ready: &mut Ready) -> Result<()> {
        let m = self.graph.chain().measurement_dim();
        check_rows(t, z, m)?;
        let Some(mut smoother) = self.smoother.take() else {
            return Err(Error::Input("this tracker does not smooth; set a smoothing first".into()));
        };
        let dim = 3 * self.graph.n_blocks();
        let outcome = (0..t.len()).try_for_each(|k| {
            let mut record = StepMoments::zeros(dim);
            self.process(t, z, k, Some(&mut record))?;
            let rejected = self.filter.as_ref().expect("processed").rejected();
            smoother.push(self, &self.smoothing_context(), record, &z[k * m..(k + 1) * m], rejected, ready)
        });
        self.smoother = Some(smoother);
        outcome
    }

    /// Appends to `ready` the estimates of every sample processed and not yet reported: with
    /// a lag, from the readings up to the last sample; for a whole recording, the backward
    /// pass over it. The smoothing then starts afresh at the next sample, from the filter's
    /// state.
    pub fn finish(&mut self, ready: &mut Ready) -> Result<()> {
        let Some(mut smoother) = self.smoother.take() else {
            return Err(Error::Input("this tracker does not smooth; set a smoothing first".into()));
        };
        let outcome = smoother.finish(self, &self.smoothing_context(), ready);
        self.smoother = Some(smoother);
        outcome
    }

    /// Per joint, the white-jerk density the tracker's process model drives it with
    /// [rad^2/s^5].
    pub fn jerk_density(&self) -> &[f64] {
        &self.params.jerk_psd
    }

    /// Per joint, the white-jerk density that the last whole recording's smoothed trajectory
    /// makes most likely (one M-step of expectation maximization, given the densities it was
    /// tracked with) [rad^2/s^5]; `None` before a whole recording is smoothed, and for a
    /// joint that no step carried.
    pub fn jerk_density_estimate(&self) -> Option<Vec<Option<f64>>> {
        self.smoother.as_ref()?.evidence().map(JerkEvidence::density)
    }

    fn smoothing_context(&self) -> Context<'_> {
        Context {
            blocks: self.params.blocks(),
            chain: self.graph.chain(),
            latency: self.latency,
            biases: self.graph.n_biases(),
            base_dim: self.base_dim(),
            channels: self.graph.chain().measurement_dim() / CHANNEL_DIM,
            unknown_heading: self.unknown_heading.as_ref(),
        }
    }
}

/// What a [`Tracker`] carries from one sample to the next, beyond what it is made with (the
/// model, the algorithm, the settings): a run split in two, with this exported after the
/// first part and imported into a tracker made alike, equals one run bit for bit. Live use
/// needs it to survive a restart.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerState {
    pub samples_seen: usize,
    /// None before the first sample: the next run fits its start as a fresh tracker does.
    pub filter: Option<FilterState>,
    /// The joints and channels of the last fruitless re-acquisition, which decide whether the
    /// next sample fits the posture again.
    pub fruitless: Option<(Vec<usize>, Vec<bool>)>,
    /// With magnetometers read as headings, each magnetometer's reference field (base frame);
    /// None otherwise.
    pub field_references: Option<Vec<Option<[f64; 3]>>>,
    /// The variance of each reference's heading [rad^2]; None in a state saved before they
    /// were kept, which then counts each reference as measured by one reading.
    pub field_reference_variances: Option<Vec<Option<f64>>>,
    /// The field each magnetometer's refused readings agree on; None in a state saved before
    /// they were kept, which then starts them afresh.
    pub field_candidates: Option<Vec<Option<FieldCandidate>>>,
}

impl Replay for Tracker {
    type State = TrackerState;

    fn export_state(&self) -> Result<TrackerState> {
        Tracker::export_state(self)
    }

    fn import_state(&mut self, state: &TrackerState) -> Result<()> {
        Tracker::import_state(self, state)
    }

    fn covariance(state: TrackerState) -> DMatrix<f64> {
        state.filter.expect("a checkpoint is taken after a sample").cov
    }

    fn process(&mut self, t: &[f64], z: &[f64], k: usize, record: Option<&mut StepMoments>) -> Result<()> {
        Tracker::process(self, t, z, k, record)
    }
}

/// The filter's part of a [`TrackerState`].
#[derive(Debug, Clone, PartialEq)]
pub struct FilterState {
    /// Mean and covariance in per-joint blocks [q, dq, ddq], then the bias blocks.
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    /// Time of the last sample processed.
    pub time: f64,
    /// Time of the first, which the gate's warm-up counts from.
    pub start_time: f64,
}

impl Tracker {
    /// The state to carry over to [`Tracker::import_state`].
    pub fn export_state(&self) -> Result<TrackerState> {
        if self.smoother.as_ref().is_some_and(Smoother::<TrackerState>::pending) {
            return Err(Error::Input(
                "a smoothing tracker holds estimates not yet reported; finish it before exporting its state".into(),
            ));
        }
        let filter = self.filter.as_ref().and_then(|f| {
            // A filter whose first sample failed has no clock yet and is started afresh.
            let (time, start_time) = (f.time()?, f.start_time()?);
            Some(FilterState { mean: f.state().mean.clone(), cov: f.state().cov.clone(), time, start_time })
        });
        Ok(TrackerState {
            samples_seen: self.samples_seen,
            filter,
            fruitless: self.fruitless.clone(),
            field_references: self.heading.as_ref().map(|h| h.references()),
            field_reference_variances: self.heading.as_ref().map(|h| h.reference_variances()),
            field_candidates: self.heading.as_ref().map(|h| h.candidates()),
        })
    }

    /// Continues from `state`, exported by a tracker made with the same model, algorithm
    /// and settings. Re-acquisitions not yet taken are dropped.
    pub fn import_state(&mut self, state: &TrackerState) -> Result<()> {
        match (&mut self.heading, &state.field_references) {
            (Some(heading), Some(references)) => {
                let variances = state.field_reference_variances.as_deref();
                heading
                    .restore_references(references, variances)
                    .map_err(|e| Error::Input(format!("tracker state: {e}")))?;
                let none = vec![None; references.len()];
                heading
                    .restore_candidates(state.field_candidates.as_deref().unwrap_or(&none))
                    .map_err(|e| Error::Input(format!("tracker state: {e}")))?;
                self.know_references();
            }
            (None, None) => {}
            (Some(_), None) => {
                return Err(Error::Input(
                    "tracker state: it has no field references, and this tracker reads magnetometers as headings".into(),
                ))
            }
            (None, Some(_)) => {
                return Err(Error::Input(
                    "tracker state: it has field references of magnetometers read as headings, and this tracker reads them as vectors".into(),
                ))
            }
        }
        let filter = state.filter.as_ref().map(|s| self.resumed_filter(s)).transpose()?;
        let n = self.graph.chain().n_joints();
        let channels = self.graph.chain().measurement_dim() / CHANNEL_DIM;
        if let Some((joints, present)) = &state.fruitless {
            if joints.iter().any(|&j| j >= n) || present.len() != channels {
                return Err(Error::Input(format!(
                    "tracker state: re-acquisition record for {} channels and joints {joints:?}, the model has {channels} channels and {n} joints",
                    present.len()
                )));
            }
        }
        self.filter = filter;
        self.samples_seen = state.samples_seen;
        self.fruitless = state.fruitless.clone();
        self.reacquisitions.clear();
        Ok(())
    }

    /// A filter in `state`.
    fn resumed_filter(&self, state: &FilterState) -> Result<Filter<ImuGraph>> {
        let dim = 3 * self.graph.n_blocks();
        if state.mean.len() != dim || state.cov.shape() != (dim, dim) {
            return Err(Error::Input(format!(
                "tracker state: dimension {} for a tracker of dimension {dim} (another model, or bias states on in one and off in the other)",
                state.mean.len()
            )));
        }
        Filter::resume(
            self.graph.clone(),
            self.algorithm.clone(),
            self.params.clone(),
            Moment::new(state.mean.clone(), state.cov.clone()),
            state.start_time,
            state.time,
        )
        .map_err(|e| Error::Input(format!("tracker state: {e}")))
    }
}
