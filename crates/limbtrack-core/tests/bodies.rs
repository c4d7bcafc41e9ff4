//! The built-in body models: the neutral posture stands upright by forward kinematics, the
//! right limbs mirror the left ones; every built-in model simulates within its ranges, and
//! the bodies are tracked.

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

/// Height above the pelvis (or torso) origin: the base frame's x points along gravity.
fn up(model: &Model, p: Vector3<f64>) -> f64 {
    -p.dot(&Vector3::from(model.spec.gravity).normalize())
}

#[test]
fn the_full_body_stands_upright_at_its_neutral_posture() {
    let model = Model::builtin("full-body").unwrap();
    assert_eq!((model.chain.n_joints(), model.chain.sensors.len()), (33, 15));
    assert!(model.base.is_some(), "a body walks about: its base is free");
    let at = neutral(&model);
    // de Leva's thigh and shank (0.424 + 0.436 m) below the hip joint centres, feet on
    // either side of the midline (z to the left).
    for (side, sign) in [("l", 1.0), ("r", -1.0)] {
        let foot = at(&format!("{side}foot"));
        assert!((up(&model, foot) + 0.92).abs() < 0.03, "{side}foot at {foot:?}");
        assert!(sign * foot.z > 0.05, "{side}foot on its side: {foot:?}");
        let (thigh, shank) = (at(&format!("{side}thigh")), at(&format!("{side}shank")));
        assert!(up(&model, thigh) > up(&model, shank) && up(&model, shank) > up(&model, foot));
        // The hands hang at the sides, near hip height, outside the thighs.
        let hand = at(&format!("{side}hand"));
        assert!(up(&model, hand).abs() < 0.1, "{side}hand at {hand:?}");
        assert!(sign * hand.z > 0.18, "{side}hand at the side: {hand:?}");
        let (upper, fore) = (at(&format!("{side}upperarm")), at(&format!("{side}forearm")));
        assert!(up(&model, upper) > up(&model, fore) && up(&model, fore) > up(&model, hand));
    }
    let (head, sternum, pelvis) = (at("head"), at("sternum"), at("pelvis"));
    assert!(up(&model, head) > 0.7 && up(&model, head) < 0.9, "head at {head:?}");
    assert!(up(&model, sternum) > 0.3 && up(&model, sternum) < up(&model, head));
    assert!(pelvis.norm() < 0.2, "pelvis sensor near the pelvis origin: {pelvis:?}");
    // Sternum and forehead on the front (y forward), the pelvis sensor on the back.
    assert!(sternum.y > 0.05 && head.y > 0.05 && pelvis.y < -0.05);
}

#[test]
fn the_upper_body_hangs_its_arms_from_a_floating_torso() {
    let model = Model::builtin("upper-body").unwrap();
    assert_eq!((model.chain.n_joints(), model.chain.sensors.len()), (13, 5));
    assert!(model.base.is_some());
    let at = neutral(&model);
    for (side, sign) in [("l", 1.0), ("r", -1.0)] {
        let (upper, fore) = (at(&format!("{side}upperarm")), at(&format!("{side}forearm")));
        assert!(up(&model, upper) < -0.1 && up(&model, fore) < up(&model, upper) - 0.2, "{side}: {upper:?} {fore:?}");
        assert!(sign * upper.z > 0.18 && sign * fore.z > 0.18);
    }
    assert!(at("sternum").y > 0.05);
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
    let out = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None };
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
        filter.set_gyr_bias_walk(&model, limbtrack_core::tracker::DEFAULT_GYR_BIAS_WALK);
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
