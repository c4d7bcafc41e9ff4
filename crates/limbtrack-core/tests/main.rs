//! The integration tests as one binary (see Cargo.toml): each file beside this one is a module
//! of it, and tests/common/ what several of them share.

mod common;

mod bodies;
mod exclusion;
mod free_base;
mod fuzz;
mod gating;
mod gaussian_forms;
mod gyro_bias;
mod initialization;
mod jerk_em;
mod linear_gaussian;
mod magnetometer;
mod measurement_model;
mod messages;
mod model_files;
mod mounting;
mod process_model;
mod reacquisition;
mod settings;
mod simulator_artefacts;
mod smoothing;
mod tracking;

/// With `autotests = false` Cargo builds no file here on its own, so a test file not named
/// above would never run.
#[test]
fn every_test_file_is_built() {
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests");
    let main = std::fs::read_to_string(here.join("main.rs")).unwrap();
    for entry in std::fs::read_dir(&here).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        let Some(module) = name.strip_suffix(".rs") else { continue };
        if module == "main" || module == "no_allocation" {
            continue;
        }
        assert!(main.contains(&format!("\nmod {module};\n")), "tests/{name} is not a module of tests/main.rs");
    }
}
