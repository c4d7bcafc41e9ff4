//! The user-facing tracker: a model, an estimator and an initialization policy, driven one
//! sample at a time or over a whole recording. Estimates leave in the CSV layout of the
//! project (all q, then all dq, then all ddq) rather than the filters' per-joint blocks.
//!
//! This file holds what a tracker is made of and the settings that may change after it is
//! made; the sample loop, its start, its re-acquisitions and its exported state each have a
//! file of their own, all methods of the one [`Tracker`], and so do the rounds that estimate
//! the jerk densities from a whole recording with a tracker per round.

mod jerk_em;
mod reacquisition;
pub mod replay;
mod settings;
mod start;
mod state;
mod stepping;

pub use crate::estimators::FilterState;
pub use jerk_em::{estimate_jerk_density, Stopped, MOST_LOG_STEP};
pub use reacquisition::Reacquisition;
pub use replay::Smoothing;
pub use settings::{MagnetometerMode, Missing, PerJoint, Settings, Start};
pub use start::{Init, InitStd, DEFAULT_BIAS_STD, DEFAULT_INIT_WINDOW, MAX_START_SAMPLES};
pub use state::TrackerState;

use crate::error::{Error, Result};
use crate::estimators::heading::MagnetometerHeading;
use crate::estimators::smoother::JerkEvidence;
use crate::estimators::{process, Algorithm, Filter, FilterParams};
use crate::gaussian::Moment;
use crate::imu::ImuGraph;
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use crate::model::Model;
use crate::turns::UnknownHeading;
use replay::{Context, Smoother};
use std::sync::Arc;

/// The longest latency the estimates are predicted over [s].
pub const MAX_LATENCY: f64 = 0.5;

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

#[derive(Debug, Clone)]
pub struct Tracker {
    model: Arc<Model>,
    graph: Arc<ImuGraph>,
    params: FilterParams,
    init: Init,
    init_std: InitStd,
    /// Everything that changes from one sample to the next, in the one value that
    /// [`Tracker::export_state`] copies and [`Tracker::import_state`] replaces.
    state: TrackerState,
    /// The filter's settings and the storage its steps reuse; its moments and clock are in
    /// `state`.
    filter: Filter<ImuGraph>,
    /// Magnetometers read as headings, when so set: how, and the storage a sample's reading
    /// reuses; their references are in `state`.
    heading: Option<MagnetometerHeading>,
    /// The heading no reading tells, which the reported spread adds ([`UnknownHeading`]):
    /// derived from the start and the magnetometers' references whenever either is set
    /// ([`Tracker::know_references`]), so not carried in `state`.
    unknown_heading: Option<UnknownHeading>,
    columns: Vec<String>,
    /// Treat non-finite readings as missing (left out of the update) instead of an error.
    skip_missing: bool,
    /// How long the readings lag the motion [s]; the estimates are reported this far ahead.
    latency: f64,
    /// The state predicted `latency` ahead, when reported.
    ahead: Moment,
    /// The state reported with the spread of the heading no reading tells.
    reported: Moment,
    /// Re-acquisitions since the last [`Tracker::take_reacquisitions`]: a report for the user
    /// to take, not in `state`, since no later sample depends on it; an imported state drops
    /// those not yet taken.
    reacquisitions: Vec<Reacquisition>,
    /// A sample's readings with the magnetometers read as headings, when so set.
    reading: Vec<f64>,
    /// Smoothed estimates, when so set: the backward pass and what it keeps of the forward.
    /// Not in `state`: a tracker whose smoothing holds moments not yet reported refuses to
    /// export, so what it keeps never needs to be carried over.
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
        let filter = Filter::new(graph.clone(), algorithm, params.clone())?;
        let mut tracker = Tracker {
            model,
            graph,
            params,
            init,
            init_std,
            state: TrackerState::default(),
            filter,
            heading: None,
            unknown_heading: None,
            columns,
            skip_missing: false,
            latency: 0.0,
            ahead,
            reported,
            reacquisitions: Vec::new(),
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
        if self.state.filter.is_some() {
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
        self.state.field_references = self.heading.as_ref().map(MagnetometerHeading::fresh);
        self.reading = vec![0.0; self.graph.chain().measurement_dim()];
        Ok(())
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Current estimate (per-joint blocks), once the first sample has been processed.
    pub fn state(&self) -> Option<&Moment> {
        self.state.filter.as_ref().map(|f| &f.moment)
    }

    pub fn time(&self) -> Option<f64> {
        self.state.filter.as_ref().and_then(|f| f.time)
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
        self.state.samples_seen
    }

    /// Per channel (sensors in model order, then gyr, acc, mag), the readings left out of the
    /// updates since the tracker was made.
    pub fn left_out(&self) -> &[LeftOut] {
        &self.left_out
    }

    /// The probability with which the innovation gate passes a consistent reading of a
    /// modality it tests, if there is a gate: what [`LeftOut::gated`] is to be held against.
    pub fn gate_probability(&self) -> Option<f64> {
        self.params.gating.map(|g| g.probability)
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

    pub(super) fn smoothing_context(&self) -> Context<'_> {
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
