//! Gaussian message passing in information form (seed eq. 13-23). Each sensor's evidence is a
//! factor over the joints it depends on only: its unscented transform runs over the marginal of
//! those joints, and its message is added to that block of the joint canonical form, from
//! which the joints below receive it through their correlation (seed-notes, S2S1 step 5-6).

use super::{FilterParams, Reapply, Schedule};
use crate::error::Result;
use crate::gaussian::{cholesky, symmetrize, Canonical, Moment};
use crate::measurement::{block_indices, MeasurementModel};
use crate::unscented::transform;
use nalgebra::DVector;

/// Message from sensor `s` to its joints, linearized at the current belief `local` (moment form)
/// whose information matrix is `local_info`: the UT update of seed eq. 26-27 as corrected in
/// seed-notes. With H = P_xz^T Y the pseudo measurement matrix, the message is
/// I = H^T R^-1 H,  i = H^T R^-1 (z - z^- + H mu).
pub fn sensor_message(
    model: &impl MeasurementModel,
    params: &FilterParams,
    s: usize,
    local: &Moment,
    local_info: &nalgebra::DMatrix<f64>,
    z: &[f64],
) -> Result<Canonical> {
    let dim = model.sensor_dim(s);
    let predicted = transform(local, &params.ut, dim, |x, out| model.predict(s, x, out))?;
    let h = predicted.cross.transpose() * local_info;
    let mut noise = if params.linearization_error {
        // P_zz - H P H^T = P_zz - P_zx Y P_xz: what the affine fit does not explain.
        let mut omega = &predicted.cov - &h * &predicted.cross;
        symmetrize(&mut omega);
        omega
    } else {
        nalgebra::DMatrix::zeros(dim, dim)
    };
    for (k, v) in params.measurement_std[s].iter().enumerate() {
        noise[(k, k)] += v * v;
    }
    let chol = cholesky(&noise, "measurement noise plus linearization error")?;
    let weighted = chol.solve(&h); // R^-1 H
    let mut info_matrix = h.transpose() * &weighted;
    symmetrize(&mut info_matrix);
    let residual = DVector::from_column_slice(z) - &predicted.mean + &h * &local.mean;
    let info_vector = weighted.transpose() * residual;
    Ok(Canonical { info_vector, info_matrix })
}

pub fn update(
    model: &impl MeasurementModel,
    params: &FilterParams,
    schedule: &Schedule,
    prior: &Moment,
    z: &[f64],
    messages: &mut [Option<Canonical>],
) -> Result<Moment> {
    messages.iter_mut().for_each(|m| *m = None);
    let mut belief = prior.to_canonical()?;
    let full = belief.dim();
    // Until the first message arrives the belief is the prior, whose moment form is at hand:
    // its marginal needs no conversion back from canonical form.
    let mut belief_is_prior = true;
    for &s in &schedule.sensors {
        let idx = block_indices(model.depends_on(s));
        let local_info = belief.marginalize(&idx)?;
        let local = if belief_is_prior { prior.marginal(&idx) } else { local_info.to_moment()? };
        belief_is_prior = false;
        let offset = model.measurement_offset(s);
        let z_s = &z[offset..offset + model.sensor_dim(s)];
        let message = sensor_message(model, params, s, &local, &local_info.info_matrix, z_s)?;
        if schedule.reapply == Reapply::Replace {
            if let Some(old) = &messages[s] {
                belief.remove(&idx, old);
            }
        }
        belief.absorb(&idx, &message);
        messages[s] = Some(message);
        debug_assert_eq!(belief.dim(), full);
    }
    belief.to_moment()
}
