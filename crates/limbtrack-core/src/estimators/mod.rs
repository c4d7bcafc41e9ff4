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

/// A streaming filter: state in, one sample in, estimate out. The state (`Moment`, time) is
/// complete, so a run split in two and resumed equals one run.
#[derive(Debug, Clone)]
pub struct Filter<M: MeasurementModel> {
    model: Arc<M>,
    algorithm: Algorithm,
    params: FilterParams,
    state: Moment,
    time: Option<f64>,
    workspace: Workspace<M::Scratch>,
    /// The state before the current sample, restored if the sample fails.
    saved: Moment,
    /// Time of the sample advanced to and not yet corrected.
    pending: Option<f64>,
    start_time: Option<f64>,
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
    /// A filter whose state at the first sample's time is `initial` (per-joint blocks).
    pub fn new(model: Arc<M>, algorithm: Algorithm, params: FilterParams, initial: Moment) -> Result<Self> {
        params.validate(model.as_ref())?;
        let n = 3 * model.n_blocks();
        if initial.dim() != n || initial.cov.nrows() != n || initial.cov.ncols() != n {
            return Err(Error::Input(format!("initial state: expected dimension {n}, got {}", initial.dim())));
        }
        if initial.mean.iter().chain(initial.cov.iter()).any(|v| !v.is_finite()) {
            return Err(Error::Input("initial state has non-finite values".into()));
        }
        crate::gaussian::cholesky_factor(&initial.cov, "initial covariance")?;
        let workspace = match &algorithm {
            Algorithm::Ukf => Workspace::Ukf(Box::new(ukf::UkfWorkspace::new(model.as_ref(), &params)?)),
            Algorithm::MessagePassing(schedule) => Workspace::MessagePassing(Box::new(
                message_passing::MessageWorkspace::new(model.as_ref(), &params, schedule.clone())?,
            )),
        };
        let saved = initial.clone();
        let rejected = vec![false; model.measurement_dim() / crate::measurement::CHANNEL_DIM];
        Ok(Filter {
            model,
            algorithm,
            params,
            state: initial,
            time: None,
            workspace,
            saved,
            pending: None,
            start_time: None,
            rejected,
        })
    }

    /// A filter that has processed samples from `start_time` to `time` and holds `state`
    /// after the last: a run carried over from another filter made alike.
    pub fn resume(
        model: Arc<M>,
        algorithm: Algorithm,
        params: FilterParams,
        state: Moment,
        start_time: f64,
        time: f64,
    ) -> Result<Self> {
        if !(start_time.is_finite() && time.is_finite() && start_time <= time) {
            return Err(Error::Input(format!(
                "a resumed filter's start time {start_time} and last time {time} must be finite and in order"
            )));
        }
        let mut filter = Filter::new(model, algorithm, params, state)?;
        filter.start_time = Some(start_time);
        filter.time = Some(time);
        Ok(filter)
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

    /// Current estimate, per-joint blocks [q, dq, ddq].
    pub fn state(&self) -> &Moment {
        &self.state
    }

    /// Mutable estimate, for callers that know more about the state than the filter does
    /// (e.g. that joint angles are periodic and may be wrapped).
    pub fn state_mut(&mut self) -> &mut Moment {
        &mut self.state
    }

    /// Per channel (model order: sensors, then gyr, acc, mag), whether the last sample's
    /// reading was left out of the update, being missing or failing the gate.
    pub fn rejected(&self) -> &[bool] {
        &self.rejected
    }

    /// Time of the first processed sample.
    pub fn start_time(&self) -> Option<f64> {
        self.start_time
    }

    /// Time of the last processed sample.
    pub fn time(&self) -> Option<f64> {
        self.time
    }

    /// Temporal update over `dt` (seed eq. 13).
    pub fn predict(&mut self, dt: f64) {
        let blocks = self.params.blocks();
        blocks.predict_mean(&mut self.state.mean, dt);
        blocks.predict_covariance(&mut self.state.cov, dt);
    }

    /// Processes one sample: temporal update from the previous sample's time (none for the
    /// first sample, whose time the initial state refers to), then the evidence update.
    /// `z` is the stacked measurement in model order. On error the state is left unchanged.
    pub fn step(&mut self, t: f64, z: &[f64]) -> Result<()> {
        self.advance(t)?;
        self.correct(z)
    }

    /// The first half of [`Filter::step`]: the temporal update to the sample at `t`. A caller
    /// that knows more than the prediction (a fresh fit after a gap) or reads the readings
    /// in its light (magnetometer headings) does so between this and [`Filter::correct`].
    pub fn advance(&mut self, t: f64) -> Result<()> {
        if let Some(previous) = self.time {
            let dt = t - previous;
            if !(dt > 0.0) {
                return Err(Error::NonIncreasingTime { index: 0, previous, t });
            }
        }
        self.saved.mean.copy_from(&self.state.mean);
        self.saved.cov.copy_from(&self.state.cov);
        if let Some(previous) = self.time {
            self.predict(t - previous);
            if !(0..self.state.cov.nrows()).all(|i| self.state.cov[(i, i)].is_finite()) {
                self.restore();
                return Err(Error::TimeGap { index: 0, previous, t });
            }
        }
        self.pending = Some(t);
        Ok(())
    }

    /// The second half of [`Filter::step`]: the evidence update with the sample's readings.
    /// On error the state is as before [`Filter::advance`].
    pub fn correct(&mut self, z: &[f64]) -> Result<()> {
        self.correct_with_headings(z, &[])
    }

    /// [`Filter::correct`] with the channels `headings` holds (none, or one entry per channel,
    /// model order) read as headings ([`heading`]): their readings are the angles of
    /// [`heading::MagnetometerHeading::readings`].
    pub fn correct_with_headings(&mut self, z: &[f64], headings: &[Option<heading::HeadingAxes>]) -> Result<()> {
        let Some(t) = self.pending.take() else {
            return Err(Error::Input("a filter's correction needs its advance to the sample first".into()));
        };
        if z.len() != self.model.measurement_dim() {
            self.restore();
            return Err(Error::Input(format!(
                "measurement: expected {} values, got {}",
                self.model.measurement_dim(),
                z.len()
            )));
        }
        if !(headings.is_empty() || headings.len() == self.rejected.len()) {
            self.restore();
            return Err(Error::Input(format!(
                "headings: expected none or {} (one per channel), got {}",
                self.rejected.len(),
                headings.len()
            )));
        }
        let start = *self.start_time.get_or_insert(t);
        let warming_up = self.params.gating.is_some_and(|g| t - start < g.warmup);
        let (model, params, state, rejected) = (self.model.as_ref(), &self.params, &mut self.state, &mut self.rejected);
        let outcome = match &mut self.workspace {
            Workspace::Ukf(ws) => ukf::update(model, params, ws, state, z, warming_up, rejected, headings),
            Workspace::MessagePassing(ws) => {
                message_passing::update(model, params, ws, state, z, warming_up, rejected, headings)
            }
        };
        // Readings near the largest floats overflow the update into infinities and NaN, which
        // must not leave as an estimate.
        let n = self.state.dim();
        let outcome = outcome.and_then(|()| {
            let finite =
                self.state.mean.iter().all(|v| v.is_finite()) && (0..n).all(|i| self.state.cov[(i, i)].is_finite());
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
                self.time = Some(t);
                Ok(())
            }
            Err(e) => {
                self.restore();
                Err(e)
            }
        }
    }

    fn restore(&mut self) {
        self.state.mean.copy_from(&self.saved.mean);
        self.state.cov.copy_from(&self.saved.cov);
    }
}
