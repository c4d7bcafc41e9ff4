"""`limbtrack convert`: Xsens MT Manager and DOT exports, APDM files and mapped tables into
limbtrack recordings. The vendor files are written from the published layouts
(tests/vendor_exports.py), and OpenSim's own Xsens reader reads the same files."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import limbtrack
from helpers import run
from limbtrack.body.spec import without_channel
from limbtrack.io.convert import convert, load_qmt
from limbtrack.io.formats.qmt import QMT_FULL_BODY
from limbtrack.io.formats.sources import ConvertWarning
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.formats.units import STANDARD_GRAVITY, channel_factor, field_scale, unwrap
from limbtrack.tracking.checks import check_readings
from vendor_exports import SENSORS, apdm_file, block, cell, dot_files, mt_files, write_xsens_dot

ARM5 = limbtrack.Model.builtin("arm5")


@pytest.fixture(scope="module")
def simulated():
    recording, _ = limbtrack.simulate(ARM5, "paper", duration=3.0, seed=4)
    return recording


def test_units_convert_by_their_definitions():
    assert channel_factor("gyr", "deg/s") * 180.0 == math.pi
    assert channel_factor("acc", "g") == STANDARD_GRAVITY == 9.80665
    assert field_scale("Gauss", (48.0, "uT"), np.zeros((1, 3)), 1.0) == 1 / 0.48
    assert field_scale("uT", (0.48, "Gauss"), np.zeros((1, 3)), 2.0) == 2.0 / 48.0
    readings = np.array([[30.0, 40.0, 0.0], [0.0, 0.0, 60.0], [0.0, 0.0, 40.0]])
    assert field_scale("uT", None, readings, 1.0) == 1 / 50.0
    with pytest.raises(ValueError, match="does not convert to normalized"):
        field_scale("normalized", (48.0, "uT"), readings, 1.0)
    with pytest.raises(ValueError, match="unknown gyr unit 'rpm'"):
        channel_factor("gyr", "rpm")


def test_a_counter_unwraps_and_a_step_back_is_found():
    raw = np.array([65534, 65535, 0, 1, 3])
    assert unwrap(raw, 65536)[0].tolist() == [65534, 65535, 65536, 65537, 65539]
    assert unwrap(raw, 65536)[1] is None
    assert unwrap(np.array([5, 6, 6, 7]), 65536)[1] == 2
    assert unwrap(np.array([5, 6, 4, 7]), 65536)[1] == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert unwrap(np.array([-1e308, 1e308, 5.0]), 65536)[1] == 1


def test_xsens_mt_exports_give_back_the_recording_they_were_made_from(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated)
    out = tmp_path / "rec.csv"
    # Mag in Xsens' arbitrary units, 1.2 at this site: --field-strength 1.2 makes it the
    # model's unit-free direction again.
    result = run("convert", f"upperarm={paths['upperarm']}", f"forearm={paths['forearm']}",
                 "--field-strength", "1.2", "-o", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    again = limbtrack.load_recording(out, ARM5)
    # Counter and clock wrapped; SampleTimeFine's 100 µs ticks give t = k / 100 exactly.
    np.testing.assert_array_equal(again.t, simulated.t)
    for sensor in SENSORS:
        for channel in ("gyr", "acc"):
            np.testing.assert_array_equal(block(again, sensor, channel),
                                          block(simulated, sensor, channel))
        np.testing.assert_allclose(block(again, sensor, "mag"), block(simulated, sensor, "mag"),
                                   rtol=1e-15, atol=0)
    # Tracked, the converted file gives the estimate of the simulated one, to the last digit
    # its magnetometers' rounding leaves.
    original = tmp_path / "original.csv"
    limbtrack.save_recording(original, simulated)
    a = run("track", original, "-o", tmp_path / "a.csv")
    b = run("track", out, "-o", tmp_path / "b.csv")
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    est_a = limbtrack.load_estimate(tmp_path / "a.csv")
    est_b = limbtrack.load_estimate(tmp_path / "b.csv")
    np.testing.assert_allclose(est_b.mean, est_a.mean, rtol=0, atol=1e-9)


def test_xsens_mt_samples_one_sensor_lost_are_left_out_and_counted(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated, drop=(10, 11, 150), gyr_deg=True,
                     text=lambda v: f"{v:.6f}")
    with pytest.warns(ConvertWarning, match=r"'00B421E6' of .*: 3 of 300 samples have no "
                      "counterpart in every other sensor and are left out"):
        recording = convert(list(paths.values()), ARM5, units={"gyr": "deg/s"},
                            names={"upperarm": "00B421E6", "forearm": "00B421ED"})
    keep = np.setdiff1d(np.arange(len(simulated)), [10, 11, 150])
    np.testing.assert_array_equal(recording.t, simulated.t[keep])
    # What the file says, to its 6 decimals, times pi / 180: the unit, converted exactly.
    text = paths["forearm"].read_text().splitlines()
    header = text[7].split("\t")
    rows = [line.split("\t") for line in text[8:]]
    gyr_x = np.array([float(r[header.index("Gyr_X")]) for r in rows])
    assert np.array_equal(recording.column("forearm_gyr_x"), gyr_x * (math.pi / 180))
    np.testing.assert_allclose(recording.column("forearm_gyr_x"), simulated.column(
        "forearm_gyr_x")[keep], atol=math.radians(5e-7))
    # Mag without a given strength: each sensor's median norm becomes the model's field's.
    mag = np.array([[float(r[header.index(f"Mag_{a}")]) for a in "XYZ"] for r in rows])
    expected = mag / np.median(np.linalg.norm(mag, axis=1))
    np.testing.assert_allclose(block(recording, "forearm", "mag"), expected, rtol=1e-15)


def test_xsens_mt_without_sample_time_counts_packets_at_the_update_rate(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated, clock0=None, rate_hz=100.0)
    recording = convert([f"{s}={p}" for s, p in paths.items()], ARM5, field_strength=1.2)
    np.testing.assert_allclose(recording.t, simulated.t, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(block(recording, "upperarm", "acc"),
                                  block(simulated, "upperarm", "acc"))


def test_opensim_reads_the_same_xsens_exports(simulated, tmp_path):
    opensim = pytest.importorskip("opensim", reason="OpenSim (pip install opensim) reads the "
                                  "Xsens exports in this test")
    paths = mt_files(tmp_path, simulated, start=0, clock0=0, matrix=True)
    settings = opensim.XsensDataReaderSettings()
    for sensor, device in SENSORS.items():
        settings.append_ExperimentalSensors(opensim.ExperimentalSensor(device, sensor))
    settings.set_trial_prefix("MT_012005D6_009-001_")
    reader = opensim.XsensDataReader(settings)
    tables = reader.read(str(tmp_path) + "/")
    ours = convert([f"{s}={p}" for s, p in paths.items()], ARM5, field_strength=1.2)
    theirs = {"acc": reader.getLinearAccelerationsTable(tables),
              "gyr": reader.getAngularVelocityTable(tables)}
    for channel, table in theirs.items():
        assert list(table.getColumnLabels()) == list(SENSORS)
        assert table.getNumRows() == len(ours)
        times = np.array(table.getIndependentColumn())
        np.testing.assert_allclose(times, ours.t, rtol=0, atol=1e-12)
        for j, sensor in enumerate(SENSORS):
            values = np.array([[table.getRowAtIndex(k)[j].get(a) for a in range(3)]
                               for k in range(len(ours))])
            np.testing.assert_array_equal(values, block(ours, sensor, channel))


def test_xsens_dot_exports_are_matched_by_their_synchronized_clocks(simulated, tmp_path):
    paths = dot_files(tmp_path, simulated)
    out = tmp_path / "rec.parquet"
    result = run("convert", paths["upperarm"], paths["forearm"], "--sensor", "upperarm=ua",
                 "--sensor", "forearm=fa", "-o", out)
    assert result.returncode == 0, result.stderr
    assert "'ua' of " in result.stderr and "5 of 300 samples have no counterpart" in result.stderr
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out)
    assert table.column_names == ["t", *ARM5.measurement_columns()]
    again = limbtrack.load_recording(out, ARM5)
    assert len(again) == len(simulated) - 5
    # Times are the upper arm's clock (µs, jittered), from its first matched sample.
    np.testing.assert_allclose(again.t, simulated.t[5:] - simulated.t[5], rtol=0, atol=5e-6)
    for sensor in SENSORS:
        # deg/s in the file, rad/s out.
        np.testing.assert_allclose(block(again, sensor, "gyr"), block(simulated, sensor, "gyr")[5:],
                                   rtol=1e-15, atol=1e-18)
        # Mag in the DOT's arbitrary units: over the sensor's median norm of the samples kept.
        raw = 0.8 * block(simulated, sensor, "mag")[5:]
        np.testing.assert_allclose(block(again, sensor, "mag"),
                                   raw / np.median(np.linalg.norm(raw, axis=1)), rtol=1e-15)


def test_xsens_dot_free_acceleration_is_not_a_reading(simulated, tmp_path):
    path = tmp_path / "ua.csv"
    write_xsens_dot(path, "upperarm", np.arange(10) * 10_000, np.zeros((10, 3)),
                    np.zeros((10, 3)), free_acc=True)
    result = run("convert", f"upperarm={path}", "-o", tmp_path / "rec.csv")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"limbtrack: error: {path}: line 8, column 7 'FreeAcc_X': has FreeAcc but no Acc "
        "columns: free acceleration is in the earth frame with gravity taken out, not what the "
        "accelerometer reads; export the calibrated inertial data (Acc, Gyr and Mag) in the DOT "
        "app"
    )


def test_apdm_sensors_are_read_by_label_and_the_field_in_ut_normalized(simulated, tmp_path):
    pytest.importorskip("h5py", reason="APDM files are HDF5, read with h5py")
    path = tmp_path / "opal.h5"
    apdm_file(path, simulated)
    out = tmp_path / "rec.csv"
    result = run("convert", path, "--sensor", "upperarm=Right Upper Arm", "--sensor",
                 "forearm=Right Wrist", "--field-strength", "48uT", "-o", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip() == (
        f"limbtrack: warning: left out the sensors 'Lumbar' of {path}: model 'arm5' has no "
        "sensor of that name (name one with --sensor SENSOR=LABEL)"
    )
    again = limbtrack.load_recording(out, ARM5)
    np.testing.assert_array_equal(again.t, np.arange(len(simulated)) * 10_000 / 1e6)
    for sensor in SENSORS:
        for channel in ("gyr", "acc"):
            np.testing.assert_array_equal(block(again, sensor, channel),
                                          block(simulated, sensor, channel))
        # µT over 48 µT: the model's unit-free field.
        np.testing.assert_allclose(block(again, sensor, "mag"), block(simulated, sensor, "mag"),
                                   rtol=1e-15, atol=1e-16)
    # A Gauss strength is the same field.
    with pytest.warns(ConvertWarning, match="left out the sensors 'Lumbar'"):
        gauss = convert([str(path)], ARM5, names={"upperarm": "Right Upper Arm",
                                                  "forearm": "Right Wrist"},
                        field_strength="0.48Gauss")
    np.testing.assert_allclose(gauss.z, again.z, rtol=1e-15)


def test_apdm_labels_are_named_in_the_error_when_the_model_sensors_are_not_found(
        simulated, tmp_path):
    pytest.importorskip("h5py", reason="APDM files are HDF5, read with h5py")
    path = tmp_path / "opal.h5"
    apdm_file(path, simulated)
    result = run("convert", path, "-o", tmp_path / "rec.csv")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "limbtrack: error: model 'arm5' has the sensors upperarm, forearm, which no input "
        "gives; the inputs' sensors are labelled 'Right Upper Arm', 'Right Wrist', 'Lumbar': "
        "name them, e.g. upperarm=FILE or --sensor upperarm=LABEL"
    )
    result = run("convert", path, "--sensor", "upperarm=Right Arm", "-o", tmp_path / "rec.csv")
    assert result.stderr.strip() == (
        "limbtrack: error: --sensor upperarm=Right Arm: no input has a sensor labelled "
        "'Right Arm'; the labels are 'Right Upper Arm', 'Right Wrist', 'Lumbar'"
    )
    assert not (tmp_path / "rec.csv").exists()


@pytest.mark.parametrize("datasets, problem", [
    ({"Time": np.zeros(0, dtype=np.uint64), "Accelerometer": np.zeros((0, 3))},
     "column '/Sensors/SI-1/Time': no samples"),
    ({"Time": np.array([2**63, 2**63 + 10_000], dtype=np.uint64)},
     "column '/Sensors/SI-1/Time': row 0 (9223372036854775808 µs) is past 2^63 µs, no time "
     "since 1970"),
    ({"Accelerometer": np.full((2, 3), b"n/a")},
     "column '/Sensors/SI-1/Accelerometer': holds |S3 values, not numbers"),
])
def test_apdm_datasets_that_are_no_readings_are_named(tmp_path, datasets, problem):
    h5py = pytest.importorskip("h5py", reason="APDM files are HDF5, read with h5py")
    path = tmp_path / "opal.h5"
    datasets = {"Time": np.array([1_714_640_100_000_000, 1_714_640_100_010_000],
                                 dtype=np.uint64), "Accelerometer": np.zeros((2, 3)), **datasets}
    with h5py.File(path, "w") as h5:
        sensor = h5.create_group("Sensors").create_group("SI-1")
        for name, values in datasets.items():
            sensor.create_dataset(name, data=values)
    with pytest.raises(RecordingError) as caught:
        convert([str(path)], ARM5)
    assert str(caught.value).startswith(f"{path}: {problem}; ")


MAPPING = """\
# A logger's CSV: time in ms, gyroscopes in deg/s, accelerometers in g, the field in Gauss.
delimiter = ";"
comment = "#"

[time]
column = "time_ms"
unit = "ms"

[units]
gyr = "deg/s"
acc = "g"
mag = "Gauss"
field_strength = "50uT"

[columns]
gx = "gyr_x"
gy = "gyr_y"
gz = "gyr_z"
ax = "acc_x"
ay = "acc_y"
az = "acc_z"
mx = "mag_x"
my = "mag_y"
"mz (uT)" = { to = "mag_z", unit = "uT" }
"""


def logger_file(path, recording, sensor, rows=None):
    acc = block(recording, sensor, "acc") / STANDARD_GRAVITY
    gyr = np.degrees(block(recording, sensor, "gyr"))
    mag = 0.5 * block(recording, sensor, "mag")
    lines = ["# logger v2, one sensor", "time_ms;gx;gy;gz;ax;ay;az;mx;my;mz (uT);battery"]
    for k in range(len(recording)) if rows is None else rows:
        values = [*gyr[k], *acc[k], *mag[k]]
        lines.append(";".join([cell(1000 * recording.t[k]), *map(cell, values), "97"]))
    path.write_text("\n".join(lines) + "\n")


def test_a_mapping_reads_any_table_in_its_units(simulated, tmp_path):
    mapping = tmp_path / "logger.toml"
    mapping.write_text(MAPPING)
    paths = {s: tmp_path / f"{s}.csv" for s in SENSORS}
    for sensor, path in paths.items():
        logger_file(path, simulated, sensor)
    # One axis in µT beside two in Gauss: the mapping refuses mixed units in one channel.
    result = run("convert", *(f"{s}={p}" for s, p in paths.items()), "--mapping", mapping,
                 "-o", tmp_path / "rec.csv")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"limbtrack: error: {mapping}: [columns] 'mz (uT)': the axes of mag need one unit, "
        "not Gauss and uT"
    )
    mapping.write_text(MAPPING.replace('{ to = "mag_z", unit = "uT" }', '"mag_z"'))
    result = run("convert", *(f"{s}={p}" for s, p in paths.items()), "--mapping", mapping,
                 "-o", tmp_path / "rec.csv")
    assert result.returncode == 0, result.stderr
    again = limbtrack.load_recording(tmp_path / "rec.csv", ARM5)
    np.testing.assert_allclose(again.t, simulated.t, rtol=0, atol=1e-15)
    for sensor in SENSORS:
        np.testing.assert_allclose(block(again, sensor, "gyr"), block(simulated, sensor, "gyr"),
                                   rtol=1e-15, atol=1e-18)
        np.testing.assert_allclose(block(again, sensor, "acc"), block(simulated, sensor, "acc"),
                                   rtol=1e-15, atol=1e-15)
        # 0.5 Gauss of field, read against 50 µT: the unit-free direction again.
        np.testing.assert_allclose(block(again, sensor, "mag"), block(simulated, sensor, "mag"),
                                   rtol=1e-15, atol=1e-16)


TIMED = "[time]\ncolumn = \"t\"\n"


@pytest.mark.parametrize("text, message", [
    (TIMED + "[columns]\ngx = \"forearm_gyr_x\"\n", "[columns]: forearm_gyr has no source "
     "column for the axis y, z: map all three"),
    ("delimeter = \";\"\n[columns]\n", "delimeter: unknown key; known: columns, comment, "
     "delimiter, skip_lines, time, units"),
    (TIMED + "[columns]\ngx = \"forearm_gyro_x\"\n", "[columns] 'gx': 'forearm_gyro_x' is "
     "not a limbtrack column: <sensor>_<gyr|acc|mag>_<x|y|z>, or <gyr|acc|mag>_<x|y|z> for a file "
     "of one sensor"),
    ("[time]\nunit = \"ticks\"\ncolumn = \"n\"\n[columns]\n", "[time]: rate_hz is needed with "
     "unit = \"ticks\""),
    (TIMED + "[units]\nacc = \"G\"\n[columns]\n", "[units] acc: unknown acc unit 'G'; known: "
     "m/s^2, g"),
])
def test_a_wrong_mapping_is_named_by_its_key(tmp_path, text, message):
    mapping = tmp_path / "map.toml"
    mapping.write_text(text)
    with pytest.raises(ValueError) as caught:
        convert([str(tmp_path / "any.csv")], ARM5, mapping=mapping)
    assert str(caught.value) == f"{mapping}: {message}"


def test_a_mapping_that_is_no_text_is_named(tmp_path):
    mapping = tmp_path / "map.toml"
    mapping.write_bytes(b"delimiter = \"\xff\"\n")
    with pytest.raises(ValueError) as caught:
        convert([str(tmp_path / "any.csv")], ARM5, mapping=mapping)
    assert str(caught.value) == (
        f"{mapping}: not a UTF-8 text file (undecodable byte at offset 13); a mapping is a "
        "TOML file")


@pytest.mark.parametrize("content, problem", [
    ((",".join(["t", *(f"c{i}" for i in range(100_000))]) + "\n0\n").encode(),
     "line 1: no column 'gx', 'gy', 'gz' (mapping {mapping}); the header has 't', 'c0', 'c1', "
     "'c2', 'c3', 'c4', ..., 'c99999'; correct the mapping"),
    (b"t" * (3 << 20), "line 1: longer than 1,048,576 characters; a header or a row is far "
     "shorter: a file without line ends (a binary or damaged file) is no text table"),
])
def test_a_mapped_table_is_named_in_a_short_line_however_wide(tmp_path, content, problem):
    mapping = tmp_path / "map.toml"
    mapping.write_text(TIMED + "[columns]\ngx = \"gyr_x\"\ngy = \"gyr_y\"\ngz = \"gyr_z\"\n")
    path = tmp_path / "log.csv"
    path.write_bytes(content)
    with pytest.raises(RecordingError) as caught:
        convert([f"forearm={path}"], ARM5, mapping=mapping)
    assert str(caught.value) == f"{path}: " + problem.format(mapping=mapping)


@pytest.mark.parametrize("cells, problem", [
    ({(1, 0): "-1e308", (2, 0): "1e308"}, "line 4, column 1 't': 0.02 does not come after the "
     "previous sample's 1e+308"),
    ({(1, 4): "1e308"}, "column 'forearm_acc_x': value inf is beyond any physical reading"),
    ({(1, 7): "1e308"}, "column 'forearm_mag_x': value 1.71499e+308 is beyond any physical "
     "reading"),
])
def test_a_huge_value_is_an_error_without_numpys_warnings(tmp_path, cells, problem):
    mapping = tmp_path / "map.toml"
    mapping.write_text(TIMED + "[units]\nacc = \"g\"\n[columns]\n" + "".join(
        f"{c}{a} = \"{channel}_{a}\"\n" for c, channel in (("g", "gyr"), ("a", "acc"),
                                                          ("m", "mag")) for a in "xyz"))
    rows = [[k / 100, 0.1, 0.1, 0.1, 0.0, 0.0, 1.0, 0.3, 0.0, 0.5] for k in range(50)]
    lines = ["t,gx,gy,gz,ax,ay,az,mx,my,mz", *(",".join(map(cell, row)) for row in rows)]
    paths = {s: tmp_path / f"{s}.csv" for s in SENSORS}
    paths["upperarm"].write_text("\n".join(lines) + "\n")
    for (row, column), text in cells.items():
        fields = lines[row].split(",")
        fields[column] = text
        lines[row] = ",".join(fields)
    paths["forearm"].write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(RecordingError) as caught:
            recording = convert([f"{s}={p}" for s, p in paths.items()], ARM5, mapping=mapping)
            check_readings(ARM5, recording)
    assert problem in str(caught.value)


def test_a_bad_cell_is_named_by_file_line_and_column(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated)
    lines = paths["forearm"].read_text().splitlines()
    fields = lines[20].split("\t")
    fields[6] = "0,0012"
    lines[20] = "\t".join(fields)
    paths["forearm"].write_text("\n".join(lines) + "\n")
    result = run("convert", f"upperarm={paths['upperarm']}", f"forearm={paths['forearm']}",
                 "-o", tmp_path / "rec.csv")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"limbtrack: error: {paths['forearm']}: line 21, column 7 'Gyr_Y': '0,0012' is not a "
        "number; the decimal separator must be '.'; export with a '.' decimal point"
    )


def test_a_packet_counter_that_goes_back_is_named_by_its_line(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated, start=0, clock0=0)
    lines = paths["upperarm"].read_text().splitlines()
    lines[30], lines[31] = lines[31], lines[30]
    paths["upperarm"].write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError) as caught:
        convert([f"upperarm={paths['upperarm']}", f"forearm={paths['forearm']}"], ARM5)
    assert str(caught.value) == (
        f"{paths['upperarm']}: line 32, column 2 'SampleTimeFine': 2200 does not come after the "
        "previous sample's 2300; samples must be in time order, each once (drop repeated "
        "samples)"
    )


def test_a_file_of_no_known_tool_asks_for_the_format(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("a,b\n1,2\n")
    result = run("convert", f"forearm={path}", "-o", tmp_path / "rec.csv")
    assert result.returncode == 2
    assert result.stderr.startswith(
        f"limbtrack: error: {path}: not a recording of a known tool; give its format with "
        "--format (apdm: ")


def test_accelerometers_in_g_are_said_before_tracking(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        convert([f"{s}={p}" for s, p in paths.items()], ARM5, field_strength=1.2)
    result = run("convert", *(f"{s}={p}" for s, p in paths.items()), "--unit", "acc=g",
                 "-o", tmp_path / "rec.csv")
    assert result.returncode == 0, result.stderr
    assert "limbtrack: warning: " in result.stderr
    assert "when tracked, upperarm_acc has a norm of 96.3 (median), not near the model's " \
        "gravity 9.81" in result.stderr


def test_one_file_for_two_sensors_is_refused_naming_both(simulated, tmp_path):
    paths = mt_files(tmp_path, simulated)
    one = paths["upperarm"]
    copy = tmp_path / "copy.txt"
    copy.write_bytes(one.read_bytes())
    same = "sensors 'upperarm' and 'forearm' have the same readings"
    for other, where in [(one, f"both from {one}"), (copy, f"from {one} and {copy} (a copy?)")]:
        with pytest.raises(ValueError) as refused:
            convert([f"upperarm={one}", f"forearm={other}"], ARM5)
        assert str(refused.value).startswith(f"{same}, {where}: "), refused.value
    result = run("convert", f"upperarm={one}", f"forearm={one}", "-o", tmp_path / "rec.csv")
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith(f"limbtrack: error: {same}, both from {one}")
    assert not (tmp_path / "rec.csv").exists()


# --- qmt example files ------------------------------------------------------------------------

QMT_EXCERPT = Path(__file__).parent / "data" / "qmt_left_arm_excerpt.mat"


def test_a_qmt_file_converts_for_the_model_its_segments_are_known_in(tmp_path):
    """The shipped excerpt (qmt's full-body example, left arm) read by ``convert`` for
    arm5-left, whose sensors the format knows the segments as, equals it read whole."""
    pytest.importorskip("scipy.io")
    out = tmp_path / "rec.csv"
    assert run("convert", QMT_EXCERPT, "--model", "arm5-left", "-o", out).returncode == 0
    converted = limbtrack.load_recording(
        out, without_channel(limbtrack.load_model("arm5-left"), "mag"))
    whole = load_qmt(QMT_EXCERPT)
    np.testing.assert_allclose(converted.t, whole.t - whole.t[0], atol=1e-9)
    np.testing.assert_allclose(converted.z, whole.z, rtol=1e-12, atol=1e-12)


def test_every_full_body_sensor_has_its_qmt_segment(tmp_path):
    """A file with the full-body example's 16 segments gives a recording of every one of the
    full-body model's 15 sensors; the lower back, no sensor of the model, is left out and
    said."""
    scipy_io = pytest.importorskip("scipy.io")
    n = 50
    rng = np.random.default_rng(3)
    structs = {segment: {"gyr": rng.normal(size=(n, 3)), "acc": rng.normal(size=(n, 3))}
               for segment in [*QMT_FULL_BODY.values(), "lower_back"]}
    path = tmp_path / "full.mat"
    scipy_io.savemat(path, {"t": np.arange(n) / 100.0, **structs})
    model = limbtrack.load_model("full-body")
    with pytest.warns(ConvertWarning) as said:
        recording = convert([str(path)], model)
    assert any("lower_back" in str(w.message) for w in said)
    # No segment has a magnetometer: one line says so, not one a sensor.
    lacking = [str(w.message) for w in said if "no mag readings" in str(w.message)]
    assert len(lacking) == 1 and lacking[0].endswith("track it with --no-mag"), lacking
    assert recording.columns == without_channel(model, "mag").measurement_columns()
    for sensor, segment in QMT_FULL_BODY.items():
        k = recording.columns.index(f"{sensor}_gyr_x")
        np.testing.assert_array_equal(recording.z[:, k:k + 3], structs[segment]["gyr"])
