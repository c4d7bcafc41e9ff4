//! Magnetometers read as headings. Near a body the local field is seldom the earth's: iron in
//! the room and on the body turns it by tens of degrees from sensor to sensor and changes its
//! dip and strength. Read as a vector, every such error tilts the chain as well as turning it.
//! Read as a heading, as VQF and qmt do, a magnetometer tells one angle: the heading of its
//! reading, seen through the predicted posture, from the heading of the sensor's own
//! reference. The estimators compare it with the same angle of the predicted reading, from the
//! heading of the model's field ([`HeadingAxes`]), with the noise of an angle, the channel's
//! noise over the reference's horizontal strength. The measured dip and strength never enter
//! the update, and a reading whose dip or strength is implausible for its reference is taken
//! for a disturbance and left out.
//!
//! The angle is one measurement, not three: a 3-axis noise on a reading rebuilt at the
//! predicted inclination would observe the two directions no heading measures as equal to the
//! prediction, at the magnetometer's precision, and the covariance would shrink by what was
//! never measured. The channel keeps its three rows, as every channel does, with the angle in
//! the first and a constant zero, read and predicted, in the other two: they carry nothing,
//! their innovation and their covariance with the state being exactly zero, so the update is
//! exactly the scalar one without a measurement model of another shape.
//!
//! Each sensor's reference is the field its magnetometer read in the start window, turned into
//! the base frame by the starting posture: sensors in different local fields each keep their
//! own, and a field of unknown dip needs no model value. A field that stays other than the
//! reference (a new room, or a reference measured at a start whose tilt was wrong) becomes the
//! reference once the refused readings have agreed on it for [`NEW_FIELD_TIME`], as VQF's
//! new-field candidate does; a magnet passed by, or one that the segment carries past, shows
//! no field that stays.

use crate::estimators::chi_square;
use crate::gaussian::Moment;
use crate::kinematics::{Chain, Channel};
use crate::measurement::{MeasurementModel, CHANNEL_DIM};
use nalgebra::{DVector, Matrix3, Vector3};

/// A channel read as a heading, for the estimators: the heading of a predicted reading `h`
/// (sensor frame) is atan2(sine . h, cosine . h), and the reading's has the standard deviation
/// `std` [rad]. `sine` and `cosine` are the model field's horizontal part turned a quarter
/// about the vertical and as it is, taken into the sensor frame at the predicted posture: the
/// angle is that of the predicted reading seen through the predicted posture, from the
/// model field's heading, as the one read is the reading's from the sensor's reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingAxes {
    pub sine: Vector3<f64>,
    pub cosine: Vector3<f64>,
    pub std: f64,
}

impl HeadingAxes {
    fn angle(&self, h: &Vector3<f64>) -> f64 {
        self.sine.dot(h).atan2(self.cosine.dot(h))
    }
}

/// Writes into the predicted readings `out` of the channels `headings` holds (one per
/// channel, in order, or none), in place of each heading's reading, its angle and two zeros.
pub fn predict(headings: &[Option<HeadingAxes>], out: &mut [f64]) {
    for (rows, axes) in out.chunks_exact_mut(CHANNEL_DIM).zip(headings) {
        if let Some(axes) = axes {
            let angle = axes.angle(&Vector3::from_column_slice(rows));
            rows.copy_from_slice(&[angle, 0.0, 0.0]);
        }
    }
}

/// The noise standard deviations `stds` of the rows of the channels `headings` holds, with a
/// heading's angle taking its own. The zero rows keep the channel's: with no innovation and
/// no covariance with the state, any positive noise leaves the update as it is.
pub fn noise_stds<'a>(
    stds: impl Iterator<Item = &'a f64> + 'a,
    headings: &'a [Option<HeadingAxes>],
) -> impl Iterator<Item = f64> + 'a {
    stds.enumerate().map(|(k, v)| match headings.get(k / CHANNEL_DIM) {
        Some(Some(axes)) if k % CHANNEL_DIM == 0 => axes.std,
        _ => *v,
    })
}

/// A sensor's magnetometer: its first row in the stacked reading and its noise standard
/// deviation. Its [`FieldReference`] changes per sample and is kept by the caller.
#[derive(Debug, Clone)]
struct Magnetometer {
    sensor: usize,
    row: usize,
    std: f64,
}

/// What changes of a magnetometer from one sample to the next: its reference field, the
/// variance of that reference's heading, and the field its refused readings agree on. The
/// caller keeps one per magnetometer ([`MagnetometerHeading::fresh`]) and hands them to every
/// call, so a tracker's state holds them with the rest of what it carries over.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FieldReference {
    /// The reference field (base frame), once measured.
    pub field: Option<[f64; 3]>,
    /// The variance of the reference's heading [rad^2]; none in a state saved before they
    /// were kept, which [`MagnetometerHeading::restore`] counts as measured by one reading.
    pub variance: Option<f64>,
    pub candidate: Option<FieldCandidate>,
}

/// The field a magnetometer's refused readings agree on, seen through the tracked posture
/// (base frame): their mean, how many, and for how long they have agreed [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldCandidate {
    pub field: [f64; 3],
    pub count: u64,
    pub duration: f64,
}

/// How long the refused readings of a magnetometer must agree on one field, in strength and
/// dip, before it becomes the reference [s]: VQF's `magNewTime`. Long against a magnet or a
/// tool passing by, short against a session in another room.
pub const NEW_FIELD_TIME: f64 = 20.0;

#[derive(Debug, Clone)]
pub struct MagnetometerHeading {
    magnetometers: Vec<Magnetometer>,
    /// Up in the base frame.
    up: Vector3<f64>,
    /// Threshold of the squared, noise-normalized errors of a reading's strength and dip (a
    /// chi-square quantile with 2 degrees of freedom).
    threshold: f64,
    /// Time constant with which a reference follows its magnetometer's heading [s].
    time_constant: f64,
    angles: Vec<f64>,
    frames: Vec<Matrix3<f64>>,
    /// Per channel of the chain, how the last sample's reading is read as a heading.
    axes: Vec<Option<HeadingAxes>>,
}

/// Default time constant with which a reference field follows its magnetometer [s]: long
/// against the seconds a gyroscope-only heading stays good, short against a recording. Chosen
/// on two seeds of simulated arm5 recordings with per-sensor fields (3 s to infinity tried)
/// and checked on three others (`benchmarks/magnetometer.py`).
pub const DEFAULT_FIELD_TIME_CONSTANT: f64 = 10.0;

/// Time from the first sample before the disturbance test starts [s], when no gate sets one:
/// while the posture is still settling, the dip seen through it is off too.
pub const HEADING_WARMUP: f64 = 1.0;

/// Probability with which a reading of the reference field, with the channel's noise, passes
/// the disturbance test.
pub const DISTURBANCE_PROBABILITY: f64 = 0.9999;

impl MagnetometerHeading {
    /// For the magnetometers of `chain`, with the measurement noise `noise` per sensor
    /// (`FilterParams::measurement_std`).
    pub fn new(chain: &Chain, noise: &[DVector<f64>], time_constant: f64) -> Self {
        let magnetometers = chain
            .sensors
            .iter()
            .enumerate()
            .filter_map(|(s, sensor)| {
                let c = sensor.channels.iter().position(|c| *c == Channel::Mag)?;
                Some(Magnetometer {
                    sensor: s,
                    row: chain.measurement_offset(s) + CHANNEL_DIM * c,
                    std: noise[s][CHANNEL_DIM * c],
                })
            })
            .collect();
        MagnetometerHeading {
            magnetometers,
            up: -chain.gravity_base.normalize(),
            threshold: chi_square::even_quantile(2, DISTURBANCE_PROBABILITY),
            time_constant,
            angles: Vec::with_capacity(chain.n_joints()),
            frames: Vec::with_capacity(chain.n_joints() + 1),
            axes: vec![None; chain.measurement_dim() / CHANNEL_DIM],
        }
    }

    /// The reference of every magnetometer, into `fields`: its mean reading over the `count`
    /// rows of `z` (row-major, model order) turned into the base frame at the posture `q`
    /// (angles only). A magnetometer without a finite reading there takes the model's field. The reference's
    /// heading is as uncertain as the mean of the readings' headings: the channel's noise over
    /// the reference's horizontal strength, squared, over the readings averaged (one for the
    /// model's field, which the site's need not be).
    pub fn set_references(&mut self, fields: &mut [FieldReference], chain: &Chain, q: &[f64], z: &[f64], count: usize) {
        let m = chain.measurement_dim();
        chain.frame_orientations(q, &mut self.frames);
        for (mag, state) in self.magnetometers.iter().zip(fields) {
            let mut sum = Vector3::zeros();
            let mut seen = 0;
            for row in z.chunks_exact(m).take(count) {
                let v = Vector3::from_column_slice(&row[mag.row..mag.row + CHANNEL_DIM]);
                if v.iter().all(|x| x.is_finite()) {
                    sum += v;
                    seen += 1;
                }
            }
            let base_from_sensor = base_from_sensor(&self.frames, chain, mag.sensor);
            let reference = if seen > 0 { base_from_sensor * (sum / seen as f64) } else { chain.field_base };
            *state = FieldReference {
                field: Some(reference.into()),
                variance: Some(reading_variance(mag.std, &reference, &self.up) / seen.max(1) as f64),
                candidate: None,
            };
        }
    }

    /// One [`FieldReference`] per magnetometer, in sensor order, none measured yet.
    pub fn fresh(&self) -> Vec<FieldReference> {
        vec![FieldReference::default(); self.magnetometers.len()]
    }

    /// The sensors whose magnetometer has a reference in `fields`, each with its reference
    /// heading's variance [rad^2].
    pub fn sensor_variances(&self, fields: &[FieldReference]) -> Vec<(usize, f64)> {
        self.magnetometers.iter().zip(fields).filter_map(|(m, f)| Some((m.sensor, f.variance?))).collect()
    }

    /// Takes `fields` from a run made alike: refuses them unless there is one per
    /// magnetometer, and counts a reference without a variance (a state saved before they
    /// were kept) as measured by one reading.
    pub fn restore(&self, fields: &mut [FieldReference]) -> crate::error::Result<()> {
        let count = self.magnetometers.len();
        if fields.len() != count {
            return Err(crate::error::Error::Input(format!(
                "field references: {} given for {count} magnetometers",
                fields.len()
            )));
        }
        for (mag, state) in self.magnetometers.iter().zip(fields) {
            if let (Some(field), None) = (state.field, state.variance) {
                state.variance = Some(reading_variance(mag.std, &Vector3::from(field), &self.up));
            }
        }
        Ok(())
    }

    /// The frames' orientations at the joint angles of `mean` (per-joint blocks).
    fn turn_frames(&mut self, chain: &Chain, mean: &DVector<f64>) {
        self.angles.clear();
        self.angles.extend((0..chain.n_joints()).map(|j| mean[3 * j]));
        chain.frame_orientations(&self.angles, &mut self.frames);
    }

    /// The reference field of sensor `s`'s magnetometer in `fields` (base frame), once measured.
    pub fn reference(&self, fields: &[FieldReference], s: usize) -> Option<Vector3<f64>> {
        let k = self.magnetometers.iter().position(|m| m.sensor == s)?;
        fields[k].field.map(Vector3::from)
    }

    /// Writes into `out` the readings `z` with every magnetometer's replaced by its heading
    /// at the posture of `state`'s mean (per-joint blocks) and two zeros, or by NaN where the
    /// reading is missing, its heading undefined (a field along the vertical), or, unless
    /// `warming_up`, its strength or dip implausible for its reference and the posture's
    /// spread; [`Self::axes`] then tells the estimators how to predict them.
    pub fn readings(
        &mut self,
        fields: &[FieldReference],
        chain: &Chain,
        state: &Moment,
        z: &[f64],
        out: &mut [f64],
        warming_up: bool,
    ) {
        out.copy_from_slice(z);
        self.turn_frames(chain, &state.mean);
        for (mag, field) in self.magnetometers.iter().zip(fields) {
            let rows = mag.row..mag.row + CHANNEL_DIM;
            self.axes[mag.row / CHANNEL_DIM] = None;
            let Some(reference) = field.field.map(Vector3::from) else { continue };
            let reading = Vector3::from_column_slice(&z[rows.clone()]);
            let base_from_sensor = base_from_sensor(&self.frames, chain, mag.sensor);
            let heading =
                heading_reading(&base_from_sensor, &reading, &reference, &chain.field_base, &self.up, mag.std)
                    .filter(|_| warming_up || !self.disturbed(chain, state, mag, &reading, &reference));
            match heading {
                Some((angle, axes)) => {
                    out[rows].copy_from_slice(&[angle, 0.0, 0.0]);
                    self.axes[mag.row / CHANNEL_DIM] = Some(axes);
                }
                None => out[rows].fill(f64::NAN),
            }
        }
    }

    /// Per channel of the chain, how the estimators predict the last readings of
    /// [`Self::readings`]: a heading's axes, or none for a channel read as it is.
    pub fn axes(&self) -> &[Option<HeadingAxes>] {
        &self.axes
    }

    /// Moves each reference field towards the field its magnetometer's reading `z` shows at
    /// the posture of `mean` (after the update), in the base frame, by the fraction
    /// `dt / time_constant` of the difference: a reference measured at a start posture whose
    /// heading split between segments was wrong (an outstretched arm, where the field alone
    /// decides it), or whose inclination was a little off, comes right once the motion shows
    /// the geometry. Readings left out of the update (NaN in `used`, the readings used) leave
    /// their reference alone; those refused as disturbed (finite in `z`) gather into the
    /// magnetometer's [`FieldCandidate`], which replaces the reference once they have agreed
    /// on it for [`NEW_FIELD_TIME`]. Returns whether a reference was so replaced.
    pub fn follow(
        &mut self,
        fields: &mut [FieldReference],
        chain: &Chain,
        mean: &DVector<f64>,
        z: &[f64],
        used: &[f64],
        dt: f64,
    ) -> bool {
        let rate = (dt / self.time_constant).min(1.0);
        self.turn_frames(chain, mean);
        let mut replaced = false;
        for (mag, state) in self.magnetometers.iter().zip(fields) {
            let rows = mag.row..mag.row + CHANNEL_DIM;
            let Some(reference) = state.field.map(Vector3::from) else { continue };
            let finite = |v: &[f64]| v[rows.clone()].iter().all(|x| x.is_finite());
            if !finite(z) {
                continue;
            }
            let field =
                base_from_sensor(&self.frames, chain, mag.sensor) * Vector3::from_column_slice(&z[rows.clone()]);
            if finite(used) {
                state.field = Some((reference + rate * (field - reference)).into());
                state.candidate = None;
                continue;
            }
            let candidate = match state.candidate {
                Some(c) if !self.differs(&field, &Vector3::from(c.field), mag.std, 0.0) => {
                    let count = c.count + 1;
                    let mean = Vector3::from(c.field) + (field - Vector3::from(c.field)) / count as f64;
                    FieldCandidate { field: mean.into(), count, duration: c.duration + dt }
                }
                _ => FieldCandidate { field: field.into(), count: 1, duration: 0.0 },
            };
            let variance =
                reading_variance(mag.std, &Vector3::from(candidate.field), &self.up) / candidate.count as f64;
            if candidate.duration >= NEW_FIELD_TIME {
                *state = FieldReference { field: Some(candidate.field), variance: Some(variance), candidate: None };
                replaced = true;
            } else {
                state.candidate = Some(candidate);
            }
        }
        replaced
    }

    /// Whether the reading's strength or dip, seen through the posture of `state` (the frames
    /// turned to its mean), differs from the reference's by more than the reading's noise and
    /// the posture's uncertainty explain: a sensor's tilt, as uncertain as its joints make it,
    /// turns the dip seen through it by as much, and a test of the noise alone would refuse
    /// good readings while the posture is unsure, when they are needed most.
    fn disturbed(
        &self,
        chain: &Chain,
        state: &Moment,
        mag: &Magnetometer,
        reading: &Vector3<f64>,
        reference: &Vector3<f64>,
    ) -> bool {
        let seen = base_from_sensor(&self.frames, chain, mag.sensor) * reading;
        let horizontal = (seen - self.up * seen.dot(&self.up)).norm();
        // A joint turning by dq about its axis a turns the field seen by a x v dq, and its dip
        // by a . (v x up) / |v_h| dq.
        let ancestors = chain.frame_ancestors(chain.sensors[mag.sensor].frame);
        let across = seen.cross(&self.up) / horizontal;
        let slope = |j: usize| self.frames[chain.joints[j].parent].column(2).dot(&across);
        let tilt: f64 = if horizontal > 0.0 {
            ancestors
                .iter()
                .map(|&i| ancestors.iter().map(|&j| slope(i) * slope(j) * state.cov[(3 * i, 3 * j)]).sum::<f64>())
                .sum()
        } else {
            0.0
        };
        self.differs(&seen, reference, mag.std, tilt.max(0.0))
    }

    /// Whether `field`'s strength or dip (base frame) differs from `reference`'s by more than
    /// a reading's noise `std` and a variance `tilt` [rad^2] of the dip explain.
    fn differs(&self, field: &Vector3<f64>, reference: &Vector3<f64>, std: f64, tilt: f64) -> bool {
        let strength = (field.norm() - reference.norm()) / std;
        let dip = |v: &Vector3<f64>| (v.dot(&self.up) / v.norm()).clamp(-1.0, 1.0).asin();
        let dip = (dip(field) - dip(reference)) / ((std / reference.norm()).powi(2) + tilt).sqrt();
        strength * strength + dip * dip > self.threshold
    }
}

/// The variance [rad^2] of the heading of one reading of a magnetometer of noise `std` in the
/// field `reference` (base frame): the noise over the field's horizontal strength, squared.
fn reading_variance(std: f64, reference: &Vector3<f64>, up: &Vector3<f64>) -> f64 {
    (std / (reference - up * reference.dot(up)).norm()).powi(2)
}

/// Orientation of sensor `s` with its chain's frames turned to `frames`.
fn base_from_sensor(frames: &[Matrix3<f64>], chain: &Chain, s: usize) -> Matrix3<f64> {
    let sensor = &chain.sensors[s];
    frames[sensor.frame] * sensor.frame_from_sensor
}

/// The heading of the measured `reading` of a magnetometer turned by `base_from_sensor` from
/// that of the sensor's own `reference` (base frame), and the axes that give the same angle
/// of a predicted reading from the `model` field's heading (the field the measurement model
/// predicts), with the noise of the angle, `std` (the channel's) over the reference's
/// horizontal strength; None if a NaN is read or a field is too close to the vertical to have
/// a heading.
fn heading_reading(
    base_from_sensor: &Matrix3<f64>,
    reading: &Vector3<f64>,
    reference: &Vector3<f64>,
    model: &Vector3<f64>,
    up: &Vector3<f64>,
    std: f64,
) -> Option<(f64, HeadingAxes)> {
    let angle = heading_turn(&(base_from_sensor * reading), reference, up)?;
    heading_turn(model, model, up)?;
    let horizontal = model - up * model.dot(up);
    let axes = HeadingAxes {
        sine: base_from_sensor.tr_mul(&up.cross(&horizontal)),
        cosine: base_from_sensor.tr_mul(&horizontal),
        std: std / (reference - up * reference.dot(up)).norm(),
    };
    Some((angle, axes))
}

/// The angle about `up` from the heading of `reference` to that of `field` (both in the base
/// frame); None if either is too close to the vertical to have a heading, or is NaN.
fn heading_turn(field: &Vector3<f64>, reference: &Vector3<f64>, up: &Vector3<f64>) -> Option<f64> {
    let horizontal = |v: &Vector3<f64>| v - up * v.dot(up);
    let (seen, wanted) = (horizontal(field), horizontal(reference));
    // A field within about half a degree of the vertical has no usable heading.
    if !(seen.norm() > 1e-2 * field.norm() && wanted.norm() > 1e-2 * reference.norm()) {
        return None;
    }
    Some(wanted.cross(&seen).dot(up).atan2(wanted.dot(&seen)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    /// A reading whose dip is off by what the posture's tilt spread explains is no
    /// disturbance; the same reading seen through a posture known to a tenth of a degree is.
    #[test]
    fn the_disturbance_test_allows_for_the_postures_tilt() {
        let chain = crate::model::Model::builtin("arm5").unwrap().chain;
        let noise: Vec<DVector<f64>> =
            chain.sensors.iter().map(|s| DVector::from_element(CHANNEL_DIM * s.channels.len(), 0.01)).collect();
        let mut heading = MagnetometerHeading::new(&chain, &noise, 10.0);
        let n = chain.n_joints();
        let q = [0.3, 0.4, -0.2, 0.9, 0.1];
        let mut frames = Vec::new();
        chain.frame_orientations(&q, &mut frames);
        let m = chain.measurement_dim();
        let (magnetometers, up) = (heading.magnetometers.clone(), heading.up);
        let reading = |tilt: f64| {
            let mut z = vec![0.0; m];
            for mag in &magnetometers {
                let sensor = base_from_sensor(&frames, &chain, mag.sensor);
                // The field tipped about a horizontal axis across it: its dip changes.
                let across = up.cross(&chain.field_base).normalize();
                let field = Rotation3::from_axis_angle(&Unit::new_normalize(across), tilt) * chain.field_base;
                z[mag.row..mag.row + CHANNEL_DIM].copy_from_slice((sensor.tr_mul(&field)).as_slice());
            }
            z
        };
        let mut fields = heading.fresh();
        heading.set_references(&mut fields, &chain, &q, &reading(0.0), 1);
        let tipped = reading(3f64.to_radians());
        let mut out = vec![0.0; m];
        for (spread_deg, disturbed) in [(0.1, true), (5.0, false)] {
            let mut state = Moment::zeros(3 * n);
            for (j, &angle) in q.iter().enumerate() {
                state.mean[3 * j] = angle;
                state.cov[(3 * j, 3 * j)] = f64::to_radians(spread_deg).powi(2);
            }
            heading.readings(&fields, &chain, &state, &tipped, &mut out, false);
            for mag in &magnetometers {
                assert_eq!(out[mag.row].is_nan(), disturbed, "sensor {}, spread {spread_deg} deg", mag.sensor);
            }
        }
    }

    /// The angle read is the heading of the reading from the sensor's own reference, whatever
    /// the reading's dip and strength, and the axes give a predicted reading that heading from
    /// the model's field, in a field of another heading and dip, the same angle.
    #[test]
    fn a_heading_reading_takes_only_the_heading_of_the_measurement() {
        let up = Vector3::new(-1.0, 0.0, 0.0);
        let reference = Vector3::new(0.8, 0.6, 0.0);
        let sensor = Rotation3::from_euler_angles(0.3, -0.4, 1.1).into_inner();
        let about = |axis: Vector3<f64>, angle: f64| Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle);
        // The sensor's own field, 40 degrees from the model's in heading and of another dip.
        let model = about(up, -0.7) * about(up.cross(&reference), 0.2) * reference;
        let turned = about(up, 0.3) * reference;
        let predicted = sensor.tr_mul(&(about(up, 0.3) * model));
        // Tilted about the horizontal axis that does not change its heading, and stronger.
        let tilted = about(up.cross(&turned), 0.4) * turned * 1.5;
        for reading in [turned, tilted] {
            let (angle, axes) =
                heading_reading(&sensor, &sensor.tr_mul(&reading), &reference, &model, &up, 0.01).unwrap();
            assert!((angle - 0.3).abs() < 1e-12, "{angle}");
            assert!((axes.angle(&predicted) - 0.3).abs() < 1e-12, "{}", axes.angle(&predicted));
            // The reference's horizontal part is (0, 0.6, 0).
            assert!((axes.std - 0.01 / 0.6).abs() < 1e-15);
        }
        assert!(heading_reading(&sensor, &sensor.tr_mul(&up), &reference, &model, &up, 0.01).is_none());
    }
}
