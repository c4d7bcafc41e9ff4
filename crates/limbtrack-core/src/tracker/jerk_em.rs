//! Each joint's white-jerk density estimated from a whole recording by rounds of expectation
//! maximization: each round smooths the recording with the current densities and takes the
//! densities its smoothed trajectory makes most likely ([`Tracker::jerk_density_estimate`],
//! the M-step), which the next round's densities move towards by a secant step.
//! `docs/estimators.md`, "Estimating the jerk density".

use super::replay::Ready;
use super::{PerJoint, Settings, Tracker};
use crate::error::Error;
use crate::model::Model;
use std::sync::Arc;

/// The largest change of a joint's log density in one round: tenfold, ln 10. A secant
/// through two nearly equal changes can point arbitrarily far.
pub const MOST_LOG_STEP: f64 = std::f64::consts::LN_10;

/// Why the rounds stopped short of their densities.
#[derive(Debug, Clone, PartialEq)]
pub struct Stopped {
    pub error: Error,
    /// The samples the round that stopped had processed: a refused sample's index; the
    /// recording's length when its backward pass failed or the caller stopped the rounds
    /// after it; 0 when no tracker could be made.
    pub samples_seen: usize,
}

impl From<Stopped> for Error {
    fn from(stopped: Stopped) -> Error {
        stopped.error
    }
}

/// Per joint, the white-jerk density [rad^2/s^5] after `rounds` rounds of expectation
/// maximization over the recording `t`, `z` (as [`Tracker::run`] takes them), each round's
/// tracker made as [`Tracker::with_settings`] makes it from `settings` with the whole
/// recording smoothed and, after the first round, the densities replaced. Each tracker takes
/// the recording in one call, which a run in chunks gives bit for bit when its first chunk
/// holds the start's window: the start is fitted to that window alone. After each round `round_done` is told how many are done; an error it
/// returns stops the rounds. The M-step converges slowly where the readings say little of a
/// joint's jerk, so from the second round on each log density takes the root of the line
/// through the last two rounds' changes (the M-step's log density less the one given),
/// where that change shrank as the density moved, and the M-step's change elsewhere; either
/// at most [`MOST_LOG_STEP`]. A joint no step carried, or whose evidence is not a positive
/// finite density, keeps its density; a round without evidence (no sample) ends the rounds
/// with the densities it was given.
pub fn estimate_jerk_density(
    model: Arc<Model>,
    algorithm: &str,
    settings: &Settings,
    t: &[f64],
    z: &[f64],
    rounds: usize,
    mut round_done: impl FnMut(usize) -> Result<(), Error>,
) -> Result<Vec<f64>, Stopped> {
    let mut settings = Settings { smooth: Some(true), ..settings.clone() };
    let made = |settings: &Settings| {
        Tracker::with_settings(model.clone(), algorithm, settings).map_err(|error| Stopped { error, samples_seen: 0 })
    };
    let mut log_psd: Option<Vec<f64>> = None;
    // The last round's log densities and the M-step's change of them.
    let mut before: Option<(Vec<f64>, Vec<f64>)> = None;
    for done in 0..rounds {
        if let Some(log_psd) = &log_psd {
            settings.process_noise = Some(PerJoint::Each(log_psd.iter().map(|v| v.exp()).collect()));
        }
        let mut tracker = made(&settings)?;
        let stopped = |tracker: &Tracker, error| Stopped { error, samples_seen: tracker.samples_seen() };
        // The estimates are dropped: only the evidence the backward pass gathers is wanted.
        let mut ready = Ready::default();
        tracker.run_smoothed(t, z, &mut ready).map_err(|e| stopped(&tracker, e))?;
        tracker.finish(&mut ready).map_err(|e| stopped(&tracker, e))?;
        drop(ready);
        round_done(done + 1).map_err(|e| stopped(&tracker, e))?;
        // The density the round was tracked with, as the tracker holds it: exp of the log
        // density need not give that log density back.
        let now: Vec<f64> = tracker.jerk_density().iter().map(|d| d.ln()).collect();
        let Some(found) = tracker.jerk_density_estimate() else { break };
        let change: Vec<f64> = found
            .iter()
            .zip(&now)
            .map(|(f, u)| match f {
                Some(f) if 0.0 < *f && *f < f64::INFINITY => f.ln() - u,
                _ => 0.0,
            })
            .collect();
        let step: Vec<f64> = match &before {
            None => change.clone(),
            Some((was, was_change)) => (0..now.len())
                .map(|j| {
                    let moved = now[j] - was[j];
                    let slope = if moved != 0.0 { (change[j] - was_change[j]) / moved } else { 0.0 };
                    if slope < 0.0 {
                        -change[j] / slope
                    } else {
                        change[j]
                    }
                })
                .collect(),
        };
        log_psd = Some(now.iter().zip(&step).map(|(u, s)| u + s.clamp(-MOST_LOG_STEP, MOST_LOG_STEP)).collect());
        before = Some((now, change));
    }
    match log_psd {
        Some(log_psd) => Ok(log_psd.iter().map(|v| v.exp()).collect()),
        None => Ok(made(&settings)?.jerk_density().to_vec()),
    }
}
