//! Gaussian message passing in information form (seed eq. 13-23). Each sensor's evidence is a
//! factor over the joints it depends on only: its unscented transform runs over the marginal of
//! those joints, and its message is added to that block of the joint canonical form, from
//! which the joints below receive it through their correlation (seed-notes, S2S1 step 5-6).

use super::{gating, FilterParams, Reapply, Schedule};
use crate::error::Result;
use crate::gaussian::{symmetrize, Canonical, Marginalizer, Moment};
use crate::linalg::{factor, mul_add, solve, tr_mul, tr_mul_symmetric};
use crate::measurement::{block_indices, MeasurementModel, CHANNEL_DIM};
use crate::unscented::Unscented;
use nalgebra::{DMatrix, DVector};

/// Storage for the messages of one sensor: everything sized by its block and its reading.
#[derive(Debug, Clone)]
struct SensorWorkspace {
    marginalizer: Marginalizer,
    local_info: Canonical,
    local: Moment,
    local_factor: DMatrix<f64>,
    ut: Unscented,
    /// Pseudo measurement matrix H = P_xz^T Y~ (m x a).
    h: DMatrix<f64>,
    noise: DMatrix<f64>,
    noise_factor: DMatrix<f64>,
    innovation: DVector<f64>,
    innovation_cov: DMatrix<f64>,
    /// R^-1 H
    weighted: DMatrix<f64>,
    residual: DVector<f64>,
    message: Canonical,
    /// Whether `message` is already part of the belief in the current step.
    sent: bool,
}

/// Preallocated storage of one message-passing update.
#[derive(Debug, Clone)]
pub struct MessageWorkspace {
    schedule: Schedule,
    belief: Canonical,
    factor: DMatrix<f64>,
    sensors: Vec<SensorWorkspace>,
}

impl MessageWorkspace {
    pub fn new(model: &impl MeasurementModel, params: &FilterParams, schedule: Schedule) -> Result<Self> {
        let n = 3 * model.n_blocks();
        let sensors = (0..model.n_sensors())
            .map(|s| {
                let idx = block_indices(model.depends_on(s));
                let (a, m) = (idx.len(), model.sensor_dim(s));
                Ok(SensorWorkspace {
                    marginalizer: Marginalizer::new(n, &idx),
                    local_info: Canonical::zeros(a),
                    local: Moment::zeros(a),
                    local_factor: DMatrix::zeros(a, a),
                    ut: Unscented::new(a, m, &params.ut)?,
                    h: DMatrix::zeros(m, a),
                    noise: DMatrix::zeros(m, m),
                    noise_factor: DMatrix::zeros(m, m),
                    innovation: DVector::zeros(m),
                    innovation_cov: DMatrix::zeros(m, m),
                    weighted: DMatrix::zeros(m, a),
                    residual: DVector::zeros(m),
                    message: Canonical::zeros(a),
                    sent: false,
                })
            })
            .collect::<Result<_>>()?;
        Ok(MessageWorkspace { schedule, belief: Canonical::zeros(n), factor: DMatrix::zeros(n, n), sensors })
    }
}

/// Message from sensor `s` to its joints, linearized at the local belief `ws.local` (moment
/// form) whose information matrix is `ws.local_info`: the UT update of seed eq. 26-27 as
/// corrected in seed-notes. With H = P_xz^T Y the pseudo measurement matrix, the message is
/// I = H^T R^-1 H,  i = H^T R^-1 (z - z^- + H mu).
/// Channels that are missing or fail the gate are left out and flagged in `rejected`.
fn sensor_message(
    model: &impl MeasurementModel,
    params: &FilterParams,
    s: usize,
    ws: &mut SensorWorkspace,
    z: &[f64],
    warming_up: bool,
    rejected: &mut [bool],
) -> Result<()> {
    ws.ut.transform(&ws.local.mean, &ws.local.cov, |x, out| model.predict(s, x, out))?;
    let predicted = &ws.ut.out;
    tr_mul(&mut ws.h, &predicted.cross, &ws.local_info.info_matrix);
    ws.noise.copy_from(&predicted.cov);
    if params.linearization_error {
        // P_zz - H P H^T = P_zz - H P_xz: what the affine fit does not explain.
        mul_add(&mut ws.noise, -1.0, &ws.h, &predicted.cross, 1.0);
        symmetrize(&mut ws.noise);
    } else {
        ws.noise.fill(0.0);
    }
    ws.innovation_cov.copy_from(&predicted.cov);
    for (k, v) in params.measurement_std[s].iter().enumerate() {
        ws.noise[(k, k)] += v * v;
        ws.innovation_cov[(k, k)] += v * v;
        ws.innovation[k] = z[k] - predicted.mean[k];
    }
    for (channel, flag) in rejected.iter_mut().enumerate() {
        let row = CHANNEL_DIM * channel;
        let kind = model.channel_kind(s, channel);
        if gating::reject(params.gating.as_ref(), warming_up, kind, &ws.innovation, &ws.innovation_cov, row) {
            *flag = true;
            gating::exclude(&mut ws.innovation, &mut ws.noise, &mut ws.h, true, row);
        }
    }
    factor(&ws.noise, &mut ws.noise_factor, "measurement noise plus linearization error")?;
    ws.weighted.copy_from(&ws.h);
    solve(&ws.noise_factor, &mut ws.weighted);
    tr_mul_symmetric(&mut ws.message.info_matrix, &ws.h, &ws.weighted);
    ws.residual.copy_from(&ws.innovation);
    ws.residual.gemv(1.0, &ws.h, &ws.local.mean, 1.0);
    ws.message.info_vector.gemv_tr(1.0, &ws.weighted, &ws.residual, 0.0);
    Ok(())
}

/// Updates `state` in place with the reading `z` by passing the messages of the schedule.
pub fn update(
    model: &impl MeasurementModel,
    params: &FilterParams,
    ws: &mut MessageWorkspace,
    state: &mut Moment,
    z: &[f64],
    warming_up: bool,
    rejected: &mut [bool],
) -> Result<()> {
    ws.sensors.iter_mut().for_each(|w| w.sent = false);
    rejected.fill(false);
    state.to_canonical_into(&mut ws.belief, &mut ws.factor)?;
    // Until the first message arrives the belief is the prior, whose moment form is at hand:
    // its marginal needs no conversion back from canonical form.
    let mut belief_is_prior = true;
    for &s in &ws.schedule.sensors {
        let sw = &mut ws.sensors[s];
        sw.marginalizer.marginalize(&ws.belief, &mut sw.local_info)?;
        if belief_is_prior {
            state.marginal_into(sw.marginalizer.keep(), &mut sw.local);
        } else {
            sw.local_info.to_moment_into(&mut sw.local, &mut sw.local_factor)?;
        }
        belief_is_prior = false;
        if ws.schedule.reapply == Reapply::Replace && sw.sent {
            ws.belief.remove(sw.marginalizer.keep(), &sw.message);
        }
        let offset = model.measurement_offset(s);
        let dim = model.sensor_dim(s);
        let channels = &mut rejected[offset / CHANNEL_DIM..(offset + dim) / CHANNEL_DIM];
        sensor_message(model, params, s, sw, &z[offset..offset + dim], warming_up, channels)?;
        ws.belief.absorb(sw.marginalizer.keep(), &sw.message);
        sw.sent = true;
    }
    ws.belief.to_moment_into(state, &mut ws.factor)
}
