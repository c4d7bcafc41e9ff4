//! The baseline: a standard full-state UKF, all sensors' readings stacked into one update.

use super::{gather, FilterParams};
use crate::error::Result;
use crate::gaussian::{cholesky, symmetrize, Moment};
use crate::measurement::MeasurementModel;
use crate::unscented::transform;

/// Stacked prediction of every sensor from the full state.
pub fn predict_all(model: &impl MeasurementModel, x: &[f64], out: &mut [f64], scratch: &mut Vec<f64>) {
    let mut offset = 0;
    for s in 0..model.n_sensors() {
        let joints = model.depends_on(s);
        scratch.resize(3 * joints.len(), 0.0);
        gather(x, joints, scratch);
        let dim = model.sensor_dim(s);
        model.predict(s, scratch, &mut out[offset..offset + dim]);
        offset += dim;
    }
}

pub fn update(model: &impl MeasurementModel, params: &FilterParams, prior: &Moment, z: &[f64]) -> Result<Moment> {
    let m = model.measurement_dim();
    let mut scratch = Vec::new();
    let predicted = transform(prior, &params.ut, m, |x, out| predict_all(model, x, out, &mut scratch))?;
    let mut innovation_cov = predicted.cov;
    let mut k = 0;
    for std in &params.measurement_std {
        for v in std.iter() {
            innovation_cov[(k, k)] += v * v;
            k += 1;
        }
    }
    let chol = cholesky(&innovation_cov, "innovation covariance")?;
    // K = P_xz S^-1, obtained as the solve S K^T = P_xz^T.
    let gain = chol.solve(&predicted.cross.transpose()).transpose();
    let innovation = nalgebra::DVector::from_column_slice(z) - predicted.mean;
    let mean = &prior.mean + &gain * innovation;
    let mut cov = &prior.cov - &gain * predicted.cross.transpose();
    symmetrize(&mut cov);
    Ok(Moment { mean, cov })
}
