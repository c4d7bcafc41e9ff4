//! The baseline: a standard full-state UKF, all sensors' readings stacked into one update.

use super::heading::{self, HeadingAxes};
use super::{gating, FilterParams};
use crate::error::Result;
use crate::gaussian::{Conditioner, Moment};
use crate::measurement::{angles_first, MeasurementModel, CHANNEL_DIM};
use crate::unscented::Unscented;
use nalgebra::{DMatrix, DVector};

/// Preallocated storage of one UKF update.
#[derive(Debug, Clone)]
pub struct UkfWorkspace<S> {
    ut: Unscented,
    scratch: S,
    innovation_cov: DMatrix<f64>,
    innovation: DVector<f64>,
    conditioner: Conditioner,
}

impl<S: Default> UkfWorkspace<S> {
    pub fn new(model: &impl MeasurementModel, params: &FilterParams) -> Result<Self> {
        let (n, m) = (3 * model.n_blocks(), model.measurement_dim());
        let blocks: Vec<usize> = (0..model.n_blocks()).collect();
        Ok(UkfWorkspace {
            ut: Unscented::new(n, m, &params.ut, &angles_first(&blocks, model.n_joints()))?,
            scratch: S::default(),
            innovation_cov: DMatrix::zeros(m, m),
            innovation: DVector::zeros(m),
            conditioner: Conditioner::new(n, m),
        })
    }
}

/// Updates `state` in place with the stacked reading `z`; channels that are missing or fail
/// the gate are left out and flagged in `rejected` (one flag per channel, model order).
/// `headings` holds the channels read as headings (none, or one entry per channel).
#[allow(clippy::too_many_arguments)]
pub fn update<M: MeasurementModel>(
    model: &M,
    params: &FilterParams,
    ws: &mut UkfWorkspace<M::Scratch>,
    state: &mut Moment,
    z: &[f64],
    warming_up: bool,
    rejected: &mut [bool],
    headings: &[Option<HeadingAxes>],
) -> Result<()> {
    let scratch = &mut ws.scratch;
    ws.ut.transform(&state.mean, &state.cov, |x, out| {
        model.predict_all(x, out, scratch);
        heading::predict(headings, out);
    })?;
    let predicted = &mut ws.ut.out;
    let kinds = (0..model.n_sensors()).flat_map(|s| (0..model.sensor_dim(s) / CHANNEL_DIM).map(move |c| (s, c)));
    gating::innovation(
        params.gating.as_ref(),
        warming_up,
        predicted,
        params.measurement_std.iter().flat_map(|std| std.iter()),
        kinds.map(|(s, c)| model.channel_kind(s, c)),
        headings,
        z,
        &mut ws.innovation,
        &mut ws.innovation_cov,
        rejected,
    );
    ws.conditioner.condition(state, &predicted.cross, &ws.innovation_cov, &mut ws.innovation)
}
