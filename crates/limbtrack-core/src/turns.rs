//! Turns no gyroscope or accelerometer sees. A branch of the chain that hangs from a fixed
//! base on a joint able to turn it about the vertical (a spherical shoulder, a vertical hinge)
//! can be turned so, all its motion with it, and every gyroscope and accelerometer on it
//! reads the same: they measure rates and specific force in their own frames, and gravity is
//! along the turn's axis. Only a magnetometer tells that heading.
//!
//! A filter linearized at moving points does not keep that heading open: the Jacobians of
//! successive readings, each taken at another posture, each leave open a slightly different
//! direction, and together they close it, which then is reported as known to a tenth of a
//! degree while it is off by tens (Huang, Mourikis and Roumeliotis 2010 on the same
//! inconsistency in visual-inertial odometry). Taking each turn's direction out of every
//! update does not cure it here: the direction itself moves with the posture, and the belief
//! along the direction at the updated posture still gains what the update learnt of the
//! others. The estimate's heading is therefore the start's, conditioned on which the joints'
//! spread is the filter's; the reported spread adds what is unknown of the start's heading
//! along each turn ([`UnknownHeading`]).
//!
//! A turn acts on the state of the branch's first joints only, those up to the first frame
//! whose orientation alone fixes the rest of the branch: the joint angles change so that the
//! frame turns about the vertical, their rates and accelerations so that its angular velocity
//! and acceleration turn with it. The later joints are relative and keep their state.

use crate::gaussian::Moment;
use crate::kinematics::{Chain, Channel, FrameIndex, JointState};
use nalgebra::{Matrix3, Vector3};

/// Joints of a spherical joint at most: more cannot be needed to turn a frame.
const MOST_JOINTS: usize = 3;

/// Step of the central differences of the frame's rates in the joint angles [rad].
const STEP: f64 = 1e-6;

/// Singular values of the first joints' axes (unit vectors) below this are left out of their
/// inverse: at a gimbal lock the joint rates that would make the turn grow without bound, and
/// the turn is made of the other axes as far as they reach.
const SINGULAR: f64 = 0.05;

/// Part of the turn, at most, that the joints' axes may leave unmade (near a gimbal lock of
/// them) for a branch's turn to be taken at all.
const UNMADE: f64 = 0.5;

/// The first joints of a branch that together turn its end frame about any axis through the
/// base's origin, or about the vertical.
#[derive(Debug, Clone, PartialEq)]
struct Branch {
    joints: Vec<usize>,
    /// The frame after the last of them.
    frame: FrameIndex,
}

/// The unseen turns of a chain: one per branch from the base that has one.
#[derive(Debug, Clone, PartialEq)]
pub struct Turns {
    branches: Vec<Branch>,
    up: Vector3<f64>,
}

impl Turns {
    /// The turns of `chain` on a fixed base. A free base has none of these: its translation
    /// is carried in the base frame, and its acceleration, seen through a branch turned alone,
    /// changes that branch's accelerometers.
    pub fn of(chain: &Chain) -> Self {
        let up = -chain.gravity_base.normalize();
        let branches = chain
            .joints
            .iter()
            .enumerate()
            .filter(|(_, joint)| joint.parent == 0)
            .filter_map(|(first, _)| branch(chain, first, &up))
            .collect();
        Turns { branches, up }
    }

    /// Adds the `variances` [rad^2] of the branches' turns (one each) at the state's mean to
    /// its covariance.
    fn widen(&self, chain: &Chain, state: &mut Moment, variances: &[f64]) {
        for (branch, &variance) in self.branches.iter().zip(variances) {
            let Some((turn, _)) = self.turn(chain, branch, state.mean.as_slice()) else { continue };
            let entries = || {
                branch
                    .joints
                    .iter()
                    .zip(&turn)
                    .flat_map(|(&j, u)| [(3 * j, u.q), (3 * j + 1, u.dq), (3 * j + 2, u.ddq)])
            };
            for (r, a) in entries() {
                for (c, b) in entries() {
                    state.cov[(r, c)] += variance * a * b;
                }
            }
        }
    }

    /// The change of the branch's first joints' states that turns its end frame, and its
    /// motion, by one radian about the vertical, and the part of that turn its axes leave
    /// unmade (none but near a gimbal lock).
    fn turn(&self, chain: &Chain, branch: &Branch, state: &[f64]) -> Option<([JointState; MOST_JOINTS], f64)> {
        let k = branch.joints.len();
        let mut x = [JointState::default(); MOST_JOINTS];
        for (slot, &j) in x.iter_mut().zip(&branch.joints) {
            *slot = JointState { q: state[3 * j], dq: state[3 * j + 1], ddq: state[3 * j + 2] };
        }
        // The joints' axes in the base frame: the map from their rates to the frame's angular
        // velocity, and from their angles' changes to its turn.
        let mut axes = Matrix3::zeros();
        for (c, &j) in branch.joints.iter().enumerate() {
            let parent = chain.joints[j].parent;
            let orientation = chain.frame_motion(parent, |i| x[i]).base_from_frame;
            axes.set_column(c, &orientation.column(2));
        }
        let solve = pseudo_inverse(&axes);
        let dq = solve * self.up;
        let unmade = (axes * dq - self.up).norm();
        if !(unmade <= UNMADE) {
            return None;
        }
        let at = chain.frame_motion(branch.frame, |i| x[i]).rates;
        // How the frame's angular velocity and acceleration change with the joint angles along
        // `dq`, and its acceleration with the joint rates along `ddq`.
        let (omega_q, omega_dot_q) = rates_along(chain, branch.frame, &x, &dq, |s, h| s.q += h);
        let ddq = solve * (self.up.cross(&at.omega) - omega_q);
        let (_, omega_dot_dq) = rates_along(chain, branch.frame, &x, &ddq, |s, h| s.dq += h);
        let dddq = solve * (self.up.cross(&at.omega_dot) - omega_dot_q - omega_dot_dq);
        let mut turn = [JointState::default(); MOST_JOINTS];
        for i in 0..k {
            turn[i] = JointState { q: dq[i], dq: ddq[i], ddq: dddq[i] };
        }
        Some((turn, unmade))
    }
}

/// The heading no reading tells. Where no magnetometer sees a branch, its gyroscopes and
/// accelerometers cannot check the start's heading, and the estimate keeps whatever heading it
/// started from. Where magnetometers read as headings see it, each in a reference field of its
/// own measured at the start, the branch's heading is the references': their error turns it,
/// and no later reading tells. What the tracker reports adds that heading's spread along each
/// turn. A magnetometer read as a vector of the model's field tells the heading itself.
#[derive(Debug, Clone, PartialEq)]
pub struct UnknownHeading {
    turns: Turns,
    /// Of each branch's heading [rad^2].
    variances: Vec<f64>,
}

impl UnknownHeading {
    /// For the branches of `chain` whose heading no magnetometer of the model's field tells,
    /// none if there are none: `start_std` is the start heading's standard deviation [rad],
    /// for a branch no magnetometer sees; `references` holds the sensors whose magnetometer is
    /// read as a heading from a reference of its own, each with that reference heading's
    /// variance [rad^2]: a branch they see is as sure of its heading as they are together.
    pub fn of(chain: &Chain, start_std: f64, references: &[(usize, f64)]) -> Option<Self> {
        let all = Turns::of(chain);
        let (mut branches, mut variances) = (Vec::new(), Vec::new());
        for branch in all.branches {
            let on_branch = |s: usize| chain.frame_ancestors(chain.sensors[s].frame).contains(&branch.joints[0]);
            let reads_field = |s: usize| chain.sensors[s].channels.contains(&Channel::Mag);
            let magnetometers: Vec<usize> =
                (0..chain.sensors.len()).filter(|&s| on_branch(s) && reads_field(s)).collect();
            let information: Option<f64> =
                magnetometers.iter().map(|s| references.iter().find(|(r, _)| r == s).map(|(_, v)| 1.0 / v)).sum();
            let variance = match (magnetometers.is_empty(), information) {
                (true, _) => start_std * start_std,
                (false, Some(information)) => 1.0 / information,
                (false, None) => continue,
            };
            branches.push(branch);
            variances.push(variance);
        }
        (!branches.is_empty()).then_some(UnknownHeading { turns: Turns { branches, up: all.up }, variances })
    }

    /// Adds each branch's heading spread along its turn at `state`'s mean to its covariance.
    pub fn widen(&self, chain: &Chain, state: &mut Moment) {
        self.turns.widen(chain, state, &self.variances);
    }
}

/// The derivatives of `frame`'s angular velocity and acceleration along the change `v` of
/// the joints' states `x` that `change` makes, by central differences.
fn rates_along(
    chain: &Chain,
    frame: FrameIndex,
    x: &[JointState; MOST_JOINTS],
    v: &Vector3<f64>,
    change: impl Fn(&mut JointState, f64),
) -> (Vector3<f64>, Vector3<f64>) {
    let (mut plus, mut minus) = (*x, *x);
    for i in 0..MOST_JOINTS {
        change(&mut plus[i], STEP * v[i]);
        change(&mut minus[i], -STEP * v[i]);
    }
    let (p, m) = (chain.frame_motion(frame, |i| plus[i]).rates, chain.frame_motion(frame, |i| minus[i]).rates);
    ((p.omega - m.omega) / (2.0 * STEP), (p.omega_dot - m.omega_dot) / (2.0 * STEP))
}

/// The least-squares inverse of `axes` (columns past the branch's joints zero) without its
/// singular values below [`SINGULAR`]: rows past the joints come out zero.
fn pseudo_inverse(axes: &Matrix3<f64>) -> Matrix3<f64> {
    axes.svd(true, true).pseudo_inverse(SINGULAR).unwrap_or_else(|_| Matrix3::zeros())
}

/// The first joints of the branch that starts at joint `first`, if the branch can be turned
/// about the vertical by them: up to three joints, each the only joint on the frame before
/// it, with no sensor on the frames between and the axes meeting at the base's origin, whose
/// axes (at two generic postures) can turn the last frame about the vertical.
fn branch(chain: &Chain, first: usize, up: &Vector3<f64>) -> Option<Branch> {
    let children = |frame: FrameIndex| chain.joints.iter().enumerate().filter(move |(_, j)| j.parent == frame);
    let carries_sensor = |frame: FrameIndex| chain.sensors.iter().any(|s| s.frame == frame);
    let mut joints = vec![first];
    loop {
        let last = *joints.last()?;
        let candidate = Branch { joints: joints.clone(), frame: last + 1 };
        if turns_at_generic_postures(chain, &candidate, up) {
            return Some(candidate);
        }
        let frame = last + 1;
        let link = &chain.joints[last].link;
        let mut next = children(frame);
        let (Some((child, _)), None) = (next.next(), next.next()) else { return None };
        if joints.len() == MOST_JOINTS || carries_sensor(frame) || link.a() != 0.0 || link.d() != 0.0 {
            return None;
        }
        joints.push(child);
    }
}

fn turns_at_generic_postures(chain: &Chain, branch: &Branch, up: &Vector3<f64>) -> bool {
    (0..2).all(|draw| {
        let x: Vec<JointState> = (0..branch.joints.len())
            .map(|i| JointState { q: (1.3 * (i + 7 * draw) as f64 + 0.4).sin(), ..Default::default() })
            .collect();
        let mut axes = Matrix3::zeros();
        for (c, &j) in branch.joints.iter().enumerate() {
            let orientation = chain.frame_motion(chain.joints[j].parent, |i| x[i]).base_from_frame;
            axes.set_column(c, &orientation.column(2));
        }
        (axes * (pseudo_inverse(&axes) * up) - up).norm() < 1e-9
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imu::ImuGraph;
    use crate::measurement::MeasurementModel;
    use crate::model::Model;
    use nalgebra::DMatrix;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Along each turn's direction the gyroscopes and accelerometers read the same to first
    /// order, by central differences of the measurement model itself, while a magnetometer on
    /// the branch does see it: at random states of every built-in body (on a fixed base, each
    /// one branch from its base: the shoulder, the trunk, the pelvis).
    #[test]
    fn gyroscopes_and_accelerometers_do_not_see_a_turn() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for name in ["arm5", "arm5-left", "upper-body", "full-body"] {
            let model = Model::builtin(name).unwrap();
            let graph = ImuGraph::new(model.chain.clone(), false, false);
            let turns = Turns::of(graph.chain());
            assert_eq!(turns.branches.len(), 1, "{name}");
            assert!(UnknownHeading::of(graph.chain(), 1.0, &[]).is_none(), "{name}: its magnetometers see it");
            let n = 3 * graph.n_blocks();
            let m = graph.measurement_dim();
            let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
            let mut scratch = Default::default();
            let mut tested = 0;
            for _ in 0..20 {
                let state: Vec<f64> = (0..n).map(|i| rng.random_range(-1.0..1.0) * [1.2, 2.0, 5.0][i % 3]).collect();
                let branch = &turns.branches[0];
                let Some((turn, unmade)) = turns.turn(graph.chain(), branch, &state) else { continue };
                if unmade > 1e-9 {
                    continue;
                }
                {
                    let mut direction = vec![0.0; n];
                    for (&j, u) in branch.joints.iter().zip(&turn) {
                        direction[3 * j..3 * j + 3].copy_from_slice(&[u.q, u.dq, u.ddq]);
                    }
                    let h = 1e-5;
                    let moved =
                        |sign: f64| -> Vec<f64> { (0..n).map(|i| state[i] + sign * h * direction[i]).collect() };
                    graph.predict_all(&moved(1.0), &mut plus, &mut scratch);
                    graph.predict_all(&moved(-1.0), &mut minus, &mut scratch);
                    let mut seen_by_mag = 0.0_f64;
                    for s in 0..graph.n_sensors() {
                        let offset = graph.measurement_offset(s);
                        for (c, kind) in graph.chain().sensors[s].channels.iter().enumerate() {
                            let rows = offset + 3 * c..offset + 3 * c + 3;
                            let change = rows.map(|r| ((plus[r] - minus[r]) / (2.0 * h)).abs()).fold(0.0, f64::max);
                            match kind {
                                Channel::Mag => seen_by_mag = seen_by_mag.max(change),
                                _ => assert!(change < 1e-5, "{name}: {kind:?} of sensor {s} changes by {change}"),
                            }
                        }
                    }
                    assert!(seen_by_mag > 1e-2, "{name}: no magnetometer sees the turn");
                    tested += 1;
                }
            }
            assert!(tested >= 15, "{name}: only {tested} turns away from gimbal locks");
        }
    }

    /// Without magnetometers the heading is unknown; widened by it, the covariance grows by
    /// the variance times the turn's direction's outer product, and only at the branch's first
    /// joints.
    #[test]
    fn an_unknown_heading_widens_the_first_joints_only() {
        let mut spec = Model::builtin("arm5").unwrap().spec;
        for sensor in &mut spec.sensors {
            sensor.channels = Some(vec!["gyr".into(), "acc".into()]);
        }
        let chain = Model::from_spec(spec).unwrap().chain;
        let unknown = UnknownHeading::of(&chain, 0.5, &[]).expect("no magnetometer sees the shoulder");
        let n = 15;
        let mean = nalgebra::DVector::from_fn(n, |i, _| (0.7 * i as f64).sin());
        let mut state = Moment::new(mean.clone(), DMatrix::identity(n, n) * 1e-4);
        unknown.widen(&chain, &mut state);
        let turns = Turns::of(&chain);
        let (turn, _) = turns.turn(&chain, &turns.branches[0], mean.as_slice()).unwrap();
        let u = DMatrix::from_fn(n, 1, |i, _| match i {
            0..9 => [turn[i / 3].q, turn[i / 3].dq, turn[i / 3].ddq][i % 3],
            _ => 0.0,
        });
        let expected = DMatrix::identity(n, n) * 1e-4 + &u * u.transpose() * 0.25;
        assert!((&state.cov - expected).amax() < 1e-12);
        assert!((9..n).all(|i| state.cov[(i, i)] == 1e-4), "the elbow and the forearm keep theirs");
    }
}
