//! Smoothed estimates from a tracker: each sample's estimate from the readings after it as
//! well, by the backward pass of [`crate::estimators::smoother`] over the moments the
//! tracker's forward pass keeps. Either each estimate is reported a fixed time after its
//! sample (fixed-lag smoothing, for live use), or all at the end of the recording, the forward
//! pass's moments then kept in segments that the backward pass recomputes from checkpoints.
//! `docs/estimators.md`, "Smoothing".

use crate::error::{Error, Result};
use crate::estimators::process::Blocks;
use crate::estimators::smoother::{BackStep, Backward, Interval, JerkEvidence, StepMoments};
use crate::gaussian::Moment;
use crate::kinematics::Chain;
use crate::layout::{wrap_angles, write_blocks_layout, write_csv_covariance, write_csv_layout};
use crate::turns::UnknownHeading;
use nalgebra::{DMatrix, DVector};
use std::collections::VecDeque;

/// How a tracker's estimates use the readings after their sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Smoothing {
    /// Each estimate uses the readings up to its sample: the filter.
    Off,
    /// Each estimate uses the readings up to `lag` seconds after its sample, and is reported
    /// at the first sample that far on (fixed-lag smoothing). The moments of the samples
    /// within the lag take at most `memory` bytes: a lag longer than that at the recording's
    /// rate is refused when its second sample comes.
    Lag { lag: f64, memory: f64 },
    /// Each estimate uses the whole recording and is reported at its end. The forward pass
    /// keeps the moments of up to `segment` samples; before that, the tracker's state at the
    /// first sample of each segment (a checkpoint) and the readings, from which the backward
    /// pass recomputes the earlier segments' moments, newest first.
    Whole { segment: usize },
}

/// Default memory for a whole recording's moments [bytes]: on arm5 with bias states, some
/// 26,000 samples (4 minutes at 100 Hz) are smoothed without recomputing; a longer recording
/// is recomputed segment by segment in the backward pass.
pub const DEFAULT_SMOOTH_MEMORY: f64 = 100e6;

impl Smoothing {
    /// Fixed-lag smoothing within the default memory.
    pub fn lag(lag: f64) -> Smoothing {
        Smoothing::Lag { lag, memory: DEFAULT_SMOOTH_MEMORY }
    }
}

/// Bytes a lag's window keeps per sample for a state of dimension `dim`: a segment's record
/// and the step's predicted covariance and smoothing gain.
pub fn lag_bytes(dim: usize) -> usize {
    record_bytes(dim) + 2 * dim * dim * std::mem::size_of::<f64>()
}

/// Bytes the forward pass keeps per sample of a segment for a state of dimension `dim`: the
/// filtered covariance and two means.
pub fn record_bytes(dim: usize) -> usize {
    (dim * dim + 2 * dim) * std::mem::size_of::<f64>()
}

/// The segment length whose moments take at most `bytes` for a state of dimension `dim`
/// (at least 2 samples).
pub fn segment_within(bytes: f64, dim: usize) -> usize {
    ((bytes / record_bytes(dim) as f64) as usize).max(2)
}

/// Estimates a smoothing tracker has reported, appended in sample order, in the layout of
/// [`crate::tracker::Outputs`]: `rows` rows of each wanted output.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ready {
    pub rows: usize,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Wanted when `Some`.
    pub cov: Option<Vec<f64>>,
    pub rejected: Option<Vec<bool>>,
    pub bias: Option<Vec<f64>>,
    /// A free base's means and standard deviations.
    pub base: Option<(Vec<f64>, Vec<f64>)>,
}

impl Ready {
    pub fn wanting(cov: bool, rejected: bool, bias: bool, base: bool) -> Self {
        Ready {
            cov: cov.then(Vec::new),
            rejected: rejected.then(Vec::new),
            bias: bias.then(Vec::new),
            base: base.then(Default::default),
            ..Ready::default()
        }
    }
}

/// What writing an estimate needs of the tracker.
pub(crate) struct Context<'a> {
    pub blocks: Blocks<'a>,
    pub chain: &'a Chain,
    /// How far ahead of its sample an estimate refers to [s] (latency compensation).
    pub latency: f64,
    pub biases: usize,
    /// Values per sample of a free base's state ([`crate::tracker::Tracker::base_dim`]).
    pub base_dim: usize,
    /// Channels of a sample's readings.
    pub channels: usize,
    /// What the reported spread adds of a heading no magnetometer sees.
    pub unknown_heading: Option<&'a UnknownHeading>,
}

/// What the backward pass over a whole recording needs of the forward pass (the tracker): its
/// state after a sample, to start a segment from, and a replay of the samples after it.
pub trait Replay: Clone {
    type State: Clone + std::fmt::Debug;
    fn export_state(&self) -> Result<Self::State>;
    fn import_state(&mut self, state: &Self::State) -> Result<()>;
    /// The filtered covariance a state holds, once a sample has been processed.
    fn covariance(state: Self::State) -> DMatrix<f64>;
    /// Processes sample `k` of `t`, `z`, keeping in `record` what the backward pass needs.
    fn process(&mut self, t: &[f64], z: &[f64], k: usize, record: Option<&mut StepMoments>) -> Result<()>;
}

/// Where a checkpointed segment starts: the tracker's state after its first sample, and what
/// else the backward pass needs of that sample. Its filtered covariance is the state's (the
/// wrap after the correction changes the mean only), so it is not kept twice.
#[derive(Debug, Clone)]
struct Checkpoint<S> {
    index: usize,
    state: S,
    t: f64,
    predicted_mean: DVector<f64>,
    filtered_mean: DVector<f64>,
    fresh: Vec<(usize, f64)>,
}

impl<S> Checkpoint<S> {
    fn new(index: usize, record: &StepMoments, state: S) -> Self {
        Checkpoint {
            index,
            state,
            t: record.t,
            predicted_mean: record.predicted_mean.clone(),
            filtered_mean: record.filtered.mean.clone(),
            fresh: record.fresh.clone(),
        }
    }

    fn record<R: Replay<State = S>>(self) -> StepMoments {
        let cov = R::covariance(self.state);
        StepMoments {
            t: self.t,
            predicted_mean: self.predicted_mean,
            filtered: Moment::new(self.filtered_mean, cov),
            fresh: self.fresh,
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct Smoother<S> {
    mode: Smoothing,
    backward: Backward,
    /// The forward pass's moments from sample `first` on: a lag's window, a whole recording's
    /// current segment. Samples count from the smoother's start.
    records: VecDeque<StepMoments>,
    /// With a lag, the step from each record to the next.
    intervals: VecDeque<Interval>,
    first: usize,
    /// Samples recorded, and the first not yet reported.
    count: usize,
    reported: usize,
    /// Time and rejection flags of each sample from `reported` on.
    times: VecDeque<f64>,
    rejected: VecDeque<bool>,
    channels: usize,
    /// For a whole recording: every sample's readings, and each segment's checkpoint.
    readings: Vec<f64>,
    checkpoints: Vec<Checkpoint<S>>,
    /// The moments being reported: the smoothed one at a sample, and the one written.
    smoothed: Moment,
    written: Moment,
    /// What the last whole recording's smoothed trajectory says of the jerk densities.
    evidence: Option<JerkEvidence>,
}

impl<S> Smoother<S> {
    pub fn new(mode: Smoothing, dim: usize, channels: usize) -> Result<Self> {
        match mode {
            Smoothing::Lag { lag, .. } if !(lag.is_finite() && lag > 0.0) => {
                return Err(Error::Input(format!("the smoothing lag must be > 0 s (0: no smoothing), got {lag}")))
            }
            Smoothing::Lag { memory, .. } if !(memory.is_finite() && memory >= lag_bytes(dim) as f64) => {
                return Err(Error::Input(format!(
                    "a lag's window holds at least one sample, {} bytes for this state, got {memory} bytes",
                    lag_bytes(dim)
                )))
            }
            Smoothing::Whole { segment } if segment < 2 => {
                return Err(Error::Input(format!(
                    "a smoothing segment holds at least 2 samples, got {segment}; give it more memory"
                )))
            }
            _ => {}
        }
        Ok(Smoother {
            mode,
            backward: Backward::new(dim),
            records: VecDeque::new(),
            intervals: VecDeque::new(),
            first: 0,
            count: 0,
            reported: 0,
            times: VecDeque::new(),
            rejected: VecDeque::new(),
            channels,
            readings: Vec::new(),
            checkpoints: Vec::new(),
            smoothed: Moment::zeros(dim),
            written: Moment::zeros(dim),
            evidence: None,
        })
    }

    pub fn mode(&self) -> Smoothing {
        self.mode
    }

    /// Whether samples have been recorded that are not yet reported.
    pub fn pending(&self) -> bool {
        self.count > self.reported
    }

    /// Takes the moments of the sample just processed by `tracker` (its readings `z`, its
    /// channels' rejection flags), and reports what has become ready into `ready`.
    pub fn push(
        &mut self,
        tracker: &impl Replay<State = S>,
        context: &Context<'_>,
        record: StepMoments,
        z: &[f64],
        rejected: &[bool],
        ready: &mut Ready,
    ) -> Result<()> {
        let t = record.t;
        match self.mode {
            Smoothing::Off => unreachable!("a smoother is made for a smoothing mode"),
            Smoothing::Lag { lag, memory } => {
                self.check_lag_memory(lag, memory, t, record.filtered.dim())?;
                if let Some(last) = self.records.back() {
                    let mut interval = Interval::zeros(record.filtered.dim());
                    self.backward.interval(&context.blocks, last, &record, &mut interval)?;
                    self.intervals.push_back(interval);
                }
                self.record(record, rejected);
                let until = self.reported + self.times.iter().take_while(|&&tp| tp + lag <= t).count();
                self.report_window(context, until, ready)
            }
            Smoothing::Whole { segment } => {
                if self.count == 0 || self.count - self.first == segment {
                    self.records.clear();
                    self.first = self.count;
                    let state = tracker.export_state()?;
                    self.checkpoints.push(Checkpoint::new(self.count, &record, state));
                }
                self.readings.extend_from_slice(z);
                self.record(record, rejected);
                Ok(())
            }
        }
    }

    /// Refuses to hold one sample more in a lag's window than `memory` bytes take: a lag
    /// longer than the recording would otherwise keep all of it.
    fn check_lag_memory(&self, lag: f64, memory: f64, t: f64, dim: usize) -> Result<()> {
        let room = (memory / lag_bytes(dim) as f64).floor() as usize;
        let Some(&oldest) = self.times.front() else { return Ok(()) };
        if self.records.len() < room {
            return Ok(());
        }
        let rate = self.records.len() as f64 / (t - oldest);
        Err(Error::Input(format!(
            "a smoothing lag of {lag} s holds {room} samples at t = {t} s, the {:.0} MB its window may take; \
             at this recording's {rate:.4} Hz give a lag of at most {:.3} s, more memory for it, or smooth \
             the whole recording, whose memory stays bounded",
            memory / 1e6,
            room as f64 / rate
        )))
    }

    fn record(&mut self, record: StepMoments, rejected: &[bool]) {
        self.times.push_back(record.t);
        self.rejected.extend(rejected);
        self.records.push_back(record);
        self.count += 1;
    }

    /// Reports every sample not yet reported, and starts afresh. A whole recording's backward
    /// pass recomputes each earlier segment's moments with a copy of `tracker` resumed from
    /// the segment's checkpoint.
    pub fn finish<R: Replay<State = S>>(
        &mut self,
        tracker: &R,
        context: &Context<'_>,
        ready: &mut Ready,
    ) -> Result<()> {
        let outcome = match self.mode {
            Smoothing::Whole { .. } if self.pending() => self.report_whole(tracker, context, ready),
            _ => self.report_window(context, self.count, ready),
        };
        let mut fresh = Smoother::new(self.mode, self.smoothed.dim(), self.channels)?;
        fresh.evidence = self.evidence.take();
        *self = fresh;
        outcome
    }

    /// The jerk evidence of the last whole recording smoothed, if any.
    pub fn evidence(&self) -> Option<&JerkEvidence> {
        self.evidence.as_ref()
    }

    /// With a lag: reports the samples before `until` by the backward pass from the newest
    /// record over the window, and drops what no later estimate needs.
    fn report_window(&mut self, context: &Context<'_>, until: usize, ready: &mut Ready) -> Result<()> {
        if until == self.reported {
            return Ok(());
        }
        let Smoother { backward, records, intervals, times, rejected, smoothed, written, reported, .. } = self;
        let mut reporter = Reporter::new(context, *reported, until, times, rejected, ready);
        let newest = records.back().expect("a sample to report is recorded");
        let mut next_smoothed = newest.filtered.clone();
        reporter.beyond(newest, &next_smoothed, written);
        for i in (0..records.len() - 1).rev() {
            if reporter.done() {
                break;
            }
            let step = BackStep {
                interval: &intervals[i],
                from: &records[i],
                next: &records[i + 1],
                next_smoothed: &next_smoothed,
            };
            backward.smooth(&step, smoothed);
            reporter.within(backward, &step, smoothed, written)?;
            std::mem::swap(smoothed, &mut next_smoothed);
        }
        let done = until - self.first;
        self.records.drain(..done);
        self.intervals.drain(..done.min(self.intervals.len()));
        self.times.drain(..until - self.reported);
        self.rejected.drain(..(until - self.reported) * self.channels);
        self.first = until;
        self.reported = until;
        Ok(())
    }

    /// A whole recording's backward pass, segment by segment from the newest.
    fn report_whole<R: Replay<State = S>>(
        &mut self,
        tracker: &R,
        context: &Context<'_>,
        ready: &mut Ready,
    ) -> Result<()> {
        let dim = self.smoothed.dim();
        self.times.make_contiguous();
        let Smoother { backward, records, times, rejected, readings, checkpoints, smoothed, written, count, .. } = self;
        let mut reporter = Reporter::new(context, 0, *count, times, rejected, ready);
        let mut next = records.pop_back().expect("a sample to report is recorded");
        let mut next_index = *count - 1;
        let mut next_smoothed = next.filtered.clone();
        reporter.beyond(&next, &next_smoothed, written);
        let mut interval = Interval::zeros(dim);
        let mut evidence = JerkEvidence::new(context.chain.n_joints());
        // The newest segment's checkpoint is where its records, all here, start.
        checkpoints.pop();
        let mut replay: Option<R> = None;
        loop {
            while let Some(from) = records.pop_back() {
                backward.interval(&context.blocks, &from, &next, &mut interval)?;
                let step = BackStep { interval: &interval, from: &from, next: &next, next_smoothed: &next_smoothed };
                backward.smooth(&step, smoothed);
                evidence.add(&step, smoothed);
                reporter.within(backward, &step, smoothed, written)?;
                (next, next_index) = (from, next_index - 1);
                std::mem::swap(smoothed, &mut next_smoothed);
            }
            let Some(checkpoint) = checkpoints.pop() else { break };
            let replay = replay.get_or_insert_with(|| tracker.clone());
            replay.import_state(&checkpoint.state)?;
            let first = checkpoint.index;
            records.push_back(checkpoint.record::<R>());
            for k in first + 1..next_index {
                let mut record = StepMoments::zeros(dim);
                replay.process(times.as_slices().0, readings, k, Some(&mut record))?;
                records.push_back(record);
            }
        }
        self.evidence = Some(evidence);
        Ok(())
    }
}

/// Writes the estimates of samples [lowest, until) into rows of `ready` added for them, from
/// the newest down, as the backward pass reaches the step that holds each one's time.
struct Reporter<'a> {
    context: &'a Context<'a>,
    /// The sample of `times[0]` and of `rejected`'s first row.
    lowest: usize,
    /// One past the next sample to report.
    pointer: usize,
    first_row: usize,
    times: &'a VecDeque<f64>,
    rejected: &'a VecDeque<bool>,
    ready: &'a mut Ready,
}

impl<'a> Reporter<'a> {
    fn new(
        context: &'a Context<'a>,
        lowest: usize,
        until: usize,
        times: &'a VecDeque<f64>,
        rejected: &'a VecDeque<bool>,
        ready: &'a mut Ready,
    ) -> Self {
        let first_row = ready.rows;
        let rows = ready.rows + until - lowest;
        let (n3, b3) = (3 * context.chain.n_joints(), 3 * context.biases);
        ready.rows = rows;
        ready.mean.resize(rows * n3, 0.0);
        ready.std.resize(rows * n3, 0.0);
        if let Some(cov) = &mut ready.cov {
            cov.resize(rows * n3 * n3, 0.0);
        }
        if let Some(flags) = &mut ready.rejected {
            flags.resize(rows * context.channels, false);
        }
        if let Some(bias) = &mut ready.bias {
            bias.resize(rows * b3, 0.0);
        }
        if let Some((mean, std)) = &mut ready.base {
            mean.resize(rows * context.base_dim, 0.0);
            std.resize(rows * context.base_dim, 0.0);
        }
        Reporter { context, lowest, pointer: until, first_row, times, rejected, ready }
    }

    fn done(&self) -> bool {
        self.pointer == self.lowest
    }

    /// The time the next estimate to report refers to, if any.
    fn target(&self) -> Option<f64> {
        (!self.done()).then(|| self.times[self.pointer - 1 - self.lowest] + self.context.latency)
    }

    /// Reports the samples whose time is at or after the newest record's, predicted there
    /// from its smoothed moment (the filtered one).
    fn beyond(&mut self, newest: &StepMoments, smoothed: &Moment, written: &mut Moment) {
        while let Some(at) = self.target().filter(|&at| at >= newest.t) {
            written.clone_from(smoothed);
            self.context.blocks.predict_mean(&mut written.mean, at - newest.t);
            self.context.blocks.predict_covariance(&mut written.cov, at - newest.t);
            self.write(written);
        }
    }

    /// Reports the samples whose time lies in [step.from.t, step.next.t): the smoothed
    /// moment at the earlier sample itself, or between the two.
    fn within(
        &mut self,
        backward: &mut Backward,
        step: &BackStep<'_>,
        smoothed: &Moment,
        written: &mut Moment,
    ) -> Result<()> {
        while let Some(at) = self.target().filter(|&at| at >= step.from.t) {
            if at == step.from.t {
                written.clone_from(smoothed);
            } else {
                backward.interpolate(&self.context.blocks, step, at, written)?;
            }
            self.write(written);
        }
        Ok(())
    }

    /// Writes `estimate` as the next sample's row, its angles wrapped into their ranges.
    fn write(&mut self, estimate: &mut Moment) {
        self.pointer -= 1;
        let (row, sample) = (self.first_row + self.pointer - self.lowest, self.pointer - self.lowest);
        let (chain, ready, channels) = (self.context.chain, &mut *self.ready, self.context.channels);
        let (n, b3) = (chain.n_joints(), 3 * self.context.biases);
        let n3 = 3 * n;
        wrap_angles(chain, &mut estimate.mean);
        if let Some(unknown) = self.context.unknown_heading {
            unknown.widen(chain, estimate);
        }
        write_csv_layout(
            estimate,
            n,
            &mut ready.mean[row * n3..(row + 1) * n3],
            &mut ready.std[row * n3..(row + 1) * n3],
        );
        if let Some(cov) = &mut ready.cov {
            write_csv_covariance(estimate, n, &mut cov[row * n3 * n3..(row + 1) * n3 * n3]);
        }
        if let Some(bias) = &mut ready.bias {
            bias[row * b3..(row + 1) * b3].copy_from_slice(&estimate.mean.as_slice()[n3..n3 + b3]);
        }
        if let Some((mean, std)) = &mut ready.base {
            let (dim, first) = (self.context.base_dim, n + self.context.biases);
            let rows = row * dim..(row + 1) * dim;
            write_blocks_layout(estimate, first..first + dim / 3, &mut mean[rows.clone()], &mut std[rows]);
        }
        if let Some(flags) = &mut ready.rejected {
            let (from, to) = (sample * channels, (sample + 1) * channels);
            for (flag, &was) in
                flags[row * channels..(row + 1) * channels].iter_mut().zip(self.rejected.range(from..to))
            {
                *flag = was;
            }
        }
    }
}
