//! The built-in body models: the neutral posture stands upright by forward kinematics, each
//! limb lies on the side its name says and each joint moves as its label says, the right
//! limbs mirror the left ones; every built-in model simulates within its ranges, and the
//! bodies are tracked.

use limbtrack_core::anatomy::Direction;
use limbtrack_core::estimators::Algorithm;
use limbtrack_core::model::BUILTIN_MODELS;
use limbtrack_core::simulate::{simulate, BaseMotion, Scenario, Simulation, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use nalgebra::Vector3;
use std::sync::Arc;

/// Sensor positions at the neutral posture (all q = 0), in the base frame, by name.
fn neutral(model: &Model) -> impl Fn(&str) -> Vector3<f64> + '_ {
    let q = vec![0.0; model.chain.n_joints()];
    move |name| {
        let s = model.chain.sensors.iter().position(|s| s.name == name).unwrap_or_else(|| panic!("no sensor {name}"));
        model.chain.sensor_pose(s, &q).translation.vector
    }
}

/// A model's anatomical direction in its base frame, from its declared `[base] axes`.
fn toward(model: &Model, direction: Direction) -> Vector3<f64> {
    model.anatomy.unwrap_or_else(|| panic!("{}: no [base] axes", model.name())).base_direction(direction)
}

/// Height above the pelvis (or torso) origin.
fn up(model: &Model, p: Vector3<f64>) -> f64 {
    p.dot(&toward(model, Direction::Up))
}

/// The side of a limb from its name: "l" or "r" before a name its twin shares, or the whole
/// model's for a single arm.
fn side(model: &Model, name: &str) -> Option<Direction> {
    let twin = |prefix: char, other: char| {
        name.strip_prefix(prefix).is_some_and(|rest| {
            let twin = format!("{other}{rest}");
            model.chain.sensors.iter().any(|s| s.name == twin) || model.chain.joints.iter().any(|j| j.name == twin)
        })
    };
    match model.name() {
        "arm5" => Some(Direction::Right),
        "arm5-left" => Some(Direction::Left),
        _ if twin('l', 'r') => Some(Direction::Left),
        _ if twin('r', 'l') => Some(Direction::Right),
        _ => None,
    }
}

#[test]
fn the_full_body_stands_upright_at_its_neutral_posture() {
    let model = Model::builtin("full-body").unwrap();
    assert_eq!((model.chain.n_joints(), model.chain.sensors.len()), (33, 15));
    assert!(model.base.is_some(), "a body walks about: its base is free");
    let at = neutral(&model);
    // de Leva's thigh and shank (0.424 + 0.436 m) below the hip joint centres, feet on
    // either side of the midline.
    for (prefix, direction) in [("l", Direction::Left), ("r", Direction::Right)] {
        let outward = |p: Vector3<f64>| p.dot(&toward(&model, direction));
        let foot = at(&format!("{prefix}foot"));
        assert!((up(&model, foot) + 0.92).abs() < 0.03, "{prefix}foot at {foot:?}");
        assert!(outward(foot) > 0.05, "{prefix}foot on its side: {foot:?}");
        let (thigh, shank) = (at(&format!("{prefix}thigh")), at(&format!("{prefix}shank")));
        assert!(up(&model, thigh) > up(&model, shank) && up(&model, shank) > up(&model, foot));
        // The hands hang at the sides, near hip height, outside the thighs.
        let hand = at(&format!("{prefix}hand"));
        assert!(up(&model, hand).abs() < 0.1, "{prefix}hand at {hand:?}");
        assert!(outward(hand) > 0.18, "{prefix}hand at the side: {hand:?}");
        let (upper, fore) = (at(&format!("{prefix}upperarm")), at(&format!("{prefix}forearm")));
        assert!(up(&model, upper) > up(&model, fore) && up(&model, fore) > up(&model, hand));
    }
    let (head, sternum, pelvis) = (at("head"), at("sternum"), at("pelvis"));
    assert!(up(&model, head) > 0.7 && up(&model, head) < 0.9, "head at {head:?}");
    assert!(up(&model, sternum) > 0.3 && up(&model, sternum) < up(&model, head));
    assert!(pelvis.norm() < 0.2, "pelvis sensor near the pelvis origin: {pelvis:?}");
    // Sternum and forehead on the front, the pelvis sensor on the back.
    let front = |p: Vector3<f64>| p.dot(&toward(&model, Direction::Forward));
    assert!(front(sternum) > 0.05 && front(head) > 0.05 && front(pelvis) < -0.05);
}

#[test]
fn the_upper_body_hangs_its_arms_from_a_floating_torso() {
    let model = Model::builtin("upper-body").unwrap();
    assert_eq!((model.chain.n_joints(), model.chain.sensors.len()), (13, 5));
    assert!(model.base.is_some());
    let at = neutral(&model);
    for (prefix, direction) in [("l", Direction::Left), ("r", Direction::Right)] {
        let outward = |p: Vector3<f64>| p.dot(&toward(&model, direction));
        let (upper, fore) = (at(&format!("{prefix}upperarm")), at(&format!("{prefix}forearm")));
        assert!(up(&model, upper) < -0.1 && up(&model, fore) < up(&model, upper) - 0.2, "{prefix}: {upper:?} {fore:?}");
        assert!(outward(upper) > 0.18 && outward(fore) > 0.18);
    }
    assert!(at("sternum").dot(&toward(&model, Direction::Forward)) > 0.05);
}

/// Every built-in model declares its base axes, and every sided name is true: a limb lies on
/// the side its name says, at the neutral posture and wherever its joints take it within their
/// ranges, on the outside of its own first joint; the torso's sensors stack upwards.
#[test]
fn every_builtin_limb_lies_on_the_side_its_name_says() {
    for name in BUILTIN_MODELS {
        let model = Model::builtin(name).unwrap();
        let chain = &model.chain;
        let anatomy = model.anatomy.unwrap_or_else(|| panic!("{name}: no [base] axes"));
        let (left, right) = (anatomy.base_direction(Direction::Left), anatomy.base_direction(Direction::Right));
        assert_eq!(left, -right);
        let mut sided = 0;
        for (s, sensor) in chain.sensors.iter().enumerate() {
            let Some(direction) = side(&model, &sensor.name) else { continue };
            let outward = anatomy.base_direction(direction);
            // The limb's root: the first joint the sensor depends on that has a side.
            let root = *chain.depends_on(s).iter().find(|&&j| side(&model, &chain.joints[j].name).is_some()).unwrap();
            let mut rng = 0x9e3779b97f4a7c15_u64;
            for draw in 0..50 {
                let q: Vec<f64> = chain
                    .joints
                    .iter()
                    .map(|j| {
                        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                        let u = (rng >> 11) as f64 / (1u64 << 53) as f64;
                        match (draw, side(&model, &j.name), j.range) {
                            (0, _, _) | (_, None, _) => 0.0,
                            (_, Some(_), Some((lo, hi))) => lo + u * (hi - lo),
                            (_, Some(_), None) => 0.0,
                        }
                    })
                    .collect();
                let poses = chain.frame_poses(&q);
                let shoulder = poses[chain.joints[root].parent].translation.vector;
                let p = chain.sensor_pose(s, &q).translation.vector;
                // The limb's root joint centre is on its side of the midline (or is the
                // base's origin, for a single arm), and at the neutral posture the sensor
                // lies outside it.
                assert!(shoulder.dot(&outward) >= -1e-12, "{name}: {}'s limb starts on the other side", sensor.name);
                if draw == 0 {
                    assert!(
                        p.dot(&outward) > 0.0,
                        "{name}: {} lies {:.3} m to its {}",
                        sensor.name,
                        p.dot(&-outward),
                        if direction == Direction::Left { "right" } else { "left" }
                    );
                }
            }
            sided += 1;
        }
        assert!(sided >= 2, "{name}: {sided} sided sensors");
        let at = neutral(&model);
        let has = |n: &str| chain.sensors.iter().any(|s| s.name == n);
        let column: Vec<&str> = ["pelvis", "sternum", "head"].into_iter().filter(|n| has(n)).collect();
        for pair in column.windows(2) {
            assert!(up(&model, at(pair[0])) < up(&model, at(pair[1])), "{name}: {} is not below {}", pair[0], pair[1]);
        }
        if has("sternum") {
            assert!(
                at("sternum").dot(&anatomy.base_direction(Direction::Forward)) > 0.05,
                "{name}: sternum not on the front"
            );
        }
    }
}

/// Each joint's label says which way its positive angle moves the segments after it; forward
/// kinematics from the neutral posture (the elbow bent a right angle for a shoulder's axial
/// rotation) moves them that way.
#[test]
fn every_builtin_joint_moves_as_its_label_says() {
    use Direction::*;
    for name in BUILTIN_MODELS {
        let model = Model::builtin(name).unwrap();
        let chain = &model.chain;
        let mut checked = 0;
        for (j, joint) in chain.joints.iter().enumerate() {
            let label = joint.label.as_str();
            let outward = side(&model, &joint.name);
            // What a label says of the positive angle: the segments after the joint move
            // this way; None where the limb's own side is meant.
            const SAYS: [(&str, Option<Direction>); 11] = [
                ("shoulder flexion (+)", Some(Forward)),
                ("hip flexion (+)", Some(Forward)),
                ("elbow flexion (+)", Some(Forward)),
                ("knee flexion (+)", Some(Backward)),
                ("abduction (+)", None),
                ("shoulder external (+)", None),
                ("extension (+) / flexion", Some(Backward)),
                ("lateral bending, right (+)", Some(Right)),
                ("lateral bending, left (+)", Some(Left)),
                ("axial rotation, left (+)", Some(Left)),
                ("axial rotation, right (+)", Some(Right)),
            ];
            let expected = SAYS.iter().find(|(says, _)| label.contains(says)).and_then(|(_, d)| d.or(outward));
            let Some(expected) = expected else { continue };
            let mut q = vec![0.0; chain.n_joints()];
            if label.contains("external (+)") {
                // Bend the elbow after this joint, so that the axial rotation swings the
                // forearm sideways.
                let elbow =
                    (j + 1..chain.n_joints()).find(|&k| chain.joints[k].label.starts_with("elbow flexion")).unwrap();
                q[elbow] = std::f64::consts::FRAC_PI_2;
            }
            let before: Vec<Vector3<f64>> =
                (0..chain.sensors.len()).map(|s| chain.sensor_pose(s, &q).translation.vector).collect();
            q[j] += 0.2;
            let mut moved = Vector3::zeros();
            for (s, p) in before.iter().enumerate() {
                if chain.depends_on(s).contains(&j) {
                    let after = chain.sensor_pose(s, &q).translation.vector;
                    // Axial rotations move what is in front (the sternum, the head) and no
                    // lever arm further out.
                    if label.contains("axial rotation") && p.dot(&toward(&model, Forward)) <= 0.0 {
                        continue;
                    }
                    moved += after - p;
                }
            }
            let along = moved.dot(&toward(&model, expected));
            assert!(
                along > 0.5 * moved.norm(),
                "{name}: {} ({label}) moves its segments {moved:?}, not {}",
                joint.name,
                expected.name()
            );
            checked += 1;
        }
        assert!(checked >= 3, "{name}: {checked} joints checked");
    }
}

/// A mirror image through the sagittal plane (z -> -z) of a left limb's posture is the right
/// limb's at the same angles: the sensors mirror each other in every posture.
#[test]
fn right_limbs_mirror_left_limbs_at_equal_angles() {
    for name in ["upper-body", "full-body"] {
        let model = Model::builtin(name).unwrap();
        let chain = &model.chain;
        let index = |n: &str| chain.joints.iter().position(|j| j.name == n);
        // The root and the spine stay at zero (the sagittal plane stays put); each left joint
        // and its right twin take the same angle.
        let mut q = vec![0.0; chain.n_joints()];
        for (j, joint) in chain.joints.iter().enumerate() {
            if let Some(twin) = joint.name.strip_prefix('l').and_then(|rest| index(&format!("r{rest}"))) {
                let angle = 0.3 + 0.17 * j as f64;
                let angle = joint.range.map_or(angle, |(lo, hi)| lo + (angle % 1.0) * (hi - lo));
                q[j] = angle;
                q[twin] = angle;
            }
        }
        let mut pairs = 0;
        for (s, sensor) in chain.sensors.iter().enumerate() {
            let Some(twin) = sensor
                .name
                .strip_prefix('l')
                .and_then(|rest| chain.sensors.iter().position(|other| other.name == format!("r{rest}")))
            else {
                continue;
            };
            let (left, right) = (chain.sensor_pose(s, &q), chain.sensor_pose(twin, &q));
            let mirrored = left.translation.vector.component_mul(&Vector3::new(1.0, 1.0, -1.0));
            assert!((mirrored - right.translation.vector).norm() < 1e-9, "{name}: {} against its twin", sensor.name);
            pairs += 1;
        }
        assert_eq!(pairs, if name == "full-body" { 6 } else { 2 });
    }
}

/// arm5-left is arm5's mirror image: at equal angles each sensor sits at the mirror point
/// of arm5's (z -> -z), in postures over the joints' ranges.
#[test]
fn arm5_left_mirrors_arm5_at_equal_angles() {
    let (right, left) = (Model::builtin("arm5").unwrap(), Model::builtin("arm5-left").unwrap());
    for k in 0..20 {
        let q: Vec<f64> = right
            .chain
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let (lo, hi) = joint.range.unwrap();
                lo + ((0.37 * (k * 5 + j) as f64).sin() * 0.5 + 0.5) * (hi - lo)
            })
            .collect();
        for s in 0..right.chain.sensors.len() {
            let mirrored =
                right.chain.sensor_pose(s, &q).translation.vector.component_mul(&Vector3::new(1.0, 1.0, -1.0));
            let at = left.chain.sensor_pose(s, &q).translation.vector;
            assert!((mirrored - at).norm() < 1e-12, "posture {k}, sensor {s}: {mirrored:?} against {at:?}");
        }
    }
}

fn scenarios(model: &Model) -> Vec<Scenario> {
    let mut all = vec![
        Scenario::Static { pose: vec![0.0; model.chain.n_joints()] },
        Scenario::Functional,
        Scenario::Random { bandwidth: 0.5 },
    ];
    if model.chain.n_joints() == 5 {
        all.push(Scenario::Paper { gamma: 0.5 });
    }
    all
}

/// Every built-in model simulates in every scenario it can, and the random and functional
/// motion keep every joint within its range, on a tree as on a chain.
#[test]
fn every_builtin_model_simulates_within_its_ranges() {
    for name in BUILTIN_MODELS {
        let model = Model::builtin(name).unwrap();
        let n = model.chain.n_joints();
        for scenario in scenarios(&model) {
            let params = SimulationParams { duration: 60.0, rate_hz: 20.0, seed: 3, ..Default::default() };
            let sim = simulate(&model, &scenario, &params).unwrap_or_else(|e| panic!("{name} {scenario:?}: {e}"));
            assert_eq!(sim.truth.len(), sim.t.len() * 3 * n);
            assert!(sim.z.iter().all(|v| v.is_finite()), "{name} {scenario:?}: a reading is not finite");
            if matches!(scenario, Scenario::Paper { .. }) {
                continue;
            }
            for (j, joint) in model.chain.joints.iter().enumerate() {
                let q: Vec<f64> = sim.t.iter().enumerate().map(|(k, _)| sim.truth[k * 3 * n + j]).collect();
                if let Some((lo, hi)) = joint.range {
                    let (min, max) = q.iter().fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
                    assert!(
                        min >= lo - 1e-12 && max <= hi + 1e-12,
                        "{name} {scenario:?}: {} moves over [{:.1}, {:.1}] deg, outside its range [{:.1}, {:.1}]",
                        joint.name,
                        min.to_degrees(),
                        max.to_degrees(),
                        lo.to_degrees(),
                        hi.to_degrees()
                    );
                }
            }
            if matches!(scenario, Scenario::Random { .. }) {
                // Every joint moves: a whole body, not one limb.
                for j in 0..n {
                    let spread = sim.t.iter().enumerate().map(|(k, _)| sim.truth[k * 3 * n + j]);
                    let (min, max) = spread.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
                    assert!(
                        max - min > 0.1,
                        "{name}: joint {} hardly moves ({:.3} rad)",
                        model.chain.joints[j].name,
                        max - min
                    );
                }
            }
        }
    }
}

/// Mean RMSE [deg] of all joint angles after `from` seconds.
fn q_rmse_deg(sim: &Simulation, mean: &[f64], n: usize, from: f64) -> f64 {
    let rows: Vec<usize> = (0..sim.t.len()).filter(|&k| sim.t[k] >= from).collect();
    let sum: f64 = rows
        .iter()
        .map(|&k| (0..n).map(|j| (mean[k * 3 * n + j] - sim.truth[k * 3 * n + j]).powi(2)).sum::<f64>())
        .sum();
    (sum / (n * rows.len()) as f64).sqrt().to_degrees()
}

/// `duration` seconds of random motion of `model`, carried about on its free base.
fn carried(model: &Model, duration: f64, seed: u64) -> Simulation {
    let params = SimulationParams {
        duration,
        seed,
        base_motion: Some(BaseMotion { amplitude: 0.2, bandwidth: 0.8 }),
        ..Default::default()
    };
    simulate(model, &Scenario::Random { bandwidth: 0.5 }, &params).unwrap()
}

/// The means and standard deviations of `algorithm` over `sim`, from the start posture it fits
/// to the first 0.1 s.
fn tracked(
    model: &Arc<Model>,
    sim: &Simulation,
    algorithm: &str,
    filter: FilterParams,
) -> Result<(Vec<f64>, Vec<f64>), limbtrack_core::Error> {
    let chosen = Algorithm::named(algorithm, &model.chain, None, None)?;
    let mut tracker = Tracker::new(model.clone(), chosen, filter, Init::FromSamples { window: 0.1 }, None)?;
    let size = sim.t.len() * 3 * model.chain.n_joints();
    let (mut mean, mut std) = (vec![0.0; size], vec![0.0; size]);
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
    tracker.run(&sim.t, &sim.z, Some(out))?;
    Ok((mean, std))
}

/// The leaf-to-root sweep and the UKF track each body, carried about on its free base, from
/// the start posture they fit themselves, on a few seconds of random motion.
#[test]
fn the_bodies_are_tracked_by_the_sweep_and_the_ukf() {
    for name in ["upper-body", "full-body"] {
        let model = Arc::new(Model::builtin(name).unwrap());
        let n = model.chain.n_joints();
        let sim = carried(&model, 4.0, 5);
        for algorithm in ["s2s1", "ukf"] {
            let started = std::time::Instant::now();
            let (mean, _) = tracked(&model, &sim, algorithm, FilterParams::from_model(&model))
                .unwrap_or_else(|e| panic!("{name} {algorithm}: {e}"));
            let rmse = q_rmse_deg(&sim, &mean, n, 1.0);
            eprintln!("{name} {algorithm}: {rmse:.2} deg in {:.2?}", started.elapsed());
            // Measured 1.4-1.9 degrees.
            assert!(rmse < 3.0, "{name} {algorithm}: mean q RMSE {rmse:.2} deg");
        }
    }
}

/// The start fit of a carried body takes the base's acceleration for a tilt of the whole body
/// (on this seed the pelvis starts 6.7 degrees off in p3), which no reading of one instant
/// tells apart. The leaf-to-root sweep must leave that tilt as open as the UKF does, each of
/// its messages linearized at the step's prior. Linearized at the belief the messages before
/// it had moved, the sweep's pelvis error over the last second was 306 times its reported
/// variance (per angle), the UKF's 46, and its q RMSE after the first second 1.88 degrees
/// against the UKF's 1.40; at the prior they are 30 and 1.16 (measured).
#[test]
fn the_sweep_is_no_surer_of_a_carried_pelvis_than_the_ukf() {
    let model = Arc::new(Model::builtin("full-body").unwrap());
    let n = model.chain.n_joints();
    let sim = carried(&model, 3.0, 4);
    let rows = sim.t.len();
    let last = (0..rows).filter(|&k| sim.t[k] > sim.t[rows - 1] - 1.0).collect::<Vec<_>>();
    let run = |algorithm: &str| {
        let mut filter = FilterParams::from_model(&model);
        filter.set_gyr_bias_walk(&model, limbtrack_core::estimators::DEFAULT_GYR_BIAS_WALK);
        let (mean, std) = tracked(&model, &sim, algorithm, filter).unwrap();
        // The pelvis's three angles, in standard deviations of their error.
        let pelvis: f64 = last
            .iter()
            .flat_map(|&k| (0..3).map(move |j| (k, j)))
            .map(|(k, j)| ((mean[k * 3 * n + j] - sim.truth[k * 3 * n + j]) / std[k * 3 * n + j]).powi(2))
            .sum::<f64>()
            / (3 * last.len()) as f64;
        (pelvis, q_rmse_deg(&sim, &mean, n, 1.0))
    };
    let ((sweep_nees, sweep_rmse), (ukf_nees, ukf_rmse)) = (run("s2s1"), run("ukf"));
    eprintln!("pelvis NEES per angle: s2s1 {sweep_nees:.1}, ukf {ukf_nees:.1}; q RMSE s2s1 {sweep_rmse:.3}, ukf {ukf_rmse:.3} deg");
    assert!(
        sweep_nees < 1.5 * ukf_nees,
        "the sweep is surer of the pelvis than the UKF: {sweep_nees:.1} against {ukf_nees:.1}"
    );
    assert!(sweep_rmse < 1.2 * ukf_rmse, "q RMSE: s2s1 {sweep_rmse:.3}, ukf {ukf_rmse:.3} deg");
}

/// A body's root (the pelvis) leans and turns half as far as its limbs swing, and a chain
/// on a base that stays put has no root to spare: arm5's shoulder moves as far as its elbow.
#[test]
fn the_root_moves_half_as_far_as_a_limb() {
    let peak = |name: &str, joint: &str| {
        let model = Model::builtin(name).unwrap();
        let n = model.chain.n_joints();
        let j = model.chain.joints.iter().position(|x| x.name == joint).unwrap();
        let params = SimulationParams { duration: 120.0, rate_hz: 10.0, seed: 8, ..Default::default() };
        let sim = simulate(&model, &Scenario::Random { bandwidth: 0.5 }, &params).unwrap();
        // These joints' relaxed posture, the centre of their motion, is q = 0.
        (0..sim.t.len()).map(|k| sim.truth[k * 3 * n + j].abs()).fold(0.0, f64::max)
    };
    for joint in ["p1", "p2", "p3"] {
        let (root, limb) = (peak("full-body", joint), peak("full-body", "lsh1"));
        assert!(root <= 0.25 + 1e-9 && root > 0.1, "{joint}: peak {root:.3} rad");
        assert!(limb > 0.25, "lsh1: peak {limb:.3} rad");
    }
    assert!(peak("arm5", "q1") > 0.25);
}
