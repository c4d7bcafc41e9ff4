//! Model files: the built-in arm5 round-trips, malformed files give located errors.

use limbtrack_core::Model;

fn error_of(text: &str) -> String {
    Model::from_toml(text).unwrap_err().to_string()
}

#[test]
fn arm5_round_trips_through_toml() {
    let model = Model::builtin("arm5").unwrap();
    let again = Model::from_toml(&model.to_toml()).unwrap();
    assert_eq!(model, again);
    assert_eq!(model.measurement_columns()[0], "upperarm_gyr_x");
    assert_eq!(model.measurement_columns()[17], "forearm_mag_z");
    assert_eq!(model.state_columns()[5], "dq1");
}

#[test]
fn syntax_errors_name_line_and_column() {
    let text = Model::builtin("arm5").unwrap().to_toml().replacen("d = 0.3", "d = 0.3.1", 1);
    let message = error_of(&text);
    assert!(message.starts_with("line "), "{message}");
    assert!(message.contains("column"), "{message}");
}

#[test]
fn unknown_keys_are_rejected_with_their_location() {
    let text = Model::builtin("arm5").unwrap().to_toml().replacen("alpha_deg", "alfa_deg", 1);
    let message = error_of(&text);
    assert!(message.contains("alfa_deg") && message.starts_with("line "), "{message}");
}

#[test]
fn semantic_errors_name_the_joint_or_sensor() {
    let base = Model::builtin("arm5").unwrap().to_toml();
    let message = error_of(&base.replacen("frame = \"q3\"", "frame = \"q9\"", 1));
    assert!(message.contains("sensor 'upperarm'") && message.contains("'q9'"), "{message}");
    let message = error_of(&base.replacen("gyr = 0.01", "gyr = -1.0", 1));
    assert!(message.contains("noise.gyr must be a positive number"), "{message}");
    let message = error_of(&base.replacen("name = \"forearm\"", "name = \"upperarm\"", 1));
    assert!(message.contains("used twice"), "{message}");
    let message = Model::builtin("arm7").unwrap_err().to_string();
    assert!(message.contains("arm5"), "{message}");
}

#[test]
fn opensim_coordinates_default_to_joint_names_and_must_be_distinct() {
    let base = Model::builtin("arm5").unwrap().to_toml();
    assert_eq!(Model::builtin("arm5").unwrap().opensim_coordinates()[0], "q1");
    let named = base.replacen("name = \"q4\"", "name = \"q4\"\nopensim_coordinate = \"elbow_flexion\"", 1);
    let model = Model::from_toml(&named).unwrap();
    assert_eq!(model.opensim_coordinates(), ["q1", "q2", "q3", "elbow_flexion", "q5"]);
    assert_eq!(Model::from_toml(&model.to_toml()).unwrap(), model);
    let message = error_of(&base.replacen("name = \"q4\"", "name = \"q4\"\nopensim_coordinate = \"q1\"", 1));
    assert!(message.contains("joint 'q4'") && message.contains("'q1'"), "{message}");
    let message = error_of(&base.replacen("name = \"q4\"", "name = \"q4\"\nopensim_coordinate = \"elbow flexion\"", 1));
    assert!(message.contains("without spaces"), "{message}");
}
