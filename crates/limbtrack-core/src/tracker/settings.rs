//! A tracker's settings as a front end hands them over, each `None` for its default, and the
//! one place those defaults are applied: the bindings read a Python dict into [`Settings`]
//! and pass it here whole, so no front end keeps a default of its own. The messages name the
//! settings by their keys in the Python API and the command line.

use super::replay::{segment_within, Smoothing, DEFAULT_SMOOTH_MEMORY};
use super::start::{Init, InitStd, DEFAULT_BIAS_STD, DEFAULT_INIT_WINDOW};
use super::{Magnetometer, Tracker};
use crate::error::{Error, Result};
use crate::estimators::gating::Gating;
use crate::estimators::heading::DEFAULT_FIELD_TIME_CONSTANT;
use crate::estimators::process::DEFAULT_BASE;
use crate::estimators::{Algorithm, FilterParams, Reapply, DEFAULT_GATE_WARMUP, DEFAULT_GYR_BIAS_WALK};
use crate::kinematics::Channel;
use crate::layout::csv_order;
use crate::measurement::MeasurementModel;
use crate::model::Model;
use nalgebra::DVector;
use std::sync::Arc;

/// One value for every joint, or one each.
#[derive(Debug, Clone, PartialEq)]
pub enum PerJoint {
    All(f64),
    Each(Vec<f64>),
}

/// Where the state starts ([`Init`], without its values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    Samples,
    Zero,
    State,
}

/// What a non-finite reading does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// Stops the run with an error naming it.
    Error,
    /// Leaves its channel out of the sample's update.
    Skip,
}

/// How magnetometer readings enter the update ([`Magnetometer`], without its values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MagnetometerMode {
    Vector,
    Heading,
}

/// Every setting of a tracker, `None` for the default; units and meanings as in the Python
/// API's `TrackerParams`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Settings {
    /// White-jerk density [rad^2/s^5].
    pub process_noise: Option<PerJoint>,
    /// Every sensor's gyroscope noise [rad/s], accelerometer noise [m/s^2] and magnetometer
    /// noise (unit-free) unless `sensor_noise` says otherwise.
    pub gyr_noise: Option<f64>,
    pub acc_noise: Option<f64>,
    pub mag_noise: Option<f64>,
    /// Per sensor by name, its gyr, acc and mag noise, each overriding the three above.
    pub sensor_noise: Option<Vec<(String, [Option<f64>; 3])>>,
    /// The unscented transform's scaling ([`crate::unscented::UtParams`]).
    pub alpha: Option<f64>,
    pub beta: Option<f64>,
    pub kappa: Option<f64>,
    pub linearization_error: Option<bool>,
    /// Gyroscope biases: their random walk [rad/s/sqrt(s)], 0 for none, and their start's
    /// standard deviation [rad/s].
    pub gyr_bias_walk: Option<f64>,
    pub gyr_bias_std: Option<f64>,
    /// A free base, as the model file says unless given, and its motion's size: position
    /// [m] and acceleration [m/s^2] standard deviations.
    pub free_base: Option<bool>,
    pub base_excursion: Option<f64>,
    pub base_acceleration: Option<f64>,
    /// The innovation gate's probability (on the accelerometers and magnetometers unless
    /// `gate_modalities` says otherwise), none for the default gate (`filter_params`); its
    /// warm-up [s] and the modalities it tests, none of them for no gate.
    pub gate: Option<f64>,
    pub gate_warmup: Option<f64>,
    pub gate_modalities: Option<Vec<Channel>>,
    /// With the algorithm `schedule`, the sensors by name.
    pub schedule: Option<Vec<String>>,
    pub reapply: Option<Reapply>,
    /// The start; `init_window` [s] with [`Start::Samples`], `x0` with [`Start::State`] in the
    /// CSV layout (all q, all dq, all ddq), `init_std` of q, dq and ddq.
    pub init: Option<Start>,
    pub init_window: Option<f64>,
    pub x0: Option<Vec<f64>>,
    pub init_std: Option<[f64; 3]>,
    pub missing: Option<Missing>,
    /// Magnetometers read as vectors or headings, and a heading reference's time constant [s].
    pub magnetometer: Option<MagnetometerMode>,
    pub field_time_constant: Option<f64>,
    /// How long the readings lag the motion [s].
    pub latency: Option<f64>,
    /// The whole recording's smoothing, or a lag's [s], and the memory either may take [MB].
    pub smooth: Option<bool>,
    pub lag: Option<f64>,
    pub smooth_memory: Option<f64>,
}

impl Settings {
    /// The filter's settings over `model`: its noise unless told otherwise, bias states
    /// unless their walk is 0 (the seed paper's model), its base free as the model file says.
    pub fn filter_params(&self, model: &Model) -> Result<FilterParams> {
        let input = |message: String| Error::Input(message);
        let mut filter = FilterParams::from_model(model);
        match &self.process_noise {
            None => {}
            Some(PerJoint::All(x)) => filter.jerk_psd = vec![*x; model.chain.n_joints()],
            Some(PerJoint::Each(each)) => filter.jerk_psd.clone_from(each),
        }
        let channel_override = [self.gyr_noise, self.acc_noise, self.mag_noise];
        for (s, sensor) in model.chain.sensors.iter().enumerate() {
            let own = self.sensor_noise.iter().flatten().find(|(name, _)| *name == sensor.name).map(|(_, std)| std);
            for (c, channel) in sensor.channels.iter().enumerate() {
                let k = Channel::ALL.iter().position(|a| a == channel).unwrap_or(0);
                if let Some(v) = own.and_then(|own| own[k]).or(channel_override[k]) {
                    for axis in 0..3 {
                        filter.measurement_std[s][3 * c + axis] = v;
                    }
                }
            }
        }
        if let Some((name, _)) =
            self.sensor_noise.iter().flatten().find(|(name, _)| model.chain.sensor_index(name).is_none())
        {
            return Err(input(format!("parameter 'sensor_noise': the model has no sensor '{name}'")));
        }
        if let Some(v) = self.alpha {
            filter.ut.alpha = v;
        }
        if let Some(v) = self.beta {
            filter.ut.beta = v;
        }
        if let Some(v) = self.kappa {
            filter.ut.kappa = v;
        }
        if let Some(v) = self.linearization_error {
            filter.linearization_error = v;
        }
        let walk = self.gyr_bias_walk.unwrap_or(DEFAULT_GYR_BIAS_WALK);
        if !(walk.is_finite() && walk >= 0.0) {
            return Err(input(format!(
                "parameter 'gyr_bias_walk': expected a random walk >= 0 rad/s/sqrt(s) (0: no bias states), got {walk}"
            )));
        }
        filter.set_gyr_bias_walk(model, walk);
        // A setting may free a fixed base or fix a free one, and size the motion.
        let free = self.free_base.unwrap_or(model.base.is_some());
        filter.base = free.then(|| model.base.unwrap_or(DEFAULT_BASE));
        let (excursion, acceleration) = (self.base_excursion, self.base_acceleration);
        if let Some(base) = &mut filter.base {
            base.excursion = excursion.unwrap_or(base.excursion);
            base.acceleration = acceleration.unwrap_or(base.acceleration);
            base.validate().map_err(|e| input(format!("parameters 'base_excursion', 'base_acceleration': {e}")))?;
        } else if excursion.is_some() || acceleration.is_some() {
            return Err(input(
                "parameters 'base_excursion' and 'base_acceleration' size a free base's motion; the model's base is fixed (set free_base=True)".into(),
            ));
        }
        // Without a probability the gate is the default one: the magnetometers alone, once a
        // start fitted to the readings has settled. A start not fitted (zero, or a given
        // state) may be far off for longer than the warm-up, and a gate closed on it would
        // refuse the very readings that bring it back (from zero, arm5's shoulder stayed
        // 10-15 degrees off); with a probability, a warm-up or modalities the user has chosen
        // the gate, start and all.
        let magnetometers = model.chain.sensors.iter().any(|s| s.channels.contains(&Channel::Mag));
        let fitted = matches!(self.init, None | Some(Start::Samples));
        filter.gating = match self.gate {
            Some(probability) => {
                Some(Gating::with_probability(probability, self.gate_warmup.unwrap_or(DEFAULT_GATE_WARMUP))?)
            }
            None => {
                let asked = self.gate_warmup.is_some() || self.gate_modalities.is_some();
                (magnetometers && fitted || asked).then(Gating::magnetometers)
            }
        };
        if let Some(gating) = &mut filter.gating {
            if let Some(warmup) = self.gate_warmup {
                gating.set_warmup(warmup)?;
            }
            if let Some(channels) = &self.gate_modalities {
                gating.modalities = [false; 3];
                for c in channels {
                    gating.modalities[Channel::ALL.iter().position(|a| a == c).unwrap_or(0)] = true;
                }
            }
        }
        // A gate that tests nothing is none.
        filter.gating = filter.gating.filter(|g| g.modalities.contains(&true));
        Ok(filter)
    }

    /// The start: fitted to the first `init_window` seconds unless told otherwise.
    pub fn init(&self, n_joints: usize) -> Result<(Init, InitStd)> {
        let window = self.init_window.unwrap_or(DEFAULT_INIT_WINDOW);
        let init = match self.init.unwrap_or(Start::Samples) {
            Start::Samples => Init::FromSamples { window },
            Start::Zero => Init::Zero,
            Start::State => {
                let x0 = self
                    .x0
                    .as_ref()
                    .ok_or_else(|| Error::Input("parameter 'init' is 'state' but no 'x0' is given".to_string()))?;
                if x0.len() != 3 * n_joints {
                    return Err(Error::Input(format!(
                        "parameter 'x0': expected {} values, got {}",
                        3 * n_joints,
                        x0.len()
                    )));
                }
                let mut blocks = DVector::zeros(3 * n_joints);
                for (k, i) in csv_order(n_joints).into_iter().enumerate() {
                    blocks[i] = x0[k];
                }
                Init::State(blocks)
            }
        };
        let mut std = self
            .init_std
            .map(|[q, dq, ddq]| InitStd { q, dq, ddq, bias: DEFAULT_BIAS_STD })
            .unwrap_or_else(|| init.default_std());
        if let Some(bias) = self.gyr_bias_std {
            std.bias = bias;
        }
        Ok((init, std))
    }

    /// The smoothing that `smooth`, `lag` and `smooth_memory` ask for, for a state of
    /// dimension `dim`.
    pub fn smoothing(&self, dim: usize) -> Result<Smoothing> {
        let input = |message: String| Error::Input(message);
        let smooth = self.smooth.unwrap_or(false);
        let (lag, memory) = (self.lag, self.smooth_memory);
        if let Some(lag) = lag.filter(|l| !(l.is_finite() && *l >= 0.0)) {
            return Err(input(format!("parameter 'lag': expected a time >= 0 s (0: no smoothing), got {lag}")));
        }
        if let Some(megabytes) = memory.filter(|m| !(m.is_finite() && *m > 0.0)) {
            return Err(input(format!("parameter 'smooth_memory': expected a size > 0 MB, got {megabytes}")));
        }
        let lag = lag.filter(|l| *l > 0.0);
        let bytes = memory.map_or(DEFAULT_SMOOTH_MEMORY, |megabytes| megabytes * 1e6);
        match (smooth, lag) {
            (true, Some(lag)) => Err(input(format!(
                "parameters 'smooth' and 'lag': smooth=True uses the whole recording for every estimate, a lag of {lag} s \
                 the readings that far after it; give one of them"
            ))),
            (false, None) if memory.is_some() => Err(input(
                "parameter 'smooth_memory' sizes what smooth=True or a lag keeps of the recording; set one with it"
                    .into(),
            )),
            (true, None) => Ok(Smoothing::Whole { segment: segment_within(bytes, dim) }),
            (false, Some(lag)) => Ok(Smoothing::Lag { lag, memory: bytes }),
            (false, None) => Ok(Smoothing::Off),
        }
    }
}

impl Tracker {
    /// A tracker over `model` running the algorithm named `algorithm` ([`Algorithm::named`])
    /// with `settings`, every one not given at its default.
    pub fn with_settings(model: Arc<Model>, algorithm: &str, settings: &Settings) -> Result<Tracker> {
        let filter = settings.filter_params(&model)?;
        let algorithm = Algorithm::named(algorithm, &model.chain, settings.schedule.as_deref(), settings.reapply)?;
        let (init, init_std) = settings.init(model.chain.n_joints())?;
        let mut tracker = Tracker::new(model, algorithm, filter, init, Some(init_std))?;
        tracker.set_skip_missing(settings.missing == Some(Missing::Skip));
        if settings.magnetometer == Some(MagnetometerMode::Heading) {
            let field_time_constant = settings.field_time_constant.unwrap_or(DEFAULT_FIELD_TIME_CONSTANT);
            tracker.set_magnetometer(Magnetometer::Heading { field_time_constant })?;
        }
        if let Some(latency) = settings.latency {
            tracker.set_latency(latency).map_err(|e| Error::Input(format!("parameter 'latency': {e}")))?;
        }
        tracker.set_smoothing(settings.smoothing(tracker.state_dim())?)?;
        Ok(tracker)
    }
}
