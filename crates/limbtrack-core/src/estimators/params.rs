//! The settings of a filter and every default they take: the model's noise, the sigma-point
//! scaling, the gyroscope biases' walk and the gate's warm-up. Front ends (the bindings, the
//! command line through them) take their defaults from here, so one change reaches them all.

use super::{gating, process};
use crate::error::{Error, Result};
use crate::kinematics::Channel;
use crate::measurement::{MeasurementModel, CHANNEL_DIM, MAX_NOISE_STD, MIN_NOISE_STD};
use crate::model::Model;
use crate::unscented::UtParams;
use nalgebra::DVector;

/// Default random walk of a gyroscope bias [rad/s/sqrt(s)], for front ends that estimate
/// the biases unless told not to: on simulated arm5 recordings with 0.02 rad/s biases it gave
/// the lowest joint error of the walks tried (1e-4 to 1e-3; docs/results.md), and it is of
/// the order of a MEMS gyroscope's bias instability.
pub const DEFAULT_GYR_BIAS_WALK: f64 = 1e-4;

/// Tunable settings of a filter, SI units, validated once by [`FilterParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct FilterParams {
    /// White-jerk spectral density per joint [rad^2/s^5].
    pub jerk_psd: Vec<f64>,
    /// Measurement noise standard deviation per sensor, one per measurement element.
    pub measurement_std: Vec<DVector<f64>>,
    pub ut: UtParams,
    /// Add the unscented transform's linearization error (P_zz - H P H^T) to the measurement
    /// noise of a message. With it, one message equals the UKF update for that sensor; without
    /// it, the update is the unscented information filter of seed eq. 26-27 (Lee 2008).
    pub linearization_error: bool,
    /// Innovation gate per channel; `None` lets every reading in.
    pub gating: Option<gating::Gating>,
    /// Random-walk spectral density of each block after the joints (gyroscope biases),
    /// [(rad/s)^2/s]; empty when the model has no such blocks.
    pub walk_psd: Vec<f64>,
    /// The translation of a free base, whose blocks follow the random-walk blocks; `None`
    /// for a base that stays put.
    pub base: Option<process::BaseProcess>,
}

impl FilterParams {
    /// What the temporal update knows of the state's blocks.
    pub fn blocks(&self) -> process::Blocks<'_> {
        process::Blocks { jerk_psd: &self.jerk_psd, walk_psd: &self.walk_psd, base: self.base.as_ref() }
    }

    pub fn validate(&self, model: &impl MeasurementModel) -> Result<()> {
        if self.jerk_psd.len() != model.n_joints() {
            return Err(Error::Input(format!(
                "process noise: expected {} values (one per joint), got {}",
                model.n_joints(),
                self.jerk_psd.len()
            )));
        }
        if let Some(v) = self.jerk_psd.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(Error::Input(format!("process noise must be positive, got {v}")));
        }
        let base_blocks = if self.base.is_some() { process::BASE_BLOCKS } else { 0 };
        if model.base_blocks() != base_blocks {
            return Err(Error::Input(format!(
                "base translation: the model has {} state blocks for it, the settings {base_blocks} (a free base in one, a fixed in the other)",
                model.base_blocks()
            )));
        }
        if let Some(base) = &self.base {
            base.validate()?;
        }
        if self.walk_psd.len() != model.n_blocks() - model.n_joints() - base_blocks {
            return Err(Error::Input(format!(
                "random-walk noise: expected {} values (one per bias state), got {}",
                model.n_blocks() - model.n_joints() - base_blocks,
                self.walk_psd.len()
            )));
        }
        if let Some(v) = self.walk_psd.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(Error::Input(format!("bias random-walk noise must be positive, got {v}")));
        }
        if self.measurement_std.len() != model.n_sensors() {
            return Err(Error::Input("measurement noise: one vector per sensor is needed".into()));
        }
        for (s, std) in self.measurement_std.iter().enumerate() {
            if model.sensor_dim(s) % CHANNEL_DIM != 0 {
                return Err(Error::Input(format!(
                    "sensor '{}' gives {} values, not a whole number of 3-axis channels",
                    model.sensor_name(s),
                    model.sensor_dim(s)
                )));
            }
            if std.len() != model.sensor_dim(s) {
                return Err(Error::Input(format!(
                    "measurement noise of sensor '{}': expected {} values, got {}",
                    model.sensor_name(s),
                    model.sensor_dim(s),
                    std.len()
                )));
            }
            if let Some(v) = std.iter().find(|v| !(v.is_finite() && (MIN_NOISE_STD..=MAX_NOISE_STD).contains(*v))) {
                return Err(Error::Input(format!(
                    "measurement noise of sensor '{}' must be within [{MIN_NOISE_STD:e}, {MAX_NOISE_STD:e}], got {v:e}",
                    model.sensor_name(s)
                )));
            }
        }
        self.ut.validate()
    }
}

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
