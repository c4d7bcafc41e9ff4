//! The kinematic chain: DH joints arranged as a tree of frames, and sensors hung off frames
//! as ramifications (seed Sec. II-A). The chain is immutable model data; algorithms take it
//! by reference together with a joint state.

use nalgebra::{DMatrix, Isometry3, Matrix3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion, Vector3};

/// Standard DH parameters of one revolute joint (seed eq. 1):
/// `T = Rz(q + offset) Tz(d) Tx(a) Rx(alpha)`.
#[derive(Debug, Clone, PartialEq)]
pub struct DhLink {
    a: f64,
    alpha: f64,
    d: f64,
    offset: f64,
    /// sin and cos of alpha, kept because the measurement model evaluates every link at every
    /// sigma point and trigonometry dominates its cost.
    alpha_sin_cos: (f64, f64),
}

impl DhLink {
    pub fn new(a: f64, alpha: f64, d: f64, offset: f64) -> Self {
        DhLink { a, alpha, d, offset, alpha_sin_cos: alpha.sin_cos() }
    }

    pub fn a(&self) -> f64 {
        self.a
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn d(&self) -> f64 {
        self.d
    }

    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// Rotation and translation of the child frame in the parent frame, at joint angle `q`.
    #[inline]
    pub fn parent_from_child(&self, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (st, ct) = (q + self.offset).sin_cos();
        let (sa, ca) = self.alpha_sin_cos;
        let rotation = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
        (rotation, Vector3::new(self.a * ct, self.a * st, self.d))
    }

    /// The child frame's axes and the parent-to-child origin offset, both in the base frame,
    /// given the parent's axes `base_from_parent`: the product base_from_parent * T(q) of eq. 1
    /// written column by column, which skips the multiplications by the zeros of T.
    #[inline]
    pub fn child_in_base(&self, base_from_parent: &Matrix3<f64>, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
        let (st, ct) = (q + self.offset).sin_cos();
        let (sa, ca) = self.alpha_sin_cos;
        let (r0, r1, r2) = (base_from_parent.column(0), base_from_parent.column(1), base_from_parent.column(2));
        let x = r0 * ct + r1 * st;
        let u = r1 * ct - r0 * st;
        let y = u * ca + r2 * sa;
        let z = r2 * ca - u * sa;
        let offset = x * self.a + r2 * self.d;
        (Matrix3::from_columns(&[x, y, z]), offset)
    }

    pub fn isometry(&self, q: f64) -> Isometry3<f64> {
        let (r, p) = self.parent_from_child(q);
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        )
    }
}

/// Frame 0 is the static base; joint `j` (0-based) creates frame `j + 1`.
pub type FrameIndex = usize;

#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    pub label: String,
    pub link: DhLink,
    /// The frame this joint rotates about (its z axis is the joint axis); always < own frame.
    pub parent: FrameIndex,
    /// Anatomical range [rad], used to choose among kinematically equivalent solutions.
    pub range: Option<(f64, f64)>,
}

impl Joint {
    /// The angle equivalent to `q` modulo 2 pi inside the joint's range if there is one, else in
    /// (-pi, pi]. Readings are 2 pi-periodic in every q, so this changes no prediction.
    pub fn equivalent_angle(&self, q: f64) -> f64 {
        use std::f64::consts::{PI, TAU};
        let wrapped = PI - (PI - q).rem_euclid(TAU);
        match self.range {
            Some((lo, hi)) => {
                [wrapped, wrapped - TAU, wrapped + TAU].into_iter().find(|v| *v >= lo && *v <= hi).unwrap_or(wrapped)
            }
            None => wrapped,
        }
    }
}

/// IMU modality. The order here is the order of channels in every measurement vector and CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    Gyr,
    Acc,
    Mag,
}

impl Channel {
    pub const ALL: [Channel; 3] = [Channel::Gyr, Channel::Acc, Channel::Mag];

    pub fn name(self) -> &'static str {
        match self {
            Channel::Gyr => "gyr",
            Channel::Acc => "acc",
            Channel::Mag => "mag",
        }
    }

    pub fn parse(s: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.name() == s)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    pub name: String,
    pub frame: FrameIndex,
    /// Sensor origin in its frame [m].
    pub position: Vector3<f64>,
    pub frame_from_sensor: Matrix3<f64>,
    /// Channels the sensor delivers, in `Channel::ALL` order.
    pub channels: Vec<Channel>,
}

impl Sensor {
    pub fn dim(&self) -> usize {
        3 * self.channels.len()
    }
}

/// Joint angle, rate and acceleration of one joint: the per-joint state x_i of seed eq. 4.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState {
    pub q: f64,
    pub dq: f64,
    pub ddq: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    pub joints: Vec<Joint>,
    pub sensors: Vec<Sensor>,
    /// Gravity acceleration in the base frame [m/s^2] (points down).
    pub gravity_base: Vector3<f64>,
    /// Earth magnetic field in the base frame (any unit; sensors report the same unit).
    pub field_base: Vector3<f64>,
    /// For each frame, the joints on the path from the base, root first.
    ancestors: Vec<Vec<usize>>,
}

/// Angular velocity and acceleration and the origin's linear acceleration (gravity not
/// included) of one frame, all in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameRates {
    pub omega: Vector3<f64>,
    pub omega_dot: Vector3<f64>,
    pub accel: Vector3<f64>,
}

impl FrameRates {
    /// The child's rates across a revolute joint turning at `dq`, `ddq` about `axis` (the
    /// parent's z axis, in the base frame), the child's origin lying `r` from the parent's:
    /// seed eq. 2, the recursive Newton-Euler forward pass, written in the base frame so no
    /// rotation back is needed per step.
    #[inline]
    pub fn through(&self, axis: &Vector3<f64>, r: &Vector3<f64>, dq: f64, ddq: f64) -> Self {
        let omega = self.omega + axis * dq;
        let omega_dot = self.omega_dot + axis * ddq + self.omega.cross(axis) * dq;
        // The child origin is rigid with the child link, which turns with `omega` about an
        // axis through the parent origin, hence the rigid-body terms use the child's rates.
        let accel = self.accel + omega_dot.cross(r) + omega.cross(&omega.cross(r));
        FrameRates { omega, omega_dot, accel }
    }
}

/// Motion of one frame expressed in the base frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameMotion {
    pub base_from_frame: Matrix3<f64>,
    pub origin_base: Vector3<f64>,
    pub rates: FrameRates,
}

impl FrameMotion {
    pub fn base() -> Self {
        FrameMotion {
            base_from_frame: Matrix3::identity(),
            origin_base: Vector3::zeros(),
            rates: FrameRates::default(),
        }
    }

    /// Child frame motion across one revolute joint (seed eq. 2).
    #[inline]
    pub fn through(&self, link: &DhLink, x: JointState) -> Self {
        let (base_from_child, r) = link.child_in_base(&self.base_from_frame, x.q);
        let axis = self.base_from_frame.column(2).into_owned();
        FrameMotion {
            base_from_frame: base_from_child,
            origin_base: self.origin_base + r,
            rates: self.rates.through(&axis, &r, x.dq, x.ddq),
        }
    }
}

impl Chain {
    /// Builds a chain; joints must be listed parents first.
    pub fn new(
        joints: Vec<Joint>,
        sensors: Vec<Sensor>,
        gravity_base: Vector3<f64>,
        field_base: Vector3<f64>,
    ) -> Result<Self, String> {
        let mut ancestors: Vec<Vec<usize>> = vec![Vec::new()];
        for (j, joint) in joints.iter().enumerate() {
            if joint.parent > j {
                return Err(format!(
                    "joint '{}' hangs off a frame that is defined later; list parent joints first",
                    joint.name
                ));
            }
            let mut path = ancestors[joint.parent].clone();
            path.push(j);
            ancestors.push(path);
        }
        for sensor in &sensors {
            if sensor.frame > joints.len() {
                return Err(format!("sensor '{}' is attached to an unknown frame", sensor.name));
            }
            if sensor.channels.is_empty() {
                return Err(format!("sensor '{}' has no channels", sensor.name));
            }
        }
        Ok(Chain { joints, sensors, gravity_base, field_base, ancestors })
    }

    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Joints whose state affects sensor `s`: those on the path from the base to its frame.
    /// This is the sensor's neighbourhood in the graphical model (seed eq. 9-10).
    pub fn depends_on(&self, s: usize) -> &[usize] {
        &self.ancestors[self.sensors[s].frame]
    }

    pub fn frame_ancestors(&self, frame: FrameIndex) -> &[usize] {
        &self.ancestors[frame]
    }

    /// Motion of `frame`; `joint(k)` gives the state of the k-th joint on the path to it.
    pub fn frame_motion(&self, frame: FrameIndex, joint: impl Fn(usize) -> JointState) -> FrameMotion {
        let mut motion = FrameMotion::base();
        for (k, &j) in self.ancestors[frame].iter().enumerate() {
            motion = motion.through(&self.joints[j].link, joint(k));
        }
        motion
    }

    /// Orientation of every frame in the base frame (index 0 is the base) at the angles `q`,
    /// into `out`: one pass down the tree, each joint's sin and cos taken once for all the
    /// frames below it. The rotations are those of [`Chain::frame_motion`], bitwise.
    pub fn frame_orientations(&self, q: &[f64], out: &mut Vec<Matrix3<f64>>) {
        out.clear();
        out.push(Matrix3::identity());
        for (joint, &angle) in self.joints.iter().zip(q) {
            let base_from_child = joint.link.child_in_base(&out[joint.parent], angle).0;
            out.push(base_from_child);
        }
    }

    /// Forward kinematics of every frame (index 0 is the base).
    pub fn frame_poses(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut poses = vec![Isometry3::identity()];
        for (j, joint) in self.joints.iter().enumerate() {
            let pose = poses[joint.parent] * joint.link.isometry(q[j]);
            poses.push(pose);
        }
        poses
    }

    /// Pose of sensor `s` in the base frame.
    pub fn sensor_pose(&self, s: usize, q: &[f64]) -> Isometry3<f64> {
        let sensor = &self.sensors[s];
        let frame = self.frame_poses(q)[sensor.frame];
        frame
            * Isometry3::from_parts(
                Translation3::from(sensor.position),
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(sensor.frame_from_sensor)),
            )
    }

    /// Joints whose rates the sensors' angular velocities leave undetermined: each sensor
    /// turns at the sum of its joints' axes times their rates, so a combination of rates in
    /// the null space of that map turns no sensor. Gyroscopes, and accelerometers and
    /// magnetometers through the orientation, then see such joints only through lever arms,
    /// if at all. Taken at two generic postures, so that a singular one does not count.
    pub fn unobserved_joints(&self) -> Vec<usize> {
        let n = self.n_joints();
        let mut unobserved = vec![true; n];
        for draw in 0..2 {
            let q: Vec<f64> = (0..n).map(|j| (1.3 * (j + 7 * draw) as f64 + 0.4).sin()).collect();
            let poses = self.frame_poses(&q);
            let mut rates = DMatrix::zeros(3 * self.sensors.len(), n);
            for s in 0..self.sensors.len() {
                for &j in self.depends_on(s) {
                    let axis = poses[self.joints[j].parent].rotation * Vector3::z();
                    rates.fixed_view_mut::<3, 1>(3 * s, j).copy_from(&axis);
                }
            }
            let eigen = SymmetricEigen::new(rates.transpose() * &rates);
            let scale = eigen.eigenvalues.iter().fold(1.0_f64, |a, &v| a.max(v));
            for j in 0..n {
                let hidden: f64 = (0..n)
                    .filter(|&k| eigen.eigenvalues[k] < 1e-9 * scale)
                    .map(|k| eigen.eigenvectors[(j, k)].powi(2))
                    .sum();
                unobserved[j] &= hidden > 1e-6;
            }
        }
        (0..n).filter(|&j| unobserved[j]).collect()
    }
}
