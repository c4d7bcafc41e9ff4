"""Units that other tools write readings and times in, and what turns them into limbtrack's.

A recording holds rad/s, m/s^2 and the magnetic field in the model's unit (the model's
``field`` is a direction of norm 1 for ``arm5``, so a reading is the local field divided by
its strength). Gyroscope and accelerometer units convert by a factor; a magnetometer's
reading is divided by the local field strength, in its own unit, and multiplied by the norm
of the model's field (:func:`field_scale`).
"""

from __future__ import annotations

import math
import re

import numpy as np

__all__ = ["ACC_UNITS", "FIELD_UNITS", "GYR_UNITS", "MAG_UNITS", "TIME_UNITS", "STANDARD_GRAVITY",
           "channel_factor", "field_scale", "parse_field_strength", "unwrap"]

#: The g of accelerometers that report in g: standard gravity, exact by definition (CGPM 1901).
STANDARD_GRAVITY = 9.80665

#: Gyroscope units, in rad/s.
GYR_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180.0}
#: Accelerometer units, in m/s^2.
ACC_UNITS = {"m/s^2": 1.0, "g": STANDARD_GRAVITY}
#: Magnetometer units with a physical size, in µT; "normalized" readings (Xsens' arbitrary
#: units, a field already divided by a strength) have none.
FIELD_UNITS = {"uT": 1.0, "µT": 1.0, "nT": 1e-3, "mT": 1e3, "T": 1e6, "Gauss": 100.0,
               "mGauss": 0.1}
NORMALIZED = "normalized"
MAG_UNITS = [*FIELD_UNITS, NORMALIZED]
#: Time units of a time column, in s ("ticks" counts at a rate of its own).
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}

_UNITS = {"gyr": GYR_UNITS, "acc": ACC_UNITS}


def channel_factor(channel: str, unit: str) -> float:
    """The factor that turns a gyroscope or accelerometer reading in ``unit`` into limbtrack's
    (rad/s, m/s^2); ``ValueError`` naming the known units otherwise."""
    units = _UNITS[channel]
    if unit not in units:
        raise ValueError(f"unknown {channel} unit {unit!r}; known: {', '.join(units)}")
    return units[unit]


def check_mag_unit(unit: str) -> str:
    if unit not in MAG_UNITS:
        raise ValueError(f"unknown mag unit {unit!r}; known: {', '.join(MAG_UNITS)}")
    return unit


_STRENGTH = re.compile(r"^\s*([-+0-9.eE]+)\s*([A-Za-zµ]*)\s*$")


def parse_field_strength(text: str | float) -> tuple[float, str | None]:
    """A field strength as given: ``48uT``, ``0.48 Gauss`` or a plain number (in the unit of
    the readings it divides). Returns the value and its unit, or None for a plain number."""
    if isinstance(text, (int, float)):
        value, unit = float(text), None
    else:
        match = _STRENGTH.match(text)
        if not match:
            raise ValueError(f"field strength {text!r}: expected a number with an optional unit, "
                             f"e.g. 48uT or 0.48Gauss (units: {', '.join(FIELD_UNITS)})")
        try:
            value = float(match[1])
        except ValueError:
            raise ValueError(f"field strength {text!r}: {match[1]!r} is not a number") from None
        unit = match[2] or None
        if unit is not None and unit not in FIELD_UNITS:
            raise ValueError(f"field strength {text!r}: unknown unit {unit!r}; known: "
                             f"{', '.join(FIELD_UNITS)}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"field strength {text!r} is not a positive number")
    return value, unit


def field_scale(unit: str, strength: tuple[float, str | None] | None, readings: np.ndarray,
                model_field_norm: float) -> float:
    """What a magnetometer's readings in ``unit`` are multiplied by for the model: the norm of
    the model's field over the local field strength.

    The strength is ``strength`` where given (its unit converted to the readings' own), else
    the median norm of the readings themselves: the field as that magnetometer measured it
    over the recording, which the median keeps from being pulled by disturbances.
    ``ValueError`` where a strength with a unit is given for normalized readings, or where no
    reading is finite and non-zero.
    """
    if strength is not None:
        value, given = strength
        if given is None or given == unit:
            local = value
        elif unit == NORMALIZED:
            raise ValueError(
                f"a field strength in {given} does not convert to normalized readings; give it "
                "as a plain number in their unit"
            )
        else:
            local = value * FIELD_UNITS[given] / FIELD_UNITS[unit]
    else:
        # A broken reading's norm (1e308) overflows to an infinity, left out here.
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(readings, axis=1)
        norms = norms[np.isfinite(norms) & (norms > 0)]
        if not len(norms):
            raise ValueError("no finite, non-zero reading to measure the field strength by; give "
                             "it with --field-strength")
        local = float(np.median(norms))
    return model_field_norm / local


def unwrap(raw: np.ndarray, modulus: float) -> tuple[np.ndarray, int | None]:
    """A counter that wraps at ``modulus`` (a packet counter, a clock's ticks) as one that
    keeps increasing from its first value.

    Returns the unwrapped counter and the index of the first sample that does not come after
    the one before it (a step of 0, or one of more than half the modulus, which is a step
    back rather than a wrap), or None.
    """
    raw = np.asarray(raw, dtype=np.float64)
    # A broken value (1e308 after -1e308) makes a step that overflows, then no number: a step
    # that does not go forward, as one of 0 does not.
    with np.errstate(over="ignore", invalid="ignore"):
        step = np.mod(np.diff(raw), modulus)
    bad = np.flatnonzero(~(step > 0) | (step > modulus / 2))
    unwrapped = raw[0] + np.concatenate([[0.0], np.cumsum(step)])
    return unwrapped, (int(bad[0]) + 1 if bad.size else None)
