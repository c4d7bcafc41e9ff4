"""BROAD's orientation error on constructed cases with known answers, and the orientation of a
single-segment model from its joint angles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import limbtrack
from limbtrack.body.orientation import (
    earth_from_base,
    quat_about,
    quat_mul,
    quat_normalize,
    quat_to_matrix,
    sensor_orientation,
)
from limbtrack.cli import main
from limbtrack.evaluation.broad import gimbal_lock_fraction, orientation_errors, score_orientation
from limbtrack.io.recording import Reference, save_truth

RNG = np.random.default_rng(0)
REFERENCE = quat_normalize(RNG.normal(size=(500, 4)))
#: Earth-frame error: 5 degrees about the vertical after a 3-degree tilt about east.
ERROR = quat_mul(quat_about([0, 0, 1], np.radians(5.0)), quat_about([1, 0, 0], np.radians(3.0)))


def test_known_heading_and_tilt_error() -> None:
    estimate = quat_mul(ERROR, REFERENCE)
    e = orientation_errors(estimate, REFERENCE)
    assert np.degrees(e.heading) == pytest.approx(np.full(500, 5.0))
    assert np.degrees(e.inclination) == pytest.approx(np.full(500, 3.0))
    total = np.degrees(2 * np.arccos(abs(ERROR[0])))
    assert np.degrees(e.total) == pytest.approx(np.full(500, total))


def test_score_uses_movement_and_valid_reference_only() -> None:
    estimate = quat_mul(ERROR, REFERENCE)
    movement = np.ones(500, dtype=bool)
    movement[:100] = False
    estimate[:100] = [0.0, 1.0, 0.0, 0.0]  # way off, but not in movement
    quat = REFERENCE.copy()
    quat[450:] = np.nan  # markers lost
    score = score_orientation(estimate, Reference(np.arange(500) * 0.01, quat, movement))
    assert score.n_samples == 350
    assert score.heading_deg == pytest.approx(5.0)
    assert score.inclination_deg == pytest.approx(3.0)


def test_magnetometer_free_estimate_is_scored_after_heading_alignment() -> None:
    tilt = quat_about([0, 1, 0], np.radians(2.0))
    estimate = quat_mul(quat_about([0, 0, 1], np.radians(40.0)), quat_mul(tilt, REFERENCE))
    ref = Reference(np.arange(500) * 0.01, REFERENCE)
    plain = score_orientation(estimate, ref)
    aligned = score_orientation(estimate, ref, align_heading_first=True)
    assert plain.heading_deg > 35
    assert aligned.heading_offset_deg == pytest.approx(-40.0, abs=0.1)
    assert aligned.inclination_deg == pytest.approx(2.0, abs=0.01)
    assert aligned.heading_deg < 0.1


SEGMENT = limbtrack.load_model("segment3")


def test_segment3_orientation_matches_the_core_measurement_model() -> None:
    q = RNG.uniform(-1.2, 1.2, size=(50, 3))
    z = SEGMENT.measure(q, np.zeros_like(q), np.zeros_like(q))
    earth_from_sensor = quat_mul(earth_from_base(SEGMENT), sensor_orientation(SEGMENT, q))
    up_sensor = np.einsum("nji,j->ni", quat_to_matrix(earth_from_sensor), [0.0, 0.0, 1.0])
    assert up_sensor == pytest.approx(z[:, 3:6] / 9.81, abs=1e-12)
    # q = 0 is the sensor aligned with east, north, up.
    at_zero = quat_mul(earth_from_base(SEGMENT), sensor_orientation(SEGMENT, np.zeros((1, 3))))
    assert at_zero[0] == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-12)


def test_gimbal_lock_is_where_the_sensor_z_axis_points_east() -> None:
    t = np.arange(3.0)
    z_east = quat_about([0, 1, 0], np.radians(90.0))
    quat = np.array([[1.0, 0, 0, 0], z_east, quat_mul(quat_about([0, 0, 1], 1.0), [1.0, 0, 0, 0])])
    assert gimbal_lock_fraction(SEGMENT, Reference(t, quat)) == pytest.approx(1 / 3)


def test_evaluate_reference_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from limbtrack.io.reference import save_reference

    q = RNG.uniform(-1.0, 1.0, size=(200, 3))
    t = np.arange(200) * 0.01
    truth = limbtrack.Estimate(
        t, np.hstack([q, np.zeros((200, 6))]), None, list(SEGMENT.state_columns())
    )
    save_truth(tmp_path / "est.csv", truth)
    quat = quat_mul(earth_from_base(SEGMENT), sensor_orientation(SEGMENT, q))
    save_reference(tmp_path / "ref.csv", Reference(t, quat_mul(ERROR, quat)))
    assert (
        main(
            [
                "evaluate",
                str(tmp_path / "est.csv"),
                "--reference",
                str(tmp_path / "ref.csv"),
                "--model",
                "segment3",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "heading 5.000 deg, inclination 3.000 deg (200 samples" in out


def test_carried_ahead_turns_by_the_body_rate_over_the_latency():
    from limbtrack.body.orientation import orientation_errors, quat_about, quat_mul
    from limbtrack.evaluation.broad import carried_ahead

    # A constant rate about a tilted body axis: the orientation 5 ms later is known exactly.
    axis = np.array([0.3, -0.4, 0.866])
    axis /= np.linalg.norm(axis)
    rate, latency = 2.0, 0.005
    t = np.linspace(0.0, 1.0, 50)
    start = quat_about([1.0, 0.0, 0.0], 0.7)
    now = quat_mul(np.repeat(start[None], len(t), axis=0), quat_about(axis, rate * t))
    later = quat_mul(np.repeat(start[None], len(t), axis=0), quat_about(axis, rate * (t + latency)))
    ahead = carried_ahead(now, np.repeat((rate * axis)[None], len(t), axis=0), latency)
    assert np.degrees(orientation_errors(ahead, later).total).max() < 1e-9
    assert np.degrees(orientation_errors(now, later).total).min() > 0.5
    assert np.allclose(carried_ahead(now, np.zeros((len(t), 3)), latency), now, atol=1e-15)
