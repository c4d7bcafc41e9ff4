//! The sample loop: each sample advances the filter, re-acquires what the prediction lost,
//! reads the magnetometers as headings if so set and corrects; the estimates leave filtered
//! ([`Tracker::run`], [`Tracker::step`]) or smoothed ([`Tracker::run_smoothed`],
//! [`Tracker::finish`]).

use super::replay::Ready;
use super::{Outputs, Reacquisition, Tracker};
use crate::error::{Error, Result};
use crate::estimators::heading::HEADING_WARMUP;
use crate::estimators::smoother::StepMoments;
use crate::estimators::FilterState;
use crate::layout::{wrap_angles, write_blocks_layout, write_csv_covariance, write_csv_layout};
use crate::measurement::{MeasurementModel, CHANNEL_DIM};

/// Refuses readings `z` that are not one row of `m` values per time in `t`.
fn check_rows(t: &[f64], z: &[f64], m: usize) -> Result<()> {
    if z.len() != t.len() * m {
        return Err(Error::Input(format!(
            "readings: expected {} rows of {m} values ({} values), got {} values",
            t.len(),
            t.len() * m,
            z.len()
        )));
    }
    Ok(())
}

/// Puts the absolute sample index into errors raised by a filter step.
fn with_index(e: Error, index: usize) -> Error {
    match e {
        Error::NonIncreasingTime { previous, t, .. } => Error::NonIncreasingTime { index, previous, t },
        Error::TimeGap { previous, t, .. } => Error::TimeGap { index, previous, t },
        Error::NotPositiveDefinite { what, .. } => {
            Error::NotPositiveDefinite { what, context: format!(" at sample {index}") }
        }
        other => other,
    }
}

impl Tracker {
    /// Processes samples `t` (length N) with readings `z` (N x m, row-major), writing each
    /// sample's estimate into `out` when given. Stops at the first bad sample; the samples
    /// before it stay processed.
    pub fn run(&mut self, t: &[f64], z: &[f64], mut out: Option<Outputs<'_>>) -> Result<()> {
        let chain = self.graph.chain();
        let (m, n) = (chain.measurement_dim(), chain.n_joints());
        let n3 = 3 * n;
        let b3 = 3 * self.graph.n_biases();
        let base_dim = self.base_dim();
        let base_blocks = n + self.graph.n_biases()..n + self.graph.n_biases() + base_dim / 3;
        check_rows(t, z, m)?;
        if let Some(out) = &out {
            let cov_ok = out.cov.as_ref().is_none_or(|c| c.len() == t.len() * n3 * n3);
            let rejected_ok = out.rejected.as_ref().is_none_or(|r| r.len() == t.len() * m / CHANNEL_DIM);
            let bias_ok = out.bias.as_ref().is_none_or(|b| b.len() == t.len() * b3);
            let base_ok = out
                .base
                .as_ref()
                .is_none_or(|(mean, std)| mean.len() == t.len() * base_dim && std.len() == t.len() * base_dim);
            if out.mean.len() != t.len() * n3
                || out.std.len() != t.len() * n3
                || !cov_ok
                || !rejected_ok
                || !bias_ok
                || !base_ok
            {
                return Err(Error::Input("output buffers do not match the number of samples".into()));
            }
        }
        if self.smoother.is_some() {
            return Err(Error::Input(
                "this tracker smooths: its estimates come from run_smoothed and finish, not run".into(),
            ));
        }
        for k in 0..t.len() {
            self.process(t, z, k, None)?;
            if let Some(out) = &mut out {
                let mut state = &self.state.filter.as_ref().expect("initialized").moment;
                if self.latency > 0.0 {
                    let (ahead, blocks) = (&mut self.ahead, self.params.blocks());
                    ahead.mean.copy_from(&state.mean);
                    ahead.cov.copy_from(&state.cov);
                    blocks.predict_mean(&mut ahead.mean, self.latency);
                    blocks.predict_covariance(&mut ahead.cov, self.latency);
                    wrap_angles(self.graph.chain(), &mut ahead.mean);
                    state = &self.ahead;
                }
                if let Some(unknown) = &self.unknown_heading {
                    self.reported.mean.copy_from(&state.mean);
                    self.reported.cov.copy_from(&state.cov);
                    unknown.widen(self.graph.chain(), &mut self.reported);
                    state = &self.reported;
                }
                if let Some(rejected) = out.rejected.as_deref_mut() {
                    let c = m / CHANNEL_DIM;
                    rejected[k * c..(k + 1) * c].copy_from_slice(self.filter.rejected());
                }
                write_csv_layout(state, n, &mut out.mean[k * n3..(k + 1) * n3], &mut out.std[k * n3..(k + 1) * n3]);
                if let Some(cov) = out.cov.as_deref_mut() {
                    write_csv_covariance(state, n, &mut cov[k * n3 * n3..(k + 1) * n3 * n3]);
                }
                if let Some(bias) = out.bias.as_deref_mut() {
                    bias[k * b3..(k + 1) * b3].copy_from_slice(&state.mean.as_slice()[n3..n3 + b3]);
                }
                if let Some((mean, std)) = &mut out.base {
                    let rows = k * base_dim..(k + 1) * base_dim;
                    write_blocks_layout(state, base_blocks.clone(), &mut mean[rows.clone()], &mut std[rows]);
                }
            }
        }
        Ok(())
    }

    /// Processes sample `k` of `t`, `z` (the rest of the batch, from which a start is fitted),
    /// keeping in `record`, when given, what a backward pass needs of it.
    pub(crate) fn process(&mut self, t: &[f64], z: &[f64], k: usize, record: Option<&mut StepMoments>) -> Result<()> {
        let m = self.graph.chain().measurement_dim();
        let index = self.state.samples_seen;
        let zk = &z[k * m..(k + 1) * m];
        self.check_finite(index, t[k], zk)?;
        if self.state.filter.is_none() {
            let initial = self.initial_state(&t[k..], &z[k * m..])?;
            self.state.filter = Some(self.filter.start(initial)?);
        }
        // Out of the state while the step also writes the rest of it.
        let mut filter = self.state.filter.take().expect("initialized above");
        let outcome = self.step_filter(&mut filter, index, t[k], zk, record);
        self.state.filter = Some(filter);
        outcome.map_err(|e| with_index(e, index))?;
        let filter = self.state.filter.as_mut().expect("put back above");
        wrap_angles(self.graph.chain(), &mut filter.moment.mean);
        self.state.samples_seen += 1;
        Ok(())
    }

    /// Advances `filter` to the sample, re-acquires what the prediction lost, reads the
    /// magnetometers as headings if so set, and corrects; `record` receives the prediction
    /// the correction started from and its result, before the angles are wrapped.
    fn step_filter(
        &mut self,
        filter: &mut FilterState,
        index: usize,
        t: f64,
        z_raw: &[f64],
        mut record: Option<&mut StepMoments>,
    ) -> Result<()> {
        let z = z_raw;
        let previous = filter.time;
        self.filter.advance(filter, t)?;
        let replaced = self.reacquire(&mut filter.moment, z);
        if let Some(record) = record.as_deref_mut() {
            let state = &filter.moment;
            record.predicted_mean.copy_from(&state.mean);
            record.fresh.clear();
            for i in replaced.iter().flatten().flat_map(|&j| 3 * j..3 * j + 3) {
                record.fresh.push((i, state.cov[(i, i)]));
            }
        }
        let z = match (&mut self.heading, &self.state.field_references) {
            (Some(heading), Some(fields)) => {
                let warmup = self.params.gating.map_or(HEADING_WARMUP, |g| g.warmup);
                let warming_up = filter.start_time.is_none_or(|start| t - start < warmup);
                heading.readings(fields, self.graph.chain(), &filter.moment, z, &mut self.reading, warming_up);
                &self.reading
            }
            _ => z,
        };
        self.filter.correct_with_headings(filter, z, self.heading.as_ref().map_or(&[], |h| h.axes()))?;
        let used = if self.heading.is_some() { &self.reading[..] } else { z_raw };
        for (c, _) in self.filter.rejected().iter().enumerate().filter(|(_, &out)| out) {
            let rows = CHANNEL_DIM * c..CHANNEL_DIM * (c + 1);
            let finite = |z: &[f64]| z[rows.clone()].iter().all(|v| v.is_finite());
            let count = &mut self.left_out[c];
            if !finite(z_raw) {
                count.missing += 1;
            } else if !finite(used) {
                count.disturbed += 1;
            } else {
                count.gated += 1;
            }
        }
        if let Some(record) = record {
            record.t = t;
            record.filtered.clone_from(&filter.moment);
        }
        let fields = self.state.field_references.as_deref_mut();
        if let (Some(heading), Some(fields), Some(previous)) = (&mut self.heading, fields, previous) {
            if heading.follow(fields, self.graph.chain(), &filter.moment.mean, z_raw, &self.reading, t - previous) {
                self.know_references();
            }
        }
        if let Some(joints) = replaced {
            let gap = previous.map_or(0.0, |p| t - p);
            self.reacquisitions.push(Reacquisition { index, t, gap, joints });
        }
        Ok(())
    }

    /// One sample; returns mean and standard deviation in CSV layout.
    pub fn step(&mut self, t: f64, z: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        let n3 = 3 * self.graph.chain().n_joints();
        let (mut mean, mut std) = (vec![0.0; n3], vec![0.0; n3]);
        let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
        self.run(&[t], z, Some(out))?;
        Ok((mean, std))
    }

    /// As [`Tracker::run`] for a smoothing tracker: processes samples `t` with readings `z`
    /// and appends to `ready` the estimates that are now final, in sample order from the
    /// first not yet reported. With a lag, those of the samples at least the lag before the
    /// last processed one; for a whole recording, none until [`Tracker::finish`]. At a bad
    /// sample it stops with the error, the samples before it processed and what they made
    /// ready in `ready`.
    pub fn run_smoothed(&mut self, t: &[f64], z: &[f64], ready: &mut Ready) -> Result<()> {
        let m = self.graph.chain().measurement_dim();
        check_rows(t, z, m)?;
        let Some(mut smoother) = self.smoother.take() else {
            return Err(Error::Input("this tracker does not smooth; set a smoothing first".into()));
        };
        let dim = 3 * self.graph.n_blocks();
        let outcome = (0..t.len()).try_for_each(|k| {
            let mut record = StepMoments::zeros(dim);
            self.process(t, z, k, Some(&mut record))?;
            let rejected = self.filter.rejected();
            smoother.push(self, &self.smoothing_context(), record, &z[k * m..(k + 1) * m], rejected, ready)
        });
        self.smoother = Some(smoother);
        outcome
    }

    /// Appends to `ready` the estimates of every sample processed and not yet reported: with
    /// a lag, from the readings up to the last sample; for a whole recording, the backward
    /// pass over it. The smoothing then starts afresh at the next sample, from the filter's
    /// state.
    pub fn finish(&mut self, ready: &mut Ready) -> Result<()> {
        let Some(mut smoother) = self.smoother.take() else {
            return Err(Error::Input("this tracker does not smooth; set a smoothing first".into()));
        };
        let outcome = smoother.finish(self, &self.smoothing_context(), ready);
        self.smoother = Some(smoother);
        outcome
    }

    fn check_finite(&self, index: usize, t: f64, z: &[f64]) -> Result<()> {
        if !t.is_finite() {
            return Err(Error::NotFinite { index, what: "t".into(), value: t });
        }
        if self.skip_missing {
            return Ok(());
        }
        if let Some(k) = z.iter().position(|v| !v.is_finite()) {
            return Err(Error::NotFinite { index, what: self.columns[k].clone(), value: z[k] });
        }
        Ok(())
    }
}
