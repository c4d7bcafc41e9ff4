//! Gaussian message passing (seed eq. 13-23). Each sensor's evidence is a factor over the
//! joints it depends on only: its unscented transform runs over the marginal of those joints,
//! and its message, a Gaussian factor over them, is multiplied into the joint belief, from
//! which the joints below receive it through their correlation (seed-notes, S2S1 step 5-6).
//!
//! A message is kept in factored information form: the pseudo measurement y = H x_A + e with
//! e ~ N(0, R) over the sensor's states A, whose canonical form is I = H^T R^-1 H,
//! i = H^T R^-1 y (seed eq. 26-27 as corrected in seed-notes). The belief stays in moment form:
//! by the matrix inversion lemma, multiplying a message into it is an update of the reading's
//! dimension, where adding canonical forms would need two conversions of the whole state per
//! step. Both give the same belief (tested).

use super::heading::{self, HeadingAxes};
use super::{gating, FilterParams, Reapply, Schedule};
use crate::error::Result;
use crate::gaussian::{symmetrize, Conditioner, Moment};
use crate::linalg::{gemv, mul_add_rows, tr_mul, Factors};
use crate::measurement::{angles_first, block_indices, MeasurementModel, CHANNEL_DIM};
use crate::unscented::Unscented;
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// A sensor's message in factored form: y = H x_A + e, e ~ N(0, R).
#[derive(Debug, Clone)]
pub struct Message {
    /// H^T (a x m).
    pub h_t: DMatrix<f64>,
    /// R (m x m).
    pub noise: DMatrix<f64>,
    /// y (m).
    pub y: DVector<f64>,
}

impl Message {
    fn zeros(a: usize, m: usize) -> Self {
        Message { h_t: DMatrix::zeros(a, m), noise: DMatrix::zeros(m, m), y: DVector::zeros(m) }
    }

    /// Multiplies the message into `belief` (moment form) over the state indices `at`, given
    /// as their [`runs`]: the Kalman update with the pseudo measurement, C = P[:, A] H^T,
    /// S = R + H P_AA H^T, nu = y - H mu_A, which is the canonical product by the matrix
    /// inversion lemma. `cross`, `s` and `nu` are storage (n x m, m x m, m).
    pub fn multiply_into(
        &self,
        belief: &mut Moment,
        at: &[Run],
        conditioner: &mut Conditioner,
        cross: &mut DMatrix<f64>,
        s: &mut DMatrix<f64>,
        nu: &mut DVector<f64>,
    ) -> Result<()> {
        couple(&belief.cov, at, &self.h_t, cross);
        let n = belief.dim();
        // S = R + H C_A and nu = y - H mu_A, each entry a dot product of a column of H^T with
        // the entries at A of a column of C or of the mean.
        for c in 0..s.ncols() {
            let cross_c = &cross.as_slice()[c * n..(c + 1) * n];
            for r in 0..s.nrows() {
                s[(r, c)] = self.noise[(r, c)] + dot_at(self.h_t.column(r).as_slice(), cross_c, at);
            }
        }
        symmetrize(s);
        for r in 0..nu.len() {
            nu[r] = self.y[r] - dot_at(self.h_t.column(r).as_slice(), belief.mean.as_slice(), at);
        }
        conditioner.condition(belief, cross, s, nu)
    }
}

/// A run of consecutive state indices among a sensor's: `len` states from `state` in the whole
/// state, from `local` in the sensor's own. A serial chain's sensor depends on one run of
/// joints from the root; on a tree a sensor's joints are a few runs (the branches from the
/// root to it), then its bias and the base, so its columns of the covariance are read a run at
/// a time, as slices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    state: usize,
    local: usize,
    len: usize,
}

/// The runs of the ascending state indices `at`.
pub fn runs(at: &[usize]) -> Vec<Run> {
    let mut out: Vec<Run> = Vec::new();
    for (local, &state) in at.iter().enumerate() {
        match out.last_mut() {
            Some(run) if run.state + run.len == state => run.len += 1,
            _ => out.push(Run { state, local, len: 1 }),
        }
    }
    out
}

/// sum_a h[a] v[at[a]].
fn dot_at(h: &[f64], v: &[f64], at: &[Run]) -> f64 {
    at.iter()
        .map(|run| {
            let (h, v) = (&h[run.local..run.local + run.len], &v[run.state..run.state + run.len]);
            h.iter().zip(v).map(|(a, b)| a * b).sum::<f64>()
        })
        .sum()
}

/// C = P[:, A] H^T (n x m): how each state covaries with the reading under the message. The
/// columns of P in a run are consecutive: one product of them with H's columns per run.
fn couple(cov: &DMatrix<f64>, at: &[Run], h_t: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    out.fill(0.0);
    let n = cov.nrows();
    add_runs(cov, at, h_t, 0..n, out);
}

/// The rows of C = P[:, A] H^T at the states `outside` A (see [`couple`]), each a run of
/// consecutive states; the other rows are left as they are.
fn couple_outside(
    cov: &DMatrix<f64>,
    at: &[Run],
    outside: &[Range<usize>],
    h_t: &DMatrix<f64>,
    out: &mut DMatrix<f64>,
) {
    let n = cov.nrows();
    for rows in outside {
        for column in out.as_mut_slice().chunks_exact_mut(n) {
            column[rows.clone()].fill(0.0);
        }
        add_runs(cov, at, h_t, rows.clone(), out);
    }
}

/// out[rows, :] += P[rows, A] H^T, a run of A's states at a time, in order.
fn add_runs(cov: &DMatrix<f64>, at: &[Run], h_t: &DMatrix<f64>, rows: Range<usize>, out: &mut DMatrix<f64>) {
    let n = cov.nrows();
    for run in at {
        let factors = Factors {
            a: cov.as_slice(),
            n,
            first: run.state * n,
            len: run.len,
            x: h_t.as_slice(),
            stride: h_t.nrows(),
            offset: run.local,
        };
        mul_add_rows(out.as_mut_slice(), &factors, rows.clone(), h_t.ncols(), 1.0);
    }
}

/// The runs of states in 0..n that are not in the ascending `at`.
fn complement(at: &[usize], n: usize) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for &i in at.iter().chain(std::iter::once(&n)) {
        if i > start {
            out.push(start..i);
        }
        start = i + 1;
    }
    out
}

/// Storage for the messages of one sensor: everything sized by its states and its reading.
#[derive(Debug, Clone)]
struct SensorWorkspace {
    /// State indices of the blocks the sensor depends on.
    at: Vec<usize>,
    /// The same, as runs.
    runs: Vec<Run>,
    /// The states the sensor does not depend on, as runs and one by one (the regression
    /// below walks them per column of P and of C, where a list is cheaper than the runs).
    outside: Vec<Range<usize>>,
    outside_states: Vec<usize>,
    /// Storage of P_OA P_AA^-1 (k x a, factor order) for a sensor with no more states outside
    /// its own (k) than reading rows: reaching them by that regression then costs less than
    /// forming H.
    outside_gain: Option<DMatrix<f64>>,
    /// Storage of a column of P_xz in factor order (a) and of its regression (k).
    outside_scratch: (Vec<f64>, Vec<f64>),
    /// Whether those are all the states: then no state covaries with the reading other than
    /// through the transform's own cross-covariance.
    covers_all: bool,
    ut: Unscented,
    message: Message,
    innovation: DVector<f64>,
    innovation_cov: DMatrix<f64>,
    /// Cross-covariance of the whole state with the reading (n x m).
    cross: DMatrix<f64>,
    conditioner: Conditioner,
}

impl SensorWorkspace {
    /// Multiplies the sensor's stored message into `belief`.
    fn multiply_message_into(&mut self, belief: &mut Moment) -> Result<()> {
        let storage = (&mut self.cross, &mut self.innovation_cov, &mut self.innovation);
        self.message.multiply_into(belief, &self.runs, &mut self.conditioner, storage.0, storage.1, storage.2)
    }
}

/// Preallocated storage of one message-passing update.
#[derive(Debug, Clone)]
pub struct MessageWorkspace<S> {
    schedule: Schedule,
    sensors: Vec<SensorWorkspace>,
    scratch: S,
    /// The belief before the first message of the step: where the messages of a schedule that
    /// sends each sensor once are linearized, and what a replaced message's belief is rebuilt
    /// from.
    prior: Moment,
    /// Whether each message is linearized at the belief as it stands (else at the prior):
    /// for a schedule that sends a sensor again, and on a chain whose base does not move.
    as_it_stands: bool,
    /// Sensors whose message is in the belief, in the order they were first sent.
    sent: Vec<usize>,
}

impl<S: Default> MessageWorkspace<S> {
    pub fn new(model: &impl MeasurementModel, params: &FilterParams, schedule: Schedule) -> Result<Self> {
        let n = 3 * model.n_blocks();
        let sensors = (0..model.n_sensors())
            .map(|s| {
                let at = block_indices(model.depends_on(s));
                let (a, m) = (at.len(), model.sensor_dim(s));
                let outside = complement(&at, n);
                Ok(SensorWorkspace {
                    covers_all: a == n,
                    runs: runs(&at),
                    outside_states: outside.iter().cloned().flatten().collect(),
                    outside,
                    outside_gain: (a < n && n - a <= m).then(|| DMatrix::zeros(n - a, a)),
                    outside_scratch: (vec![0.0; a], vec![0.0; n - a]),
                    at,
                    ut: Unscented::new(a, m, &params.ut, &angles_first(model.depends_on(s), model.n_joints()))?,
                    message: Message::zeros(a, m),
                    innovation: DVector::zeros(m),
                    innovation_cov: DMatrix::zeros(m, m),
                    cross: DMatrix::zeros(n, m),
                    conditioner: Conditioner::new(n, m),
                })
            })
            .collect::<Result<_>>()?;
        let sent = Vec::with_capacity(model.n_sensors());
        let resends = (1..schedule.sensors.len()).any(|k| schedule.sensors[..k].contains(&schedule.sensors[k]));
        let as_it_stands = resends || model.base_blocks() == 0;
        Ok(MessageWorkspace { schedule, sensors, scratch: S::default(), prior: Moment::zeros(n), as_it_stands, sent })
    }
}

/// Linearizes sensor `s` at the marginal of `belief` over its states; writes its message
/// into `ws.message` if `keep` (it is needed again when a message is replaced), and
/// multiplies it into `belief` if `multiply`, reusing the transform's moments (S = P_zz + R,
/// C from P_xz) rather than those of the stored form. Channels that are missing or fail the
/// gate are left out and flagged in `rejected`; `headings` holds the sensor's channels read as
/// headings (none, or one entry per channel).
#[allow(clippy::too_many_arguments)]
fn send<M: MeasurementModel>(
    model: &M,
    params: &FilterParams,
    s: usize,
    ws: &mut SensorWorkspace,
    scratch: &mut M::Scratch,
    belief: &mut Moment,
    z: &[f64],
    warming_up: bool,
    rejected: &mut [bool],
    headings: &[Option<HeadingAxes>],
    keep: bool,
    multiply: bool,
) -> Result<()> {
    ws.ut.transform_marginal(&belief.mean, &belief.cov, &ws.at, |x, out| {
        model.predict(s, x, out, scratch);
        heading::predict(headings, out);
    })?;
    gating::innovation(
        params.gating.as_ref(),
        warming_up,
        &mut ws.ut.out,
        params.measurement_std[s].iter(),
        (0..rejected.len()).map(|c| model.channel_kind(s, c)),
        headings,
        z,
        &mut ws.innovation,
        &mut ws.innovation_cov,
        rejected,
    );
    let message = &mut ws.message;
    // H is needed to form the message, to reach states outside the sensor's (where they are
    // no more than the reading's rows, a regression on the sensor's states does that for less),
    // and for the innovation covariance without the linearization error; a sensor over all
    // states that sends once, with it, needs only the transform's moments.
    let formed_h = keep || !params.linearization_error || (!ws.covers_all && ws.outside_gain.is_none());
    if formed_h {
        // The transform fits H to its own moments, which still hold the channels left out.
        ws.ut.linearization(&mut message.h_t);
        gating::decouple_rejected(&mut message.h_t, rejected);
    }
    let predicted = &ws.ut.out;
    if keep || !params.linearization_error {
        // H P_AA H^T = P_xz^T H^T: the part of the reading's spread the affine fit explains.
        tr_mul(&mut message.noise, &predicted.cross, &message.h_t);
        symmetrize(&mut message.noise);
        if params.linearization_error {
            // R = R_sensor + (P_zz - H P_AA H^T) = S - H P_AA H^T: what the affine fit leaves
            // unexplained counts as noise, and one message equals the UKF update for this
            // sensor.
            message.noise.iter_mut().zip(ws.innovation_cov.iter()).for_each(|(r, s)| *r = s - *r);
        } else {
            // The unscented information filter of seed eq. 26-27 (Lee 2008): R = R_sensor, so
            // S = R_sensor + H P_AA H^T. A channel left out has zero rows in H, so its block
            // of S stays decoupled from the others and its innovation zero.
            ws.innovation_cov.copy_from(&message.noise);
            message.noise.fill(0.0);
            for (k, v) in heading::noise_stds(params.measurement_std[s].iter(), headings).enumerate() {
                message.noise[(k, k)] = v * v;
                ws.innovation_cov[(k, k)] += v * v;
            }
        }
        // y = nu + H mu_A: the reading as a linear measurement of the states.
        message.y.copy_from(&ws.innovation);
        for (r, y) in message.y.iter_mut().enumerate() {
            *y += dot_at(message.h_t.column(r).as_slice(), belief.mean.as_slice(), &ws.runs);
        }
    }
    if !multiply {
        return Ok(());
    }
    if ws.covers_all {
        ws.cross.copy_from(&predicted.cross);
    } else {
        // At the sensor's own states C = P_AA H^T = P_xz, since H^T = P_AA^-1 P_xz (with the
        // left-out channels' columns zero in both); only the other states need more.
        let (n, a) = (belief.dim(), ws.at.len());
        for (to, from) in ws.cross.as_mut_slice().chunks_exact_mut(n).zip(predicted.cross.as_slice().chunks_exact(a)) {
            ws.at.iter().zip(from).for_each(|(&i, v)| to[i] = *v);
        }
        match (&mut ws.outside_gain, formed_h) {
            // C_O = P_OA H^T = P_OA P_AA^-1 P_xz: the regression of the other states on the
            // sensor's, solved with the transform's factor of P_AA.
            (Some(gain), false) => {
                // = (P_OA L^-T)(L^-1 P_xz), L the transform's factor of P_AA, whose second
                // factor the transform has.
                let order = ws.ut.order();
                for (b, &local) in order.iter().enumerate() {
                    let column = &belief.cov.as_slice()[ws.at[local] * n..(ws.at[local] + 1) * n];
                    gain.column_mut(b).iter_mut().zip(&ws.outside_states).for_each(|(g, &o)| *g = column[o]);
                }
                ws.ut.whiten_rows(gain);
                let (whitened, scale) = ws.ut.whitened_cross();
                let m = whitened.nrows();
                let (k, (row, regressed)) = (ws.outside_states.len(), &mut ws.outside_scratch);
                for (c, to) in ws.cross.as_mut_slice().chunks_exact_mut(n).enumerate() {
                    regressed.fill(0.0);
                    if !rejected[c / CHANNEL_DIM] {
                        row.iter_mut().enumerate().for_each(|(b, x)| *x = scale * whitened.as_slice()[b * m + c]);
                        gemv(regressed, gain.as_slice(), 0, k, row, 1.0);
                    }
                    ws.outside_states.iter().zip(regressed.iter()).for_each(|(&o, v)| to[o] = *v);
                }
            }
            _ => couple_outside(&belief.cov, &ws.runs, &ws.outside, &message.h_t, &mut ws.cross),
        }
    }
    ws.conditioner.condition(belief, &ws.cross, &ws.innovation_cov, &mut ws.innovation)
}

/// Updates `state` in place with the reading `z` by passing the messages of the schedule.
///
/// On a free base, a schedule that sends each sensor once (`s2s1`) linearizes every message at the
/// step's prior, as the UKF linearizes every reading, and multiplies each into the belief as it
/// stands. Linearized instead at the belief the messages before it have moved, the messages see a
/// direction that no reading of the step can tell, each at a different point: on a carried body, a
/// tilt of the whole body against a common acceleration of its base (about the field's axis, which
/// magnetometers do not see). Each message leaves that direction open where it was linearized, the
/// next closes part of it elsewhere, and together they are sure of what none of them measured: on
/// `full-body` the pelvis locked some 10 degrees off for seconds with a reported spread of a
/// degree. At one point for all, the direction stays open until the motion tells. Where the base
/// does not move there is no such direction, and each message is linearized at the belief as it
/// stands, refined by those before it: on arm5 that converges from a start farther off
/// (docs/history.md, "full-body"). So is each message of a schedule that sends a sensor again
/// (`s2s1s2`), which is there to linearize at the refined belief. For a linear model the point does
/// not matter: the belief is the Kalman filter's either way.
///
/// `headings` holds the channels read as headings (none, or one entry per channel).
#[allow(clippy::too_many_arguments)]
pub fn update<M: MeasurementModel>(
    model: &M,
    params: &FilterParams,
    ws: &mut MessageWorkspace<M::Scratch>,
    state: &mut Moment,
    z: &[f64],
    warming_up: bool,
    rejected: &mut [bool],
    headings: &[Option<HeadingAxes>],
) -> Result<()> {
    rejected.fill(false);
    ws.sent.clear();
    let replacing = ws.schedule.reapply == Reapply::Replace;
    if replacing || !ws.as_it_stands {
        ws.prior.mean.copy_from(&state.mean);
        ws.prior.cov.copy_from(&state.cov);
    }
    for &s in &ws.schedule.sensors {
        let offset = model.measurement_offset(s);
        let dim = model.sensor_dim(s);
        let own = offset / CHANNEL_DIM..(offset + dim) / CHANNEL_DIM;
        let headed = headings.get(own.clone()).unwrap_or(&[]);
        let channels = &mut rejected[own];
        let resent = ws.sent.contains(&s);
        let replace = replacing && resent;
        let sw = &mut ws.sensors[s];
        let reading = &z[offset..offset + dim];
        if ws.as_it_stands || ws.sent.is_empty() {
            // Linearized at the belief as it stands (the prior, for the first message): the
            // transform's own moments update it.
            let (keep, multiply) = (replacing, !replace);
            send(model, params, s, sw, &mut ws.scratch, state, reading, warming_up, channels, headed, keep, multiply)?;
        } else {
            let prior = &mut ws.prior;
            send(model, params, s, sw, &mut ws.scratch, prior, reading, warming_up, channels, headed, true, false)?;
            sw.multiply_message_into(state)?;
        }
        if !resent {
            ws.sent.push(s);
        }
        if replace {
            // The belief is rebuilt from the step's prior with every sensor's latest message,
            // so the replaced one no longer counts.
            state.mean.copy_from(&ws.prior.mean);
            state.cov.copy_from(&ws.prior.cov);
            for &k in ws.sent.iter().filter(|&&k| k != s).chain(std::iter::once(&s)) {
                ws.sensors[k].multiply_message_into(state)?;
            }
        }
    }
    Ok(())
}
