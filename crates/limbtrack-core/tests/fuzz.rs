//! Seeded random inputs to the model loader and the tracker. The property: an error, or a
//! model that works and estimates that are finite; never a panic, never a non-finite number
//! reported as an estimate. LIMBTRACK_FUZZ_CASES sets the number of cases of each test
//! (default 150) and LIMBTRACK_FUZZ_SEED the first seed, for longer runs (docs/conventions.md).

use limbtrack_core::estimators::{Algorithm, ALGORITHMS};
use limbtrack_core::model::ModelSpec;
use limbtrack_core::simulate::{simulate, Scenario, SimulationParams};
use limbtrack_core::tracker::{Init, Outputs, Tracker};
use limbtrack_core::{FilterParams, Model};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

fn setting(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Runs `case` for each seed, and fails with every seed whose case panicked or broke the
/// property, so that one run reports all of them.
fn for_each_seed(what: &str, case: impl Fn(u64) -> Result<(), String>) {
    let (first, cases) = (setting("LIMBTRACK_FUZZ_SEED", 0), setting("LIMBTRACK_FUZZ_CASES", 150));
    let mut failures = Vec::new();
    for seed in first..first + cases {
        match catch_unwind(AssertUnwindSafe(|| case(seed))) {
            Ok(Ok(())) => {}
            Ok(Err(broken)) => failures.push(format!("seed {seed}: {broken}")),
            Err(payload) => {
                let message = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_default();
                failures.push(format!("seed {seed}: panic: {message}"));
            }
        }
    }
    assert!(failures.is_empty(), "{what}: {} of {cases} cases failed:\n{}", failures.len(), failures.join("\n"));
}

/// Numbers at the edges: zero, signs, the tiny and the huge, the non-finite.
const ODD: [f64; 12] =
    [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, f64::MAX, f64::MIN_POSITIVE, f64::NAN, f64::INFINITY, -1.0, 1e155];

fn odd_number(rng: &mut impl Rng) -> f64 {
    odd_number_below(rng, f64::INFINITY)
}

/// [`odd_number`] with the finite ones of magnitude `limit` and beyond left out.
fn odd_number_below(rng: &mut impl Rng, limit: f64) -> f64 {
    if rng.random_bool(0.6) {
        let odd: Vec<f64> = ODD.into_iter().filter(|v| !(v.abs() >= limit && v.is_finite())).collect();
        odd[rng.random_range(0..odd.len())]
    } else {
        rng.random_range(-100.0..100.0)
    }
}

fn arm5_spec() -> ModelSpec {
    Model::builtin("arm5").unwrap().spec
}

/// arm5 with a few of its numbers, names, frames and channels changed at random.
fn mutated_spec(rng: &mut impl Rng) -> ModelSpec {
    let mut spec = arm5_spec();
    for _ in 0..rng.random_range(1..4) {
        let j = rng.random_range(0..spec.joints.len());
        let s = rng.random_range(0..spec.sensors.len());
        match rng.random_range(0..12) {
            0 => spec.gravity[rng.random_range(0..3)] = odd_number(rng),
            1 => spec.field[rng.random_range(0..3)] = odd_number(rng),
            2 => spec.noise.jerk = Some(odd_number(rng)),
            3 => spec.noise.acc = Some(odd_number(rng)),
            4 => spec.joints[j].a = odd_number(rng),
            5 => spec.joints[j].alpha_deg = odd_number(rng),
            6 => spec.joints[j].range_deg = Some([odd_number(rng), odd_number(rng)]),
            7 => spec.sensors[s].position[rng.random_range(0..3)] = odd_number(rng),
            8 => spec.sensors[s].rotation = Some([odd_number(rng), odd_number(rng), odd_number(rng), odd_number(rng)]),
            9 => {
                let all = ["gyr", "acc", "mag", "acc", "x"];
                let count = rng.random_range(0..4);
                spec.sensors[s].channels =
                    Some((0..count).map(|_| all[rng.random_range(0..all.len())].to_string()).collect());
            }
            10 => spec.sensors[s].frame = ["base", "q1", "q9", "", "q5"][rng.random_range(0..5)].to_string(),
            _ => {
                if rng.random_bool(0.5) && spec.joints.len() > 1 {
                    spec.joints.remove(j);
                } else {
                    spec.joints[j].parent = Some(["base", "q1", "q5", "nowhere"][rng.random_range(0..4)].to_string());
                }
            }
        }
    }
    spec
}

/// The TOML text of `spec` with a random span cut out, repeated or replaced by junk.
fn mangled_text(rng: &mut impl Rng, text: &str) -> String {
    let mut bytes = text.as_bytes().to_vec();
    for _ in 0..rng.random_range(1..4) {
        let a = rng.random_range(0..bytes.len());
        let b = (a + rng.random_range(0..40)).min(bytes.len());
        match rng.random_range(0..3) {
            0 => {
                bytes.drain(a..b);
            }
            1 => {
                let copy = bytes[a..b].to_vec();
                bytes.splice(a..a, copy);
            }
            _ => {
                let junk: Vec<u8> =
                    (0..rng.random_range(1..6)).map(|_| b"=[]\"'#.,0e-9\n nan"[rng.random_range(0..17)]).collect();
                bytes.splice(a..b, junk);
            }
        }
        if bytes.is_empty() {
            break;
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Tracks `t`, `z` with `model`; Ok when the tracker refuses them or every estimate it
/// reports is finite.
fn tracked(model: &Arc<Model>, t: &[f64], z: &[f64], algorithm: &str, skip_missing: bool) -> Result<(), String> {
    let Ok(algorithm) = Algorithm::named(algorithm, &model.chain, None, None) else { return Ok(()) };
    let init = Init::FromSamples { window: 0.1 };
    let Ok(mut tracker) = Tracker::new(model.clone(), algorithm, FilterParams::from_model(model), init, None) else {
        return Ok(());
    };
    tracker.set_skip_missing(skip_missing);
    let width = 3 * model.chain.n_joints();
    let (mut mean, mut std) = (vec![0.0; t.len() * width], vec![0.0; t.len() * width]);
    let outputs = Outputs { mean: &mut mean, std: &mut std, cov: None, rejected: None, bias: None, base: None };
    if tracker.run(t, z, Some(outputs)).is_err() {
        return Ok(());
    }
    match mean.iter().chain(&std).position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(format!(
            "estimate {k} of {} is {}",
            mean.len(),
            if k < mean.len() { mean[k] } else { std[k - mean.len()] }
        )),
    }
}

fn short_recording(model: &Model, seed: u64) -> Option<(Vec<f64>, Vec<f64>)> {
    let params = SimulationParams { duration: 0.3, seed, ..Default::default() };
    let sim = simulate(model, &Scenario::Random { bandwidth: 1.0 }, &params).ok()?;
    Some((sim.t, sim.z))
}

#[test]
fn random_models_load_or_are_refused_and_loaded_ones_track() {
    let arm5_text = Model::builtin("arm5").unwrap().to_toml();
    for_each_seed("model files", |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let text = match rng.random_range(0..3) {
            0 => mangled_text(&mut rng, &arm5_text),
            _ => match toml::to_string(&mutated_spec(&mut rng)) {
                Ok(text) => text,
                Err(_) => return Ok(()),
            },
        };
        let Ok(model) = Model::from_toml(&text) else { return Ok(()) };
        let again =
            Model::from_toml(&model.to_toml()).map_err(|e| format!("a loaded model does not read back: {e}"))?;
        if again.chain != model.chain {
            return Err("a loaded model reads back as another chain".into());
        }
        let model = Arc::new(model);
        let Some((t, z)) = short_recording(&model, seed) else { return Ok(()) };
        tracked(&model, &t, &z, ALGORITHMS[rng.random_range(0..4)], rng.random_bool(0.5))
    });
}

/// Random readings with odd values below `limit` in magnitude (or non-finite) put in.
fn random_readings(limit: f64) {
    let model = Arc::new(Model::builtin("arm5").unwrap());
    for_each_seed("readings", |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut t, mut z) = short_recording(&model, seed).expect("arm5 simulates");
        for _ in 0..rng.random_range(1..6) {
            let k = rng.random_range(0..z.len());
            z[k] = odd_number_below(&mut rng, limit);
            if rng.random_bool(0.3) {
                // A whole channel at once, as a dead or saturated sensor gives.
                let row = k / 18 * 18 + (k % 18) / 3 * 3;
                let value = z[k];
                z[row..row + 3].fill(value);
            }
        }
        if rng.random_bool(0.2) {
            let k = rng.random_range(0..t.len());
            t[k] = odd_number(&mut rng);
        }
        tracked(&model, &t, &z, ALGORITHMS[rng.random_range(0..4)], rng.random_bool(0.5))
    });
}

#[test]
fn random_readings_are_refused_or_give_finite_estimates() {
    random_readings(1e150);
}

/// Readings up to f64::MAX: the filter's update squares them into infinities; the update
/// then refuses the sample rather than report a NaN estimate.
#[test]
fn random_readings_up_to_the_largest_double_are_refused_or_give_finite_estimates() {
    random_readings(f64::INFINITY);
}
