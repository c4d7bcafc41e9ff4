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

#[test]
fn a_field_along_gravity_is_refused_where_a_magnetometer_reads_it() {
    let base = Model::builtin("arm5").unwrap().to_toml();
    let vertical =
        base.replacen("field = [0.848048096156426, 0.529919264233205, 0.0]", "field = [1.0, 0.0, 0.0001]", 1);
    assert_ne!(vertical, base);
    let message = error_of(&vertical);
    assert!(message.contains("off the line of gravity") && message.contains("--no-mag"), "{message}");
    let upward = base.replacen("field = [0.848048096156426, 0.529919264233205, 0.0]", "field = [-1.0, 0.0, 0.0]", 1);
    assert!(error_of(&upward).contains("0.00 degrees off the line of gravity"));
    // Without a magnetometer the field is never read.
    let no_mag = vertical.replace("[[sensor]]", "[[sensor]]\nchannels = [\"gyr\", \"acc\"]");
    Model::from_toml(&no_mag).unwrap();
}

#[test]
fn a_model_file_names_its_base_axes_or_is_refused_as_a_mirror() {
    let base = Model::builtin("arm5").unwrap().to_toml();
    assert!(base.contains("axes = [\"down\", \"forward\", \"right\"]"), "{base}");
    let mirrored = base.replacen("\"right\"]", "\"left\"]", 1);
    assert!(error_of(&mirrored).contains("left-handed"));
    // Users' files without the key load as before.
    let without = base.replacen("axes = [\"down\", \"forward\", \"right\"]", "", 1);
    assert!(Model::from_toml(&without).unwrap().anatomy.is_none());
}

/// A joint whose rate turns no sensor (one past the last sensor, or one of two parallel
/// hinges that a single sensor follows) is named; every built-in model observes all its joints.
#[test]
fn joints_no_sensor_turns_with_are_named() {
    for name in limbtrack_core::model::BUILTIN_MODELS {
        let model = Model::builtin(name).unwrap();
        assert_eq!(model.chain.unobserved_joints(), Vec::<usize>::new(), "{name}");
    }
    let arm5 = Model::builtin("arm5").unwrap().to_toml();
    // Without the forearm sensor, the elbow and the forearm's rotation turn nothing.
    let cut = arm5.find("[[sensor]]\nname = \"forearm\"").unwrap();
    let upper_only = Model::from_toml(&arm5[..cut]).unwrap();
    assert_eq!(upper_only.chain.unobserved_joints(), vec![3, 4]);
    // The forearm's sensor on the elbow's frame, before the forearm's rotation.
    let on_elbow = arm5.replacen("frame = \"q5\"", "frame = \"q4\"", 1);
    assert_eq!(Model::from_toml(&on_elbow).unwrap().chain.unobserved_joints(), vec![4]);
}
