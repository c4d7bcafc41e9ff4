//! Models are data: a TOML document describes joints, sensors, gravity, field and default
//! noise. `ModelSpec` is that document; `Model` is the validated chain built from it.

use crate::anatomy::Anatomy;
use crate::error::{Error, Result};
use crate::estimators::process::{BaseProcess, DEFAULT_BASE};
use crate::kinematics::{Chain, Channel, DhLink, Joint, Sensor};
use crate::measurement::MeasurementModel;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

const ARM5_TOML: &str = include_str!("../models/arm5.toml");
const ARM5_LEFT_TOML: &str = include_str!("../models/arm5-left.toml");
const UPPER_BODY_TOML: &str = include_str!("../models/upper-body.toml");
const FULL_BODY_TOML: &str = include_str!("../models/full-body.toml");

/// The least angle [deg] between the field and the line of gravity: within 1 degree of the
/// vertical (a dip above 89 degrees, met only at the magnetic poles) the heading a field
/// gives is lost in a magnetometer's noise.
const MIN_FIELD_TILT: f64 = 1.0;

/// Names of the models that ship with the library.
pub const BUILTIN_MODELS: [&str; 4] = ["arm5", "arm5-left", "upper-body", "full-body"];

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Gyroscope noise standard deviation [rad/s].
    pub gyr: Option<f64>,
    /// Accelerometer noise standard deviation [m/s^2].
    pub acc: Option<f64>,
    /// Magnetometer noise standard deviation [field unit].
    pub mag: Option<f64>,
    /// White-jerk spectral density of a joint [rad^2/s^5].
    pub jerk: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    pub name: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// Frame the joint turns about: "base" or the name of an earlier joint. Default: the
    /// previous joint's frame (a serial chain).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
    #[serde(default)]
    pub a: f64,
    #[serde(default)]
    pub d: f64,
    #[serde(default)]
    pub alpha_deg: f64,
    #[serde(default)]
    pub offset_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_deg: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jerk: Option<f64>,
    /// The name of the joint's coordinate in an OpenSim model, which names its column in a
    /// `.mot` file; default: the joint's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opensim_coordinate: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    pub name: String,
    /// Frame the sensor is rigid with: "base" or a joint name.
    pub frame: String,
    #[serde(default)]
    pub position: [f64; 3],
    /// Mounting rotation frame_from_sensor as a quaternion [w, x, y, z]; identity by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 4]>,
    /// How well a calibration from a recording knows `rotation` [deg], as `limbtrack
    /// calibrate model` writes it: the root-mean-square angle of its error in what the motion
    /// showed. A record for the user; the tracker does not read it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_std_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
}

/// The base's motion. Without this table, or with `free = false`, the base stays put.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    /// The base translates (a hand-held or carried root): its translation is estimated, and
    /// the accelerometers' common acceleration is not read as a tilt.
    #[serde(default)]
    pub free: bool,
    /// Standard deviation of the base's position about its mean, per axis [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub excursion: Option<f64>,
    /// Standard deviation of the base's acceleration, per axis [m/s^2].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration: Option<f64>,
    /// The subject's direction of the base's x, y and z (`["down", "forward", "right"]`):
    /// which side is left (crate::anatomy).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<Vec<String>>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    pub name: String,
    pub gravity: [f64; 3],
    pub field: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<BaseSpec>,
    pub noise: NoiseSpec,
    #[serde(rename = "joint")]
    pub joints: Vec<JointSpec>,
    #[serde(rename = "sensor")]
    pub sensors: Vec<SensorSpec>,
}

/// Per-channel noise standard deviations of one sensor, in the sensor's channel order.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorNoise {
    pub std: Vec<(Channel, f64)>,
}

impl SensorNoise {
    pub fn get(&self, channel: Channel) -> Option<f64> {
        self.std.iter().find(|(c, _)| *c == channel).map(|(_, s)| *s)
    }
}

/// Where a sensor sits on its frame: its origin [m] and its rotation frame_from_sensor as a
/// unit quaternion [w, x, y, z], the `position` and `rotation` of its `[[sensor]]` table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    pub position: [f64; 3],
    pub rotation: [f64; 4],
}

#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub spec: ModelSpec,
    pub chain: Chain,
    /// Default measurement noise per sensor.
    pub sensor_noise: Vec<SensorNoise>,
    /// Default white-jerk spectral density per joint [rad^2/s^5].
    pub jerk: Vec<f64>,
    /// The translation of a free base; `None` for a base that stays put.
    pub base: Option<BaseProcess>,
    /// The base axes' anatomical directions, where `[base] axes` declares them.
    pub anatomy: Option<Anatomy>,
}

fn positive(value: Option<f64>, what: &str) -> Result<Option<f64>> {
    match value {
        Some(v) if !(v.is_finite() && v > 0.0) => {
            Err(Error::Model(format!("{what} must be a positive number, got {v}")))
        }
        other => Ok(other),
    }
}

fn finite(values: &[f64], what: &str) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::Model(format!("{what} must be finite, got {values:?}")))
    }
}

impl Model {
    pub fn builtin(name: &str) -> Result<Model> {
        match name {
            "arm5" => Model::from_toml(ARM5_TOML),
            "arm5-left" => Model::from_toml(ARM5_LEFT_TOML),
            "upper-body" => Model::from_toml(UPPER_BODY_TOML),
            "full-body" => Model::from_toml(FULL_BODY_TOML),
            _ => Err(Error::Input(format!(
                "unknown model '{name}'; built-in models: {}; or give the path of a .toml model file",
                BUILTIN_MODELS.join(", ")
            ))),
        }
    }

    /// Parses a TOML model. Syntax errors carry the line and column of the offending text.
    pub fn from_toml(text: &str) -> Result<Model> {
        let spec: ModelSpec = toml::from_str(text).map_err(|e| {
            let location = e
                .span()
                .map(|span| {
                    let (line, column) = line_column(text, span.start);
                    format!("line {line}, column {column}: ")
                })
                .unwrap_or_default();
            Error::Model(format!("{location}{}", e.message()))
        })?;
        Model::from_spec(spec)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(&self.spec).expect("a validated model spec serializes")
    }

    pub fn from_spec(spec: ModelSpec) -> Result<Model> {
        finite(&spec.gravity, "gravity")?;
        finite(&spec.field, "field")?;
        // Readings are compared as directions, divided by these norms (init.rs), so a zero
        // vector, or one whose squared norm under- or overflows, would give NaN and no fit.
        let magnitude = |vector: &[f64; 3], what: &str, example: &str| -> Result<()> {
            let norm = Vector3::from(*vector).norm();
            if norm.is_finite() && norm > 0.0 {
                return Ok(());
            }
            Err(Error::Model(format!("{what} = {vector:?} has no usable length (norm {norm}); give {example}")))
        };
        magnitude(&spec.gravity, "gravity", "the acceleration of gravity in the base frame, e.g. [9.81, 0, 0] m/s^2")?;
        magnitude(&spec.field, "field", "the magnetic field direction in the base frame, e.g. [0.85, 0.53, 0]")?;
        let default_noise = &spec.noise;
        for (v, what) in [
            (default_noise.gyr, "noise.gyr"),
            (default_noise.acc, "noise.acc"),
            (default_noise.mag, "noise.mag"),
            (default_noise.jerk, "noise.jerk"),
        ] {
            positive(v, what)?;
        }
        const NOISE_STD: (f64, f64) = (crate::measurement::MIN_NOISE_STD, crate::measurement::MAX_NOISE_STD);
        let resolvable = |v: f64, what: &str| -> Result<f64> {
            if v >= NOISE_STD.0 && v <= NOISE_STD.1 {
                return Ok(v);
            }
            Err(Error::Model(format!(
                "{what} = {v:e} is outside [{:e}, {:e}]; give the sensor's real noise standard deviation",
                NOISE_STD.0, NOISE_STD.1
            )))
        };
        // Lengths enter the accelerometer's lever arms, squared by the rates: kilometres
        // are a slip of the unit, and 1e308 overflows.
        const LENGTH: f64 = 1e4;
        let within_reach = |values: &[f64], what: &str| -> Result<()> {
            if values.iter().all(|v| v.abs() <= LENGTH) {
                return Ok(());
            }
            Err(Error::Model(format!("{what} = {values:?}: lengths are in metres, at most {LENGTH:e}")))
        };
        for (v, what) in
            [(default_noise.gyr, "noise.gyr"), (default_noise.acc, "noise.acc"), (default_noise.mag, "noise.mag")]
        {
            v.map(|v| resolvable(v, what)).transpose()?;
        }
        let frame_of = |name: &str, known: &[JointSpec], whose: &str| -> Result<usize> {
            if name == "base" {
                return Ok(0);
            }
            known.iter().position(|j| j.name == name).map(|j| j + 1).ok_or_else(|| {
                Error::Model(format!(
                    "{whose}: frame '{name}' is not 'base' nor an earlier joint ({})",
                    known.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
                ))
            })
        };

        let mut joints = Vec::with_capacity(spec.joints.len());
        let mut jerk = Vec::with_capacity(spec.joints.len());
        if spec.joints.is_empty() {
            return Err(Error::Model("the model has no [[joint]]".into()));
        }
        for (j, js) in spec.joints.iter().enumerate() {
            let whose = format!("joint '{}'", js.name);
            if spec.joints[..j].iter().any(|other| other.name == js.name) || js.name == "base" {
                return Err(Error::Model(format!("{whose}: the name is used twice or reserved")));
            }
            if let Some(column) = base_column_of(&js.name) {
                return Err(Error::Model(format!(
                    "{whose}: its column {column} is one of a free base's ({}, each with a _std); rename the joint",
                    base_state_columns().join(", ")
                )));
            }
            finite(&[js.a, js.d, js.alpha_deg, js.offset_deg], &format!("{whose}: a, d, alpha_deg, offset_deg"))?;
            within_reach(&[js.a, js.d], &format!("{whose}: a, d"))?;
            let parent = match &js.parent {
                Some(p) => frame_of(p, &spec.joints[..j], &whose)?,
                None => j,
            };
            if let Some(range) = js.range_deg {
                // The posture fit draws its starts uniformly over the range, which needs a
                // finite width.
                finite(
                    &[range[0], range[1], (range[1] - range[0]).to_radians()],
                    &format!("{whose}: range_deg, its width"),
                )?;
            }
            let range = match js.range_deg {
                Some([lo, hi]) if !(lo < hi) => {
                    return Err(Error::Model(format!("{whose}: range_deg must be [low, high] with low < high")))
                }
                Some([lo, hi]) => Some((lo.to_radians(), hi.to_radians())),
                None => None,
            };
            if let Some(coordinate) = &js.opensim_coordinate {
                // It heads a column of a tab-separated file that OpenSim splits at white space.
                if coordinate.is_empty() || coordinate.chars().any(char::is_whitespace) || coordinate == "time" {
                    return Err(Error::Model(format!(
                        "{whose}: opensim_coordinate {coordinate:?} must be a non-empty name without spaces, other than \"time\""
                    )));
                }
            }
            let coordinate = js.opensim_coordinate.as_deref().unwrap_or(&js.name);
            if let Some(other) = spec.joints[..j]
                .iter()
                .find(|other| other.opensim_coordinate.as_deref().unwrap_or(&other.name) == coordinate)
            {
                return Err(Error::Model(format!(
                    "{whose}: OpenSim coordinate '{coordinate}' is joint '{}''s too; give each joint its own opensim_coordinate",
                    other.name
                )));
            }
            jerk.push(
                positive(js.jerk, &format!("{whose}: jerk"))?
                    .or(default_noise.jerk)
                    .ok_or_else(|| Error::Model(format!("{whose}: no jerk noise and no noise.jerk default")))?,
            );
            joints.push(Joint {
                name: js.name.clone(),
                label: js.label.clone(),
                link: DhLink::new(js.a, js.alpha_deg.to_radians(), js.d, js.offset_deg.to_radians()),
                parent,
                range,
            });
        }

        let mut sensors = Vec::with_capacity(spec.sensors.len());
        let mut sensor_noise = Vec::with_capacity(spec.sensors.len());
        if spec.sensors.is_empty() {
            return Err(Error::Model("the model has no [[sensor]]".into()));
        }
        for (s, ss) in spec.sensors.iter().enumerate() {
            let whose = format!("sensor '{}'", ss.name);
            if spec.sensors[..s].iter().any(|other| other.name == ss.name) {
                return Err(Error::Model(format!("{whose}: the name is used twice")));
            }
            if ss.name.is_empty() || ss.name.contains(['_', ',']) {
                return Err(Error::Model(format!(
                    "{whose}: a sensor name must be non-empty without '_' or ',' (it prefixes CSV columns)"
                )));
            }
            finite(&ss.position, &format!("{whose}: position"))?;
            within_reach(&ss.position, &format!("{whose}: position"))?;
            let frame = frame_of(&ss.frame, &spec.joints, &whose)?;
            let rotation = match ss.rotation {
                None => Matrix3::identity(),
                Some(wxyz) => {
                    finite(&wxyz, &format!("{whose}: rotation"))?;
                    let q = nalgebra::Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
                    if q.norm() < 1e-9 {
                        return Err(Error::Model(format!("{whose}: rotation quaternion is zero")));
                    }
                    // It is normalized: an overflowing norm would turn it into NaN.
                    finite(&[q.norm()], &format!("{whose}: rotation quaternion's norm"))?;
                    UnitQuaternion::from_quaternion(q).to_rotation_matrix().into_inner()
                }
            };
            let mut channels = Vec::new();
            match &ss.channels {
                None => channels.extend(Channel::ALL),
                Some(names) => {
                    for name in names {
                        let c = Channel::parse(name).ok_or_else(|| {
                            Error::Model(format!("{whose}: unknown channel '{name}'; channels are gyr, acc, mag"))
                        })?;
                        if channels.contains(&c) {
                            return Err(Error::Model(format!("{whose}: channel '{name}' listed twice")));
                        }
                        channels.push(c);
                    }
                    channels.sort_by_key(|c| Channel::ALL.iter().position(|a| a == c));
                }
            }
            let own = ss.noise.as_ref();
            let mut std = Vec::new();
            for &c in &channels {
                let (own_v, default_v) = match c {
                    Channel::Gyr => (own.and_then(|n| n.gyr), default_noise.gyr),
                    Channel::Acc => (own.and_then(|n| n.acc), default_noise.acc),
                    Channel::Mag => (own.and_then(|n| n.mag), default_noise.mag),
                };
                let v = positive(own_v, &format!("{whose}: noise.{}", c.name()))?.or(default_v).ok_or_else(|| {
                    Error::Model(format!("{whose}: no {} noise and no noise.{} default", c.name(), c.name()))
                })?;
                std.push((c, resolvable(v, &format!("{whose}: noise.{}", c.name()))?));
            }
            sensor_noise.push(SensorNoise { std });
            sensors.push(Sensor {
                name: ss.name.clone(),
                frame,
                position: Vector3::from(ss.position),
                frame_from_sensor: rotation,
                channels,
            });
        }
        let chain = Chain::new(joints, sensors, Vector3::from(spec.gravity), Vector3::from(spec.field))
            .map_err(Error::Model)?;
        // A magnetometer reads the heading from the field's horizontal part; a field along
        // gravity has none, and its readings would say only what the accelerometers do.
        let reads_field = chain.sensors.iter().any(|s| s.channels.contains(&Channel::Mag));
        let dip = chain.field_base.angle(&chain.gravity_base).to_degrees();
        if reads_field && (dip < MIN_FIELD_TILT || dip > 180.0 - MIN_FIELD_TILT) {
            return Err(Error::Model(format!(
                "field = {:?} lies {:.2} degrees off the line of gravity = {:?}: a vertical field tells no \
                 heading; give the field's direction in the base frame (away from the magnetic poles \
                 its dip is well below 90 degrees), or leave the magnetometers out (--no-mag)",
                spec.field,
                dip.min(180.0 - dip),
                spec.gravity
            )));
        }
        let base = match &spec.base {
            Some(b) if b.free => {
                let base = BaseProcess {
                    excursion: positive(b.excursion, "base.excursion")?.unwrap_or(DEFAULT_BASE.excursion),
                    acceleration: positive(b.acceleration, "base.acceleration")?.unwrap_or(DEFAULT_BASE.acceleration),
                };
                base.validate().map_err(|e| Error::Model(format!("[base]: {e}")))?;
                Some(base)
            }
            Some(b) if b.excursion.is_some() || b.acceleration.is_some() => {
                return Err(Error::Model(
                    "[base]: excursion and acceleration describe a free base; add free = true, or leave them out"
                        .into(),
                ))
            }
            _ => None,
        };
        let anatomy = match spec.base.as_ref().and_then(|b| b.axes.as_ref()) {
            Some(words) => Some(Anatomy::from_words(words, &Vector3::from(spec.gravity))?),
            None => None,
        };
        Ok(Model { spec, chain, sensor_noise, jerk, base, anatomy })
    }

    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// Each sensor's mounting, in model order, its rotation normalized (identity where the
    /// model gives none).
    pub fn mountings(&self) -> Vec<Mounting> {
        self.spec
            .sensors
            .iter()
            .map(|s| {
                let q = s.rotation.map_or_else(UnitQuaternion::identity, |[w, x, y, z]| {
                    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
                });
                Mounting { position: s.position, rotation: [q.w, q.i, q.j, q.k] }
            })
            .collect()
    }

    /// The model with its sensors mounted as `mountings` says (one per sensor, in model
    /// order), every other key of its document as it was: a model of sensors strapped on
    /// where they really sit, checked as a model file is.
    pub fn with_mountings(&self, mountings: &[Mounting]) -> Result<Model> {
        if mountings.len() != self.spec.sensors.len() {
            return Err(Error::Input(format!(
                "mountings: expected one per sensor ({}), got {}",
                self.spec.sensors.len(),
                mountings.len()
            )));
        }
        let mut spec = self.spec.clone();
        for (sensor, mounting) in spec.sensors.iter_mut().zip(mountings) {
            // A calibration's std is of the rotation it found, not of one put in its place.
            if sensor.rotation != Some(mounting.rotation) {
                sensor.rotation_std_deg = None;
            }
            sensor.position = mounting.position;
            sensor.rotation = Some(mounting.rotation);
        }
        Model::from_spec(spec)
    }

    /// CSV column names of the stacked measurement: `<sensor>_<channel>_<axis>`.
    pub fn measurement_columns(&self) -> Vec<String> {
        let mut columns = Vec::with_capacity(self.chain.measurement_dim());
        for sensor in &self.chain.sensors {
            for c in &sensor.channels {
                for axis in ["x", "y", "z"] {
                    columns.push(format!("{}_{}_{}", sensor.name, c.name(), axis));
                }
            }
        }
        columns
    }

    /// The OpenSim coordinate of each joint, in chain order: its `opensim_coordinate`, or its
    /// name.
    pub fn opensim_coordinates(&self) -> Vec<String> {
        self.spec.joints.iter().map(|j| j.opensim_coordinate.clone().unwrap_or_else(|| j.name.clone())).collect()
    }

    /// CSV column names of a state: all q, then all dq, then all ddq.
    pub fn state_columns(&self) -> Vec<String> {
        let names: Vec<&str> = self.chain.joints.iter().map(|j| j.name.as_str()).collect();
        prefixed(&names)
    }
}

/// Each name with the prefixes of a state's columns: all as they are, then all with "d"
/// (the rates), then all with "dd" (the accelerations).
fn prefixed(names: &[&str]) -> Vec<String> {
    ["", "d", "dd"].iter().flat_map(|prefix| names.iter().map(move |n| format!("{prefix}{n}"))).collect()
}

/// CSV column names of a free base's state ([`crate::tracker::Outputs::base`]): its position
/// `base_x`, `base_y`, `base_z` along the base axes, then `dbase_x`.. and `ddbase_x`.., named
/// as a joint's columns are.
pub fn base_state_columns() -> Vec<String> {
    prefixed(&["base_x", "base_y", "base_z"])
}

/// The column of a joint named `name` (or of its standard deviation in an estimate) that a
/// free base's columns would take, if any: such a name is refused, so that a file's columns
/// say which are the base's whatever the model.
fn base_column_of(name: &str) -> Option<String> {
    let base = base_state_columns();
    prefixed(&[name])
        .into_iter()
        .find(|column| base.iter().any(|b| column == b || column.strip_suffix("_std").is_some_and(|c| c == b)))
}

fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}
