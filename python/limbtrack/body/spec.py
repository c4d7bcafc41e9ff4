"""A model as editable data: the TOML document of :meth:`Model.to_toml` as a dictionary, and back.

Calibration changes a model (a sensor's mounting rotation, the local field, the channels a
recording has) without touching the compiled chain: it edits the document and builds a new
model from it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from limbtrack._core import Model

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "model_spec",
    "model_from_spec",
    "with_sensor_rotation",
    "with_field",
    "without_channel",
    "without_channels",
]


def model_spec(model: Model) -> dict[str, Any]:
    """The model's TOML document as nested dictionaries and lists."""
    return tomllib.loads(model.to_toml())


def model_from_spec(spec: Mapping[str, Any]) -> Model:
    """Build a model from a document such as :func:`model_spec` returns."""
    return Model.from_toml(_to_toml(spec))


def with_sensor_rotation(model: Model, sensor: str, frame_from_sensor: Iterable[float]) -> Model:
    """The same model with one sensor's mounting rotation replaced (quaternion [w, x, y, z])."""
    spec = model_spec(model)
    entry = _sensor_entry(spec, sensor)
    rotation = [float(v) for v in frame_from_sensor]
    if entry.get("rotation") != rotation:
        # A calibration's std is of the rotation it found, as Model.with_mountings has it.
        entry.pop("rotation_std_deg", None)
    entry["rotation"] = rotation
    return model_from_spec(spec)


def with_field(model: Model, field_base: Iterable[float]) -> Model:
    """The same model with the Earth field replaced (base frame, the readings' unit)."""
    spec = model_spec(model)
    spec["field"] = [float(v) for v in field_base]
    return model_from_spec(spec)


def without_channel(model: Model, channel: str, name: str | None = None) -> Model:
    """The same model with ``channel`` (e.g. ``"mag"``) removed from every sensor that has it.

    A sensor left with no channel is an error. ``name`` renames the result (default: the
    model's name with ``-no<channel>`` appended).
    """
    having = [s for s in model.sensor_names if channel in model.channels(s)]
    return without_channels(model, [f"{s}_{channel}" for s in having],
                            name or f"{model.name}-no{channel}")


def without_channels(model: Model, channels: Iterable[str], name: str | None = None) -> Model:
    """The same model without the given sensor channels, named ``<sensor>_<gyr|acc|mag>``
    (e.g. ``["forearm_mag", "upperarm_acc"]``), so that their readings are not used.

    A channel the model does not have, or a sensor left with no channel, is a ``ValueError``
    naming it. ``name`` renames the result (default: the model's name followed by
    ``without`` and the channels).
    """
    spec = model_spec(model)
    removed = list(dict.fromkeys(channels))
    for item in removed:
        sensor, _, channel = item.partition("_")
        if sensor not in model.sensor_names:
            raise ValueError(
                f"{item!r}: model {model.name!r} has no sensor {sensor!r}; its sensors are "
                f"{', '.join(model.sensor_names)} (channels are named <sensor>_<gyr|acc|mag>)"
            )
        if channel not in model.channels(sensor):
            raise ValueError(
                f"{item!r}: sensor {sensor!r} of model {model.name!r} has no {channel!r} "
                f"channel; it has {', '.join(model.channels(sensor))}"
            )
    for entry in spec["sensor"]:
        dropped = [c for c in model.channels(entry["name"]) if f"{entry['name']}_{c}" in removed]
        if not dropped:
            continue
        kept = [c for c in model.channels(entry["name"]) if c not in dropped]
        if not kept:
            raise ValueError(
                f"removing {', '.join(dropped)} would leave sensor {entry['name']!r} of model "
                f"{model.name!r} without readings; keep at least one of its channels"
            )
        entry["channels"] = kept
        noise = entry.get("noise")
        if noise is not None:
            for c in dropped:
                noise.pop(c, None)
    spec["name"] = name or f"{model.name} without {', '.join(removed)}"
    return model_from_spec(spec)


def _sensor_entry(spec: dict[str, Any], sensor: str) -> dict[str, Any]:
    for entry in spec["sensor"]:
        if entry["name"] == sensor:
            return entry
    names = ", ".join(e["name"] for e in spec["sensor"])
    raise ValueError(f"model {spec['name']!r} has no sensor {sensor!r}; its sensors are {names}")


def _to_toml(spec: Mapping[str, Any]) -> str:
    lines: list[str] = []
    tables: list[tuple[str, Mapping[str, Any]]] = []
    arrays: list[tuple[str, Sequence[Mapping[str, Any]]]] = []
    for key, value in spec.items():
        if isinstance(value, Mapping):
            tables.append((key, value))
        elif isinstance(value, list) and value and isinstance(value[0], Mapping):
            arrays.append((key, value))
        else:
            lines.append(f"{key} = {_value(value)}")
    for key, table in tables:
        lines += ["", f"[{key}]", *(f"{k} = {_value(v)}" for k, v in table.items())]
    for key, entries in arrays:
        for entry in entries:
            lines += ["", f"[[{key}]]", *(f"{k} = {_value(v)}" for k, v in entry.items())]
    return "\n".join(lines) + "\n"


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"a model holds finite numbers only, not {value!r}")
        return repr(value)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} into a model file")
