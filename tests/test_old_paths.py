"""Every module path of the package before it was grouped by concept still imports, and
still offers every public name it had (its ``__all__`` and what it defined without a leading
underscore), for one release: the lists below were taken from the
flat modules once and are not to be derived again. New code imports from the new homes, never
from these paths."""

import ast
import importlib
from pathlib import Path

import pytest

import limbtrack

PACKAGE = Path(__file__).resolve().parent.parent / "python" / "limbtrack"


def _paths(text):
    """``path: names`` lines, the names going on over indented lines."""
    paths = {}
    for line in text.strip().splitlines():
        if not line.startswith(" "):
            path, _, line = line.partition(":")
            paths[path] = []
        paths[path] += line.split()
    return paths


#: Each old module path and the public names it offered.
OLD_PATHS = _paths("""
limbtrack.alignment: evaluate_aligned time_offset
limbtrack.batch: FileResult expand_inputs output_paths track_files
limbtrack.broad: BENCHMARK_COLUMNS BroadResult BroadSettings LATENCY OrientationErrors
    OrientationScore TrialRun benchmark_and_report carried_ahead format_table
    gimbal_lock_fraction orientation_errors plot_errors run_benchmark save_results
    score_orientation track_trial trial_files vqf_orientation
limbtrack.calibration: ACC_SCALE_TOLERANCE MAX_NORM_MISFIT MIN_DIRECTION_SPREAD
    MIN_REST_SAMPLES MagCalibration REST_NOISE_FACTOR align_heading apply_calibration
    detect_rest estimate_dip fit_ellipsoid gyro_bias heading_offset hinge_axes
    mounting_from_axis mounting_from_functional mounting_from_poses wahba with_dip
limbtrack.chains: limbed_tree serial_chain
limbtrack.checks: Finding InputWarning ReadingChecks check_readings leave_out
limbtrack.clinical: ARM5 ARM5_LEFT CHAINS CONVENTIONS ClinicalAngles FULL_BODY ISB_ANGLES
    IsbChain IsbJoint SEQUENCES UPPER_BODY clinical_angles isb_angle_names isb_angles isb_chain
    save_angles
limbtrack.cluster: track_files_on_cluster
limbtrack.convert: ConvertWarning Input convert read_sensors
limbtrack.evaluation: Evaluation OrientationEvaluation correlation evaluate
    evaluate_orientation rmse text_table wrap_angle
limbtrack.experiment: Condition EM_ROUNDS ESTIMATORS Example LEVEL ModelDefaults QUANTITIES
    Result Run SMOOTHED SMOOTHED_EM SWEEPS Spread Sweep SweepResult TWICE Table model_defaults
    nees nees_band nees_table per_joint_table report run_sweep run_synthetic runs_table
    smoothed spread sweep_tables table_one to_markdown wrap_angle write_outputs
limbtrack.formats: BY_EXTENSION SOURCES format_of source_format_of write_table
limbtrack.formats.apdm: DATASETS DESCRIPTION NAME SIGNATURE UNITS detect read
limbtrack.formats.csv: read_blocks table_writer
limbtrack.formats.mapping: ColumnMapping DEFAULT_UNITS DESCRIPTION NAME detect load_mapping
    read
limbtrack.formats.mot: PELVIS_TRANSLATION ground_position read_blocks table_writer write_angles
limbtrack.formats.opensim: joint_angles_only read_blocks table_writer write_rows
limbtrack.formats.parquet: ROW_GROUP read_blocks table_writer
limbtrack.formats.sources: CHANNELS ConvertWarning Input ReadOptions SensorStream assemble
    in_si triples unwrapped xsens_channels
limbtrack.formats.sto: IMU_SUFFIX read_blocks table_writer write_angles
limbtrack.formats.table: BLOCK_ROWS Header MAX_LINE RecordingError abbreviated bad_value
    bounded_lines check_names first_out_of_order float_arrays from_arrow is_number
    line_too_long row_blocks to_arrow whole
limbtrack.formats.text: TextTable read_text_table
limbtrack.formats.units: ACC_UNITS FIELD_UNITS GYR_UNITS MAG_UNITS NORMALIZED STANDARD_GRAVITY
    TIME_UNITS channel_factor check_mag_unit field_scale parse_field_strength unwrap
limbtrack.formats.xsens_dot: CLOCK_WRAP DESCRIPTION NAME TICKS_PER_SECOND UNITS detect read
limbtrack.formats.xsens_mt: CLOCK_WRAP COUNTER_WRAP DESCRIPTION NAME TICKS_PER_SECOND UNITS
    detect read
limbtrack.io: AXES BASE_COLUMNS CHANNELS Estimate IgnoredColumnsWarning PathOrFile Recording
    RecordingError STD_SUFFIX Terminated angles_of estimate_writer file_identity fit_note
    fitting_models joints_of load_estimate load_recording load_trajectory load_truth
    measurement_indices model_of open_output recording_blocks same_file save_estimate
    save_recording save_truth signals_raise stdout_stream table_columns writes_rows
limbtrack.lab: lab_axes
limbtrack.live: DEFAULT_TIMEOUT GAP_FACTOR GONE_CHECK INPUT_TYPE LINGER LiveReport LiveWarning
    NOTE_INTERVAL OUTPUT_TYPE POLL ReplayReport STEPS_SEEN WRITE_INTERVAL channel_labels
    estimate_channels replay require_pylsl track_live
limbtrack.model: Model ModelWarning default_algorithm is_tree load_model model_file model_names
    warn_unobserved
limbtrack.orientation: OrientationErrors earth_from_base frame_parents frame_poses
    frame_rotations joint_axis orientation_errors quat_about quat_angle quat_conj
    quat_from_matrix quat_mul quat_normalize quat_to_matrix rotate sensor_orientation
    sensor_pose sensor_poses sensor_positions vertical
limbtrack.params: ALGORITHMS TrackerParams
limbtrack.plots: COINCIDE COLORS DASHES MARKERS SMOOTHING plot_errors_over_time plot_sweep
    plot_tracking require_matplotlib
limbtrack.preprocess: field_trust gyro_frames stabilized_lowpass
limbtrack.readers: BroadTrial QMT_LEFT_ARM QMT_RIGHT_ARM QUAT_COLUMNS Reference load_broad
    load_qmt load_reference save_reference
limbtrack.repeats: IN_FULL Repeats
limbtrack.simulation: SCENARIOS simulate
limbtrack.spec: model_from_spec model_spec with_field with_sensor_rotation without_channel
    without_channels
limbtrack.streams: PathOrFile Terminated file_identity open_input open_output
    open_seekable_input output_folder output_path output_target same_file signals_raise
    stdout_stream write_behind
limbtrack.tracking: CHUNK_SIZE Estimate MANY_ROUNDS ReacquisitionWarning Tracker
    estimate_process_noise left_out_note missing_note reacquisition_notes track track_arrays
    track_file
limbtrack.view: ACC_SCALE APPLICATION AXIS_LENGTH COLORS ChainGeometry LiveView MAG_SCALE
    SIGMAS chain_geometry entity_paths plot_chain position_covariance require_rerun write_view
""")

#: What ``import limbtrack`` offered (its ``__all__``).
TOP_LEVEL = [
    "ALGORITHMS", "Estimate", "Evaluation", "Model", "Recording", "RecordingError", "SCENARIOS",
    "Tracker", "TrackerParams", "TrackingError", "correlation", "evaluate", "load_estimate",
    "load_model", "load_recording", "load_truth", "rmse", "save_estimate", "save_recording",
    "save_truth", "simulate", "track", "track_arrays",
]

#: The old modules that are thin modules (or, for the formats, a package) at the old path now.
SHIMS = {path for path in OLD_PATHS
         if path.startswith("limbtrack.formats")
         or not (PACKAGE.joinpath(*path.split(".")[1:]) / "__init__.py").exists()}

#: The old modules that are packages now, whose ``__init__`` offers the old module's names.
PACKAGES = set(OLD_PATHS) - SHIMS


@pytest.mark.parametrize("path", sorted(OLD_PATHS))
def test_an_old_module_path_offers_its_names(path):
    module = importlib.import_module(path)
    missing = [name for name in OLD_PATHS[path] if not hasattr(module, name)]
    assert not missing, f"{path} no longer offers {', '.join(missing)}"


def test_the_top_level_offers_its_names():
    missing = [name for name in TOP_LEVEL + ["track", "Tracker"] if not hasattr(limbtrack, name)]
    assert not missing
    assert limbtrack.tracking.track is limbtrack.track


def test_an_old_formats_module_is_the_new_one():
    for path in (p for p in OLD_PATHS if p.startswith("limbtrack.formats.")):
        new = path.replace("limbtrack.formats", "limbtrack.io.formats")
        assert importlib.import_module(path) is importlib.import_module(new), path


def _old_imports(path):
    """The old paths a file imports names from (a package's own submodules aside)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found += [(node.module, a.name) for a in node.names]
    out = []
    for module, name in found:
        if module in SHIMS:
            out.append(module)
        elif module == "limbtrack" and f"limbtrack.{name}" in SHIMS:
            out.append(f"limbtrack.{name}")
        elif module in PACKAGES and name is not None and not (
                PACKAGE.joinpath(*module.split(".")[1:], name + ".py").exists()
                or PACKAGE.joinpath(*module.split(".")[1:], name).is_dir()):
            out.append(f"{module} ({name})")
    return out


def test_new_code_and_the_tests_import_from_the_new_homes():
    shim_files = {PACKAGE.joinpath(*p.split(".")[1:]).with_suffix(".py") for p in SHIMS}
    shim_files |= {PACKAGE.joinpath(*p.split(".")[1:], "__init__.py") for p in PACKAGES}
    shim_files.add(PACKAGE / "formats" / "__init__.py")
    files = [p for p in PACKAGE.rglob("*.py") if p not in shim_files]
    files += [p for p in Path(__file__).parent.glob("*.py") if p.name != Path(__file__).name]
    offenders = {str(p): _old_imports(p) for p in files}
    assert not {p: o for p, o in offenders.items() if o}
