//! What a tracker carries from one sample to the next, out and back in: a run split in two
//! and resumed from the exported state equals one run bit for bit.

use super::replay::{Replay, Smoother};
use super::Tracker;
use crate::error::{Error, Result};
use crate::estimators::heading::FieldReference;
use crate::estimators::smoother::StepMoments;
use crate::estimators::FilterState;
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use nalgebra::DMatrix;

/// Everything a [`Tracker`] changes from one sample to the next, beyond what it is made with
/// (the model, the algorithm, the settings) and what it derives from those: the tracker
/// keeps its state in one such value and its steps read and write it there, so a run split
/// in two, with this exported after the first part and imported into a tracker made alike,
/// equals one run bit for bit. Live use needs it to survive a restart.
///
/// Not in it, being reports for the user rather than anything a later sample depends on: the
/// re-acquisitions not yet taken and the readings left out since the tracker was made. Nor
/// the smoothing's moments: a tracker holding some refuses to export.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackerState {
    pub samples_seen: usize,
    /// None before the first sample: the next run fits its start as a fresh tracker does.
    pub filter: Option<FilterState>,
    /// The joints found lost and the channels present when a fit last could not help them (a
    /// joint no present channel determines): the fit is not repeated until either changes.
    pub fruitless: Option<(Vec<usize>, Vec<bool>)>,
    /// With magnetometers read as headings, each magnetometer's reference field, in sensor
    /// order; None otherwise.
    pub field_references: Option<Vec<FieldReference>>,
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
        state.filter.expect("a checkpoint is taken after a sample").moment.cov
    }

    fn process(&mut self, t: &[f64], z: &[f64], k: usize, record: Option<&mut StepMoments>) -> Result<()> {
        Tracker::process(self, t, z, k, record)
    }
}

impl Tracker {
    /// The state to carry over to [`Tracker::import_state`].
    pub fn export_state(&self) -> Result<TrackerState> {
        if self.smoother.as_ref().is_some_and(Smoother::<TrackerState>::pending) {
            return Err(Error::Input(
                "a smoothing tracker holds estimates not yet reported; finish it before exporting its state".into(),
            ));
        }
        Ok(self.state.clone())
    }

    /// Continues from `state`, exported by a tracker made with the same model, algorithm
    /// and settings. Re-acquisitions not yet taken are dropped. A state refused leaves the
    /// tracker as it was.
    pub fn import_state(&mut self, state: &TrackerState) -> Result<()> {
        let mut state = state.clone();
        let refused = |e: Error| Error::Input(format!("tracker state: {e}"));
        match (&self.heading, &mut state.field_references) {
            (Some(heading), Some(fields)) => heading.restore(fields).map_err(refused)?,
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
        if let Some(filter) = &state.filter {
            let dim = 3 * self.graph.n_blocks();
            if filter.moment.mean.len() != dim || filter.moment.cov.shape() != (dim, dim) {
                return Err(Error::Input(format!(
                    "tracker state: dimension {} for a tracker of dimension {dim} (another model, or bias states on in one and off in the other)",
                    filter.moment.mean.len()
                )));
            }
            self.filter.check(filter).map_err(refused)?;
        }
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
        self.state = state;
        self.know_references();
        self.reacquisitions.clear();
        Ok(())
    }
}
