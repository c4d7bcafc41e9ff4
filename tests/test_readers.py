"""Readers of BROAD trials, qmt .mat files and orientation references, on the shipped excerpts
(tests/data, with their licences) and on small files made here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from limbtrack.io.formats.broad import load_broad
from limbtrack.io.convert import load_qmt
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import Reference
from limbtrack.io.reference import load_reference, save_reference

h5py = pytest.importorskip("h5py")
scipy_io = pytest.importorskip("scipy.io")

DATA = Path(__file__).parent / "data"
BROAD = DATA / "broad_10_excerpt.hdf5"
QMT = DATA / "qmt_left_arm_excerpt.mat"


def test_broad_excerpt_reads_as_one_imu_with_a_gappy_reference() -> None:
    trial = load_broad(BROAD)
    rec, ref = trial.recording, trial.reference
    assert trial.name == "broad_10_excerpt"
    assert trial.rate_hz == pytest.approx(285.714, abs=1e-3)
    assert rec.z.shape == (1600, 9)
    assert rec.columns[0] == "imu_gyr_x" and rec.columns[-1] == "imu_mag_z"
    assert np.allclose(np.diff(rec.t), 1 / trial.rate_hz)
    # About 9.81 m/s^2 at rest and a field of about 44 uT, as the dataset documents.
    assert np.linalg.norm(rec.z[:100, 3:6].mean(axis=0)) == pytest.approx(9.81, abs=0.1)
    assert 35 < np.linalg.norm(rec.z[:100, 6:9], axis=1).mean() < 55
    # The excerpt holds a gap of the optical reference during movement.
    assert (~ref.valid).sum() == 26
    assert np.isnan(ref.quat[~ref.valid]).all()
    assert ref.movement.dtype == bool and 0 < ref.movement.mean() < 1
    assert not trial.disturbed


def _broad_copy(path: Path, drop: str | None = None, **replace: np.ndarray) -> Path:
    with h5py.File(BROAD, "r") as src, h5py.File(path, "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        for k in src:
            if k != drop:
                dst.create_dataset(k, data=replace.get(k, src[k][()]))
    return path


def test_broad_missing_dataset_names_file_and_dataset(tmp_path: Path) -> None:
    path = _broad_copy(tmp_path / "trial.hdf5", drop="imu_mag")
    with pytest.raises(RecordingError, match=r"trial.hdf5.*'imu_mag'.*no dataset 'imu_mag'"):
        load_broad(path)


def test_broad_non_finite_reading_names_row(tmp_path: Path) -> None:
    with h5py.File(BROAD, "r") as f:
        gyr = f["imu_gyr"][()]
    gyr[7, 1] = np.nan
    path = _broad_copy(tmp_path / "trial.hdf5", imu_gyr=gyr)
    with pytest.raises(RecordingError, match=r"column 'imu_gyr'.*row 7, component 1"):
        load_broad(path)


def test_broad_not_hdf5_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "trial.hdf5"
    path.write_text("t,a\n1,2\n")
    with pytest.raises(RecordingError, match="not an HDF5 file"):
        load_broad(path)


def test_qmt_excerpt_reads_the_left_arm_pair() -> None:
    rec = load_qmt(QMT)
    assert rec.columns == [
        f"{s}_{c}_{a}" for s in ("upperarm", "forearm") for c in ("gyr", "acc") for a in "xyz"
    ]
    assert rec.z.shape == (1500, 12)
    assert rec.t[0] == pytest.approx(40.0) and np.allclose(np.diff(rec.t), 0.01, atol=1e-9)


def test_qmt_irregular_time_steps_are_kept(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 50))
    seg = {"gyr": rng.normal(size=(50, 3)), "acc": rng.normal(size=(50, 3))}
    scipy_io.savemat(tmp_path / "a.mat", {"t": t, "thigh": seg})
    rec = load_qmt(tmp_path / "a.mat", {"leg": "thigh"})
    assert np.array_equal(rec.t, t)
    assert rec.columns[0] == "leg_gyr_x"


def test_qmt_errors_name_the_field(tmp_path: Path) -> None:
    t = np.array([0.0, 0.01, 0.01, 0.03])
    seg = {"gyr": np.zeros((4, 3)), "acc": np.zeros((4, 3))}
    scipy_io.savemat(tmp_path / "a.mat", {"t": t, "thigh": seg})
    with pytest.raises(RecordingError, match=r"column 't'.*row 2.*does not come after"):
        load_qmt(tmp_path / "a.mat", {"leg": "thigh"})
    with pytest.raises(
        RecordingError, match=r"no segment 'shank'; the file has forearm_left, upper_arm_left"
    ):
        load_qmt(QMT, {"leg": "shank"})


def test_reference_csv_round_trip_with_gap(tmp_path: Path) -> None:
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))
    quat[2] = np.nan
    ref = Reference(np.arange(5) * 0.1, quat, np.array([0, 1, 1, 1, 0], dtype=bool))
    save_reference(tmp_path / "ref.csv", ref)
    again = load_reference(tmp_path / "ref.csv")
    assert np.array_equal(again.t, ref.t)
    assert np.array_equal(again.valid, [True, True, False, True, True])
    assert np.array_equal(again.movement, ref.movement)
    assert load_reference(BROAD).quat.shape == (1600, 4)


def test_reference_csv_bad_cell_names_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "ref.csv"
    path.write_text("t,qw,qx,qy,qz\n0,1,0,0,0\n0.1,1,zero,0,0\n")
    with pytest.raises(RecordingError, match=r"line 3, column 3 'qx': 'zero' is not a number"):
        load_reference(path)
    path.write_text("t,qw,qx,qy\n0,1,0,0\n")
    with pytest.raises(RecordingError, match=r"no column 'qz'"):
        load_reference(path)


def test_reference_csv_without_line_ends_or_with_a_huge_cell_is_named(tmp_path: Path) -> None:
    path = tmp_path / "ref.csv"
    path.write_bytes(b"t" * (3 << 20))
    with pytest.raises(RecordingError) as caught:
        load_reference(path)
    assert str(caught.value).startswith(f"{path}: line 1: longer than 1,048,576 characters; ")
    path.write_text("t,qw,qx,qy,qz\n0,1,0,0," + "0" * 200_000 + "\n")
    with pytest.raises(RecordingError) as caught:
        load_reference(path)
    assert str(caught.value) == (
        f"{path}: line 2: not a valid CSV file (field larger than field limit (131072))")
