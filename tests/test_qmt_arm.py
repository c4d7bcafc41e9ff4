"""Smoke test of the two-IMU pipeline on real signals: the qmt left-arm excerpt (no
magnetometer, no reference), calibrated and tracked with arm5-left magnetometer-free."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import limbtrack
from limbtrack.body.spec import with_sensor_rotation, without_channel
from limbtrack.calibration.mounting import hinge_axes, mounting_from_axis
from limbtrack.calibration.sensors import apply_calibration, detect_rest, gyro_bias
from limbtrack.io.convert import load_qmt

pytest.importorskip("scipy.io")

QMT = Path(__file__).parent / "data" / "qmt_left_arm_excerpt.mat"


def test_arm5_without_magnetometer_tracks_a_plausible_elbow() -> None:
    rec = load_qmt(QMT)
    z = rec.z
    gyr = {"upperarm": z[:, 0:3], "forearm": z[:, 6:9]}
    acc = {"upperarm": z[:, 3:6], "forearm": z[:, 9:12]}
    rest = detect_rest(rec.t, gyr["upperarm"], acc["upperarm"]) & detect_rest(
        rec.t, gyr["forearm"], acc["forearm"]
    )
    # The subject stands still with the arms hanging (N-pose) for the first seconds.
    still = np.zeros_like(rest)
    still[: int(np.argmin(rest))] = True
    assert rec.t[still][-1] - rec.t[0] > 3.0
    bias = {s: gyro_bias(gyr[s], still) for s in gyr}
    moving = rec.t > rec.t[still][-1] + 0.5
    axis_u, axis_f = hinge_axes(
        gyr["upperarm"][moving] - bias["upperarm"], gyr["forearm"][moving] - bias["forearm"]
    )
    model = without_channel(limbtrack.load_model("arm5-left"), "mag")
    calibrated = apply_calibration(rec, gyr_bias=bias)
    runs = []
    # The hinge axes' common sign is free: flexion is positive for one of the two.
    for sign in (1.0, -1.0):
        m = model
        for sensor, axis in (("upperarm", axis_u), ("forearm", axis_f)):
            rotation = mounting_from_axis(
                model, sensor, np.zeros(5), acc[sensor][still], "q4", sign * axis
            )
            m = with_sensor_rotation(m, sensor, rotation)
        # The bias is calibrated from the N-pose; the online bias states, on by default,
        # measured worse here (the elbow runs past 180 degrees), so they are off.
        est = limbtrack.track(
            m,
            calibrated,
            "s2s1s2-replace",
            {"acc_noise": 1.0, "init_window": 3.0, "gyr_bias_walk": 0.0},
        )
        runs.append(est)
    est = max(runs, key=lambda e: float(np.median(e.q[:, 3])))
    elbow = np.degrees(est.q[:, 3])
    assert np.isfinite(est.mean).all()
    # At rest in the N-pose the elbow is nearly straight.
    assert abs(np.median(elbow[still])) < 15
    # Through the movement it stays within an anatomical range (a few degrees of slack).
    assert np.percentile(elbow, 1) > -30 and np.percentile(elbow, 99) < 160
    assert elbow.max() - elbow.min() > 45
    # Continuity: no jump of the elbow angle between samples (100 Hz) above 15 degrees.
    assert np.abs(np.diff(elbow)).max() < 15
