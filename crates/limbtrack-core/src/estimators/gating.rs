//! Channel gating: a channel (the 3 axes of one modality of one sensor) whose reading is
//! missing, or whose innovation is implausible under the predicted innovation covariance
//! (a chi-square test with 3 degrees of freedom, or 1 for a magnetometer read as a heading,
//! [`super::heading`]), sends no evidence in that update. Real magnetometers near iron and
//! accelerometers on a segment that is being shaken produce such readings; letting them in
//! drags the joints away from the truth.

use super::chi_square;
use super::heading::{self, HeadingAxes};
use crate::error::{Error, Result};
use crate::kinematics::Channel;
use crate::measurement::CHANNEL_DIM;
use crate::unscented::Transformed;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Innovation gate on every channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gating {
    /// Probability with which a consistent channel passes.
    pub probability: f64,
    /// Chi-square threshold of the squared Mahalanobis distance of a channel's innovation.
    pub threshold: f64,
    /// The same for a heading, one angle: the quantile of 1 degree of freedom at the
    /// probability of `threshold`'s 3.
    pub heading_threshold: f64,
    /// Time from the first sample before the gate closes [s]: while the state is still far off
    /// (a wrong initial posture) every innovation is large and nothing must be rejected.
    pub warmup: f64,
    /// Modalities the gate tests, in `Channel::ALL` order (gyr, acc, mag). The gyroscope is
    /// not gated by default: it carries the motion itself, and once it is shut out while the
    /// estimate drifts, every channel fails the test and the filter cannot recover.
    pub modalities: [bool; 3],
}

/// Probability with which the default gate passes a consistent magnetometer reading. Chosen
/// with `benchmarks/robustness.py` (local fields and `--iron`, seeds 1-9; 0.9999 let more of
/// a field of the sensor's own in) and checked to leave the BROAD tuning half unchanged
/// (docs/results.md, "Magnetometers in fields of their own: the default gate").
pub const DEFAULT_MAGNETOMETER_GATE: f64 = 0.999;

/// Time from the first sample before the gate closes [s]: enough for an initial posture error
/// to settle.
pub const DEFAULT_GATE_WARMUP: f64 = 1.0;

impl Gating {
    /// The gate a model with magnetometers is tracked with unless told otherwise: it tests the
    /// magnetometers alone. Their model, one field the same at every sensor, is the one the
    /// real world breaks most (iron near a sensor, a field of each sensor's own); a reading
    /// the prediction cannot explain then sends nothing. A field off by less than the state's
    /// spread explains still passes, and turns the chain (docs/results.md). Accelerometers are
    /// not tested: a shaken or carried segment makes them implausible for seconds, and
    /// shutting them out loses the tilt.
    pub fn magnetometers() -> Self {
        let mut gating = Gating::with_probability(DEFAULT_MAGNETOMETER_GATE, DEFAULT_GATE_WARMUP)
            .expect("the default probability and warm-up are valid");
        gating.modalities = [false, false, true];
        gating
    }

    /// A gate passing a consistent channel with probability `probability`.
    pub fn with_probability(probability: f64, warmup: f64) -> Result<Self> {
        if !(probability > 0.0 && probability < 1.0) {
            return Err(Error::Input(format!("gate probability must be in (0, 1), got {probability}")));
        }
        let mut gating = Gating {
            probability,
            threshold: chi_square::quantile_3(probability),
            heading_threshold: chi_square::quantile_1(probability),
            warmup: 0.0,
            modalities: [false, true, true],
        };
        gating.set_warmup(warmup)?;
        Ok(gating)
    }

    /// Sets the time from the first sample before the gate closes [s].
    pub fn set_warmup(&mut self, warmup: f64) -> Result<()> {
        if !(warmup.is_finite() && warmup >= 0.0) {
            return Err(Error::Input(format!("gate warm-up must be >= 0 s, got {warmup}")));
        }
        self.warmup = warmup;
        Ok(())
    }

    /// Whether the gate tests channels of modality `kind` (a channel of no known modality: yes).
    pub fn tests(&self, kind: Option<Channel>) -> bool {
        match kind {
            Some(c) => self.modalities[Channel::ALL.iter().position(|a| *a == c).unwrap_or(0)],
            None => true,
        }
    }
}

/// Whether the channel at rows `row..row + 3`, of modality `kind`, is missing or fails the
/// gate. `innovation` is z - z^- and `innovation_cov` the innovation covariance including
/// measurement noise. A heading's rows after the first are zero and uncorrelated, so the
/// distance is that of its angle alone, tested with 1 degree of freedom.
fn reject(
    gating: Option<&Gating>,
    warming_up: bool,
    kind: Option<Channel>,
    heading: bool,
    innovation: &DVector<f64>,
    innovation_cov: &DMatrix<f64>,
    row: usize,
) -> bool {
    let nu = Vector3::new(innovation[row], innovation[row + 1], innovation[row + 2]);
    if !nu.iter().all(|v| v.is_finite()) {
        return true;
    }
    let Some(gating) = gating else { return false };
    if warming_up || !gating.tests(kind) {
        return false;
    }
    let s = Matrix3::from_fn(|r, c| innovation_cov[(row + r, row + c)]);
    match s.cholesky() {
        Some(chol) => nu.dot(&chol.solve(&nu)) > if heading { gating.heading_threshold } else { gating.threshold },
        None => true,
    }
}

/// Removes the channel at rows `row..row + 3` from an update: its innovation and its columns of
/// `coupling` (the cross-covariance, or H^T) become zero and its block of `innovation_cov` is
/// decoupled, so it contributes nothing while the other channels' update is unchanged.
/// Every quantity of the update that has a column or row per reading row must go through
/// this (or [`decouple_rejected`]): one that keeps the channel moves the belief without the
/// evidence behind it.
fn exclude(
    innovation: &mut DVector<f64>,
    innovation_cov: &mut DMatrix<f64>,
    coupling: &mut DMatrix<f64>,
    coupling_is_rows: bool,
    row: usize,
) {
    for r in row..row + 3 {
        innovation[r] = 0.0;
        for k in 0..innovation_cov.nrows() {
            innovation_cov[(r, k)] = 0.0;
            innovation_cov[(k, r)] = 0.0;
        }
        innovation_cov[(r, r)] = 1.0;
        if coupling_is_rows {
            coupling.row_mut(r).fill(0.0);
        } else {
            coupling.column_mut(r).fill(0.0);
        }
    }
}

/// Zeroes the columns of `coupling` (one per reading row, such as a message's H^T) that belong
/// to the channels flagged in `rejected`, so a quantity derived after [`innovation`] leaves out
/// the same channels it did.
pub fn decouple_rejected(coupling: &mut DMatrix<f64>, rejected: &[bool]) {
    for (channel, _) in rejected.iter().enumerate().filter(|(_, r)| **r) {
        coupling.columns_mut(CHANNEL_DIM * channel, CHANNEL_DIM).fill(0.0);
    }
}

/// The innovation `nu` = z - z^- of a transform's prediction and its covariance `s` =
/// P_zz + R (R diagonal, standard deviations `stds`, a heading's angle its own), with every
/// channel that is missing or fails the gate left out: flagged in `rejected`, and its rows of
/// nu and S and its columns of the prediction's P_xz decoupled. `kinds` gives each channel's
/// modality, in row order, and `headings` the channels read as headings (none, or one entry
/// per channel).
#[allow(clippy::too_many_arguments)]
pub fn innovation<'a>(
    gating: Option<&Gating>,
    warming_up: bool,
    predicted: &mut Transformed,
    stds: impl Iterator<Item = &'a f64> + 'a,
    kinds: impl Iterator<Item = Option<Channel>>,
    headings: &'a [Option<HeadingAxes>],
    z: &[f64],
    nu: &mut DVector<f64>,
    s: &mut DMatrix<f64>,
    rejected: &mut [bool],
) {
    s.copy_from(&predicted.cov);
    for (k, v) in heading::noise_stds(stds, headings).enumerate() {
        s[(k, k)] += v * v;
        nu[k] = z[k] - predicted.mean[k];
    }
    for ((channel, flag), kind) in rejected.iter_mut().enumerate().zip(kinds) {
        let row = CHANNEL_DIM * channel;
        let heading = matches!(headings.get(channel), Some(Some(_)));
        *flag = reject(gating, warming_up, kind, heading, nu, s, row);
        if *flag {
            exclude(nu, s, &mut predicted.cross, false, row);
        }
    }
}
