"""Synthetic recordings with their ground truth."""

from __future__ import annotations

import math
import os
from typing import Any

from limbtrack import _core
from limbtrack._core import Model
from limbtrack.body.model import load_model
from limbtrack.io.recording import Estimate, Recording

__all__ = ["SCENARIOS", "simulate"]

#: Motions the simulator knows: ``"paper"`` (the reference benchmark motion, 5-joint chains
#: only), ``"static"`` (a held pose, ``pose``), ``"functional"`` (everyday movements from a
#: relaxed posture and back) and ``"random"`` (band-limited random motion); both of the
#: latter move every joint of any chain or tree within its range, a free base's root
#: segment half as far.
SCENARIOS = ("paper", "static", "functional", "random")


def simulate(
    model: Model | str | os.PathLike[str],
    scenario: str = "paper",
    duration: float = 60.0,
    rate_hz: float = 100.0,
    seed: int = 0,
    time_jitter: float = 0.0,
    **options: Any,
) -> tuple[Recording, Estimate]:
    """Simulate a session: the sensor readings and the true joint state at each sample.

    Options (all optional; None means the core's default): ``gamma`` (speed of the
    ``"paper"`` motion, rad/s); ``bandwidth`` (highest frequency of the ``"random"`` motion,
    Hz); ``pose`` (joint angles held in the ``"static"`` scenario, rad); ``gyr_noise``
    (rad/s), ``acc_noise`` (m/s^2), ``mag_noise`` (unit-free), each a noise standard
    deviation; ``gyr_bias``, a constant gyroscope bias: one number is the standard deviation
    of a random bias drawn per sensor, three numbers are the bias itself (x, y, z, rad/s).
    ``time_jitter`` moves each time stamp at random by up to that fraction of the sampling
    step (below 0.5), for irregular sampling. ``sensor_fields`` gives each sensor's local
    magnetic field in the base frame (one ``[x, y, z]`` per sensor, unit-free like the
    model's ``field``), in place of the model's; ``mag_disturbances`` adds bursts, each
    ``(sensor, start_s, end_s, [x, y, z])``, a field added to that sensor's in the base frame
    over that time. ``magnetic_dipoles`` puts iron in the room: each
    ``([x, y, z], [mx, my, mz])`` a magnetic dipole at that position (m, base frame) of that
    moment (field units times m^3), whose field (3 (m . u) u - m) / r^3 adds to every
    magnetometer's where it is, so that a sensor moved about reads a field that changes with
    its position. ``base_motion`` ``[amplitude_m, bandwidth_hz]`` translates the base (a
    hand-held or walking root) smoothly along each axis, and every accelerometer reads its
    acceleration; the truth then holds the base's state too (``base``, its position about
    its mean, velocity and acceleration along the base axes). ``mount_wobble``
    ``[amplitude_rad, bandwidth_hz]`` turns every sensor against its segment by a small
    random angle (soft tissue under the mount): every channel is read in the turned frame,
    and the gyroscope adds the turn's rate. ``mounting_error`` ``[angle_rad, offset_m]``
    straps each sensor on off the model's mounting, as a hand does: turned by exactly
    ``angle_rad`` (rad, like every angle here; at most pi) about a random axis and moved by
    ``offset_m`` in a random direction, both drawn per sensor from the seed. The readings are
    those of the sensors where they sit, and the truth's ``mountings`` says where that is,
    the recording's model keeping its own; ``model.with_mountings(truth.mountings)`` is the
    true model. Every other draw stays as without it: the same seed gives the same motion
    and noise.

    The same arguments and seed give the same recording.
    """
    model = load_model(model)
    if duration <= 0:
        raise ValueError(f"duration must be positive, not {duration!r} s")
    if rate_hz <= 0:
        raise ValueError(f"rate_hz must be positive, not {rate_hz!r} Hz")
    mounting_error = options.get("mounting_error")
    if mounting_error is not None:
        _check_mounting_error(mounting_error)
    # Lists rather than arrays: the core reads option values as plain sequences.
    given = {
        k: (v.tolist() if hasattr(v, "tolist") else v)
        for k, v in options.items()
        if v is not None
    }
    t, z, truth, base, mountings = _core.simulate(
        model, scenario, float(duration), float(rate_hz), int(seed), given or None,
        time_jitter=float(time_jitter), base=True, mountings=True,
    )
    source = f"simulate {scenario}"
    recording = Recording(t, z, list(model.measurement_columns()), source)
    return recording, Estimate(t, truth, None, list(model.state_columns()), source,
                               base if base.shape[1] else None,
                               mountings=mountings if mounting_error is not None else None)


def _check_mounting_error(value: Any) -> None:
    try:
        angle, offset = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"mounting_error: expected [angle_rad, offset_m], two numbers, got {value!r}"
        ) from None
    if not 0 <= angle <= math.pi:
        raise ValueError(
            f"mounting_error: the angle must be between 0 and pi rad (180 degrees), got {angle!r}"
        )
    if not 0 <= offset < math.inf:
        raise ValueError(f"mounting_error: the offset must be >= 0 m, got {offset!r}")
