//! Estimators of the joint states from sensor readings, all behind one streaming filter:
//! a temporal update (seed eq. 13, 24-25) followed by an evidence update that is either the
//! full-state UKF or Gaussian message passing along a schedule of sensors (seed eq. 14-23).

pub mod chi_square;
pub mod gating;
pub mod heading;
pub mod init;
pub mod message_passing;
pub mod params;
pub mod process;
pub mod smoother;
pub mod ukf;

pub use gating::{DEFAULT_GATE_WARMUP, DEFAULT_MAGNETOMETER_GATE};
pub use params::{FilterParams, DEFAULT_GYR_BIAS_WALK};

use crate::error::{Error, Result};
use crate::gaussian::Moment;
use crate::measurement::MeasurementModel;
use std::sync::Arc;

/// How a sensor that appears again in a schedule contributes its evidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reapply {
    /// A second message is added on top of the first, as the seed's S2S1S2 does: the same
    /// reading is counted twice, so the posterior is overconfident.
    Add,
    /// The sensor's earlier message is replaced by one linearized at the refined estimate
    /// (iterated posterior linearization): each reading is counted once.
    Replace,
}

/// Order in which sensors send their evidence to the joints within one time step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    pub sensors: Vec<usize>,
    pub reapply: Reapply,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Algorithm {
    /// Full-state UKF with all sensors' readings stacked (the seed's baseline).
    Ukf,
    /// Gaussian message passing in information form with unscented transforms.
    MessagePassing(Schedule),
}

/// The algorithm names accepted by [`Algorithm::named`].
pub const ALGORITHMS: [&str; 5] = ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace", "schedule"];

impl Algorithm {
    /// Sensors ordered from the one with the most joints above it to the one with the fewest,
    /// i.e. leaf to root: S2 then S1 on the arm.
    pub fn leaf_to_root(model: &impl MeasurementModel) -> Vec<usize> {
        let mut order: Vec<usize> = (0..model.n_sensors()).collect();
        order.sort_by_key(|&s| std::cmp::Reverse(model.depends_on(s).len()));
        order
    }

    /// `ukf`; `s2s1` (leaf to root); `s2s1s2` (leaf to root and back to the leaf, adding);
    /// `s2s1s2-replace` (the same, replacing); `schedule` with explicit sensor names.
    pub fn named(
        name: &str,
        model: &impl MeasurementModel,
        schedule: Option<&[String]>,
        reapply: Option<Reapply>,
    ) -> Result<Algorithm> {
        let sweep = || {
            let down = Algorithm::leaf_to_root(model);
            let mut all = down.clone();
            all.extend(down.iter().rev().skip(1));
            all
        };
        if name != "schedule" && schedule.is_some() {
            return Err(Error::Input(format!(
                "a schedule is given but the algorithm is '{name}'; use algorithm 'schedule' with it"
            )));
        }
        let algorithm = match name {
            "ukf" => {
                if reapply.is_some() {
                    return Err(Error::Input("reapply applies to message passing, not to 'ukf'".into()));
                }
                Algorithm::Ukf
            }
            "s2s1" => Algorithm::MessagePassing(Schedule {
                sensors: Algorithm::leaf_to_root(model),
                reapply: reapply.unwrap_or(Reapply::Add),
            }),
            "s2s1s2" => {
                Algorithm::MessagePassing(Schedule { sensors: sweep(), reapply: reapply.unwrap_or(Reapply::Add) })
            }
            "s2s1s2-replace" => Algorithm::MessagePassing(Schedule { sensors: sweep(), reapply: Reapply::Replace }),
            "schedule" => {
                let names = schedule.ok_or_else(|| {
                    Error::Input("algorithm 'schedule' needs a schedule: a list of sensor names".into())
                })?;
                let mut sensors = Vec::with_capacity(names.len());
                for name in names {
                    sensors.push(model.sensor_index(name).ok_or_else(|| {
                        Error::Input(format!(
                            "schedule names sensor '{name}', which the model does not have (sensors: {})",
                            (0..model.n_sensors()).map(|s| model.sensor_name(s)).collect::<Vec<_>>().join(", ")
                        ))
                    })?);
                }
                if sensors.is_empty() {
                    return Err(Error::Input("the schedule is empty".into()));
                }
                Algorithm::MessagePassing(Schedule { sensors, reapply: reapply.unwrap_or(Reapply::Add) })
            }
            other => {
                return Err(Error::Input(format!(
                    "unknown algorithm '{other}'; choose one of {}",
                    ALGORITHMS.join(", ")
                )))
            }
        };
        Ok(algorithm)
    }
}

/// What a [`Filter`] changes from one sample to the next: the moments and the clock. The
/// filter reads and writes it without keeping it, so its owner can copy it to split a run
/// and resume it from the copy.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterState {
    /// Mean and covariance in per-joint blocks [q, dq, ddq], then the bias and base blocks.
    pub moment: Moment,
    /// Time of the last sample processed; none until the first has been.
    pub time: Option<f64>,
    /// Time of the first sample corrected with, which the gate's warm-up counts from.
    pub start_time: Option<f64>,
}

/// A streaming filter: a state in, one sample in, the state out. The [`FilterState`] is
/// complete, so a run split in two and resumed equals one run; the filter itself holds what
/// it is made with and the storage a step reuses.
#[derive(Debug, Clone)]
pub struct Filter<M: MeasurementModel> {
    model: Arc<M>,
    algorithm: Algorithm,
    params: FilterParams,
    workspace: Workspace<M::Scratch>,
    /// The moments before the current sample, restored if the sample fails.
    saved: Moment,
    /// Time of the sample advanced to and not yet corrected.
    pending: Option<f64>,
    /// Per channel (3 rows of the stacked reading), whether the last sample's reading was left out.
    rejected: Vec<bool>,
}

/// Storage the update of each algorithm needs, allocated once so a step never allocates.
#[derive(Debug, Clone)]
enum Workspace<S> {
    Ukf(Box<ukf::UkfWorkspace<S>>),
    MessagePassing(Box<message_passing::MessageWorkspace<S>>),
}

impl<M: MeasurementModel> Filter<M> {
    pub fn new(model: Arc<M>, algorithm: Algorithm, params: FilterParams) -> Result<Self> {
        params.validate(model.as_ref())?;
        let workspace = match &algorithm {
            Algorithm::Ukf => Workspace::Ukf(Box::new(ukf::UkfWorkspace::new(model.as_ref(), &params)?)),
            Algorithm::MessagePassing(schedule) => Workspace::MessagePassing(Box::new(
                message_passing::MessageWorkspace::new(model.as_ref(), &params, schedule.clone())?,
            )),
        };
        let saved = Moment::zeros(3 * model.n_blocks());
        let rejected = vec![false; model.measurement_dim() / crate::measurement::CHANNEL_DIM];
        Ok(Filter { model, algorithm, params, workspace, saved, pending: None, rejected })
    }

    /// The state of a run whose first sample's time `initial` (per-joint blocks) refers to.
    pub fn start(&self, initial: Moment) -> Result<FilterState> {
        self.check_moment(&initial, "initial state", "initial covariance")?;
        Ok(FilterState { moment: initial, time: None, start_time: None })
    }

    /// Refuses a state that a filter made alike cannot have reached: of another dimension,
    /// not finite, not positive definite, or with a clock out of order.
    pub fn check(&self, state: &FilterState) -> Result<()> {
        let clock = [state.start_time, state.time];
        if clock.iter().flatten().any(|t| !t.is_finite())
            || state.start_time.zip(state.time).is_some_and(|(start, time)| start > time)
            || (state.time.is_some() && state.start_time.is_none())
        {
            return Err(Error::Input(format!(
                "a resumed filter's start time {:?} and last time {:?} must be finite and in order",
                state.start_time, state.time
            )));
        }
        self.check_moment(&state.moment, "state", "covariance of the state")
    }

    fn check_moment(&self, moment: &Moment, what: &str, covariance: &'static str) -> Result<()> {
        let n = 3 * self.model.n_blocks();
        if moment.dim() != n || moment.cov.nrows() != n || moment.cov.ncols() != n {
            return Err(Error::Input(format!("{what}: expected dimension {n}, got {}", moment.dim())));
        }
        if moment.mean.iter().chain(moment.cov.iter()).any(|v| !v.is_finite()) {
            return Err(Error::Input(format!("{what} has non-finite values")));
        }
        crate::gaussian::cholesky_factor(&moment.cov, covariance)?;
        Ok(())
    }

    pub fn model(&self) -> &M {
        &self.model
    }

    pub fn algorithm(&self) -> &Algorithm {
        &self.algorithm
    }

    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// Per channel (model order: sensors, then gyr, acc, mag), whether the last sample's
    /// reading was left out of the update, being missing or failing the gate.
    pub fn rejected(&self) -> &[bool] {
        &self.rejected
    }

    /// Temporal update of `state` over `dt` (seed eq. 13).
    pub fn predict(&self, state: &mut FilterState, dt: f64) {
        let blocks = self.params.blocks();
        blocks.predict_mean(&mut state.moment.mean, dt);
        blocks.predict_covariance(&mut state.moment.cov, dt);
    }

    /// Processes one sample: temporal update of `state` from the previous sample's time (none
    /// for the first sample, whose time the initial state refers to), then the evidence
    /// update. `z` is the stacked measurement in model order. On error `state` is left
    /// unchanged.
    pub fn step(&mut self, state: &mut FilterState, t: f64, z: &[f64]) -> Result<()> {
        self.advance(state, t)?;
        self.correct(state, z)
    }

    /// The first half of [`Filter::step`]: the temporal update to the sample at `t`. A caller
    /// that knows more than the prediction (a fresh fit after a gap) or reads the readings
    /// in its light (magnetometer headings) does so between this and [`Filter::correct`].
    pub fn advance(&mut self, state: &mut FilterState, t: f64) -> Result<()> {
        if let Some(previous) = state.time {
            let dt = t - previous;
            if !(dt > 0.0) {
                return Err(Error::NonIncreasingTime { index: 0, previous, t });
            }
        }
        self.saved.mean.copy_from(&state.moment.mean);
        self.saved.cov.copy_from(&state.moment.cov);
        if let Some(previous) = state.time {
            self.predict(state, t - previous);
            let cov = &state.moment.cov;
            if !(0..cov.nrows()).all(|i| cov[(i, i)].is_finite()) {
                self.restore(state);
                return Err(Error::TimeGap { index: 0, previous, t });
            }
        }
        self.pending = Some(t);
        Ok(())
    }

    /// The second half of [`Filter::step`]: the evidence update with the sample's readings.
    /// On error `state` is as before [`Filter::advance`].
    pub fn correct(&mut self, state: &mut FilterState, z: &[f64]) -> Result<()> {
        self.correct_with_headings(state, z, &[])
    }

    /// [`Filter::correct`] with the channels `headings` holds (none, or one entry per channel,
    /// model order) read as headings ([`heading`]): their readings are the angles of
    /// [`heading::MagnetometerHeading::readings`].
    pub fn correct_with_headings(
        &mut self,
        state: &mut FilterState,
        z: &[f64],
        headings: &[Option<heading::HeadingAxes>],
    ) -> Result<()> {
        let Some(t) = self.pending.take() else {
            return Err(Error::Input("a filter's correction needs its advance to the sample first".into()));
        };
        if z.len() != self.model.measurement_dim() {
            self.restore(state);
            return Err(Error::Input(format!(
                "measurement: expected {} values, got {}",
                self.model.measurement_dim(),
                z.len()
            )));
        }
        if !(headings.is_empty() || headings.len() == self.rejected.len()) {
            self.restore(state);
            return Err(Error::Input(format!(
                "headings: expected none or {} (one per channel), got {}",
                self.rejected.len(),
                headings.len()
            )));
        }
        let start = *state.start_time.get_or_insert(t);
        let warming_up = self.params.gating.is_some_and(|g| t - start < g.warmup);
        let (model, params, moment, rejected) =
            (self.model.as_ref(), &self.params, &mut state.moment, &mut self.rejected);
        let outcome = match &mut self.workspace {
            Workspace::Ukf(ws) => ukf::update(model, params, ws, moment, z, warming_up, rejected, headings),
            Workspace::MessagePassing(ws) => {
                message_passing::update(model, params, ws, moment, z, warming_up, rejected, headings)
            }
        };
        // Readings near the largest floats overflow the update into infinities and NaN, which
        // must not leave as an estimate.
        let n = moment.dim();
        let outcome = outcome.and_then(|()| {
            let finite = moment.mean.iter().all(|v| v.is_finite()) && (0..n).all(|i| moment.cov[(i, i)].is_finite());
            if finite {
                Ok(())
            } else {
                Err(Error::Input(
                    "the update gave a non-finite estimate; a reading is beyond any physical value".into(),
                ))
            }
        });
        match outcome {
            Ok(()) => {
                state.time = Some(t);
                Ok(())
            }
            Err(e) => {
                self.restore(state);
                Err(e)
            }
        }
    }

    fn restore(&self, state: &mut FilterState) {
        state.moment.mean.copy_from(&self.saved.mean);
        state.moment.cov.copy_from(&self.saved.cov);
    }
}
