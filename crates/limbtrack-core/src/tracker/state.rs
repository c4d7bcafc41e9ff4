//! What a tracker carries from one sample to the next, out and back in: a run split in two
//! and resumed from the exported state equals one run bit for bit.

use super::replay::{Replay, Smoother};
use super::{Stream, Tracker};
use crate::error::{Error, Result};
use crate::estimators::heading::FieldCandidate;
use crate::estimators::smoother::StepMoments;
use crate::estimators::Filter;
use crate::gaussian::Moment;
use crate::imu::ImuGraph;
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use nalgebra::{DMatrix, DVector};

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
        let filter = self.stream.filter.as_ref().and_then(|f| {
            // A filter whose first sample failed has no clock yet and is started afresh.
            let (time, start_time) = (f.time()?, f.start_time()?);
            Some(FilterState { mean: f.state().mean.clone(), cov: f.state().cov.clone(), time, start_time })
        });
        Ok(TrackerState {
            samples_seen: self.stream.samples_seen,
            filter,
            fruitless: self.stream.fruitless.clone(),
            field_references: self.stream.heading.as_ref().map(|h| h.references()),
            field_reference_variances: self.stream.heading.as_ref().map(|h| h.reference_variances()),
            field_candidates: self.stream.heading.as_ref().map(|h| h.candidates()),
        })
    }

    /// Continues from `state`, exported by a tracker made with the same model, algorithm
    /// and settings. Re-acquisitions not yet taken are dropped. A state refused leaves the
    /// tracker as it was.
    pub fn import_state(&mut self, state: &TrackerState) -> Result<()> {
        let mut heading = self.stream.heading.clone();
        match (&mut heading, &state.field_references) {
            (Some(heading), Some(references)) => {
                let variances = state.field_reference_variances.as_deref();
                heading
                    .restore_references(references, variances)
                    .map_err(|e| Error::Input(format!("tracker state: {e}")))?;
                let none = vec![None; references.len()];
                heading
                    .restore_candidates(state.field_candidates.as_deref().unwrap_or(&none))
                    .map_err(|e| Error::Input(format!("tracker state: {e}")))?;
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
        self.stream = Stream {
            filter,
            samples_seen: state.samples_seen,
            fruitless: state.fruitless.clone(),
            heading,
            unknown_heading: None,
        };
        self.know_references();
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
