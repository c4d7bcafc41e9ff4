"""Finding a kinematic model by name (builtin or shipped with the package) or TOML file."""

from __future__ import annotations

import os
import warnings
from importlib import resources

from limbtrack._core import Model

__all__ = ["Model", "ModelWarning", "default_algorithm", "is_tree", "load_model", "model_file",
           "model_names", "warn_unobserved"]


class ModelWarning(UserWarning):
    """A model that tracks, but not all of what it describes."""


def warn_unobserved(model: Model) -> None:
    """Warn when some of ``model``'s joints turn no sensor: their estimates then rest on the
    process model (and lever arms, if any), and their standard deviations grow to say so."""
    hidden = model.unobserved_joints
    if hidden:
        warnings.warn(ModelWarning(
            f"model {model.name!r}: {len(hidden)} of {model.n_joints} joints turn no sensor "
            f"({', '.join(hidden[:8])}{', ...' if len(hidden) > 8 else ''}): no reading tells "
            "their angles apart; add a sensor beyond each, or fix them (a model without them)"),
            stacklevel=3)


def _packaged() -> dict[str, str]:
    """Models shipped as TOML files in ``limbtrack/models``: name -> file text."""
    folder = resources.files("limbtrack") / "models"
    if not folder.is_dir():
        return {}
    return {
        entry.name[: -len(".toml")]: entry.read_text(encoding="utf-8")
        for entry in folder.iterdir()
        if entry.name.endswith(".toml")
    }


def model_names() -> list[str]:
    """Names :func:`load_model` knows: the core's builtin models, then the packaged ones."""
    builtin = list(Model.builtin_names())
    return builtin + sorted(n for n in _packaged() if n not in builtin)


def is_tree(model: Model) -> bool:
    """Whether the sensors sit on branches (two arms on one torso): some two sensors each
    depend on a joint the other does not, where on a chain one's joints hold the other's."""
    joints = [set(model.depends_on(s)) for s in model.sensor_names]
    return any(not (a <= b or b <= a) for i, a in enumerate(joints) for b in joints[i + 1:])


def default_algorithm(model: Model) -> str:
    """The estimator ``limbtrack track`` and :func:`limbtrack.track` use unless told: the
    leaf-to-root sweep ``"s2s1"`` on a tree, where each message runs over one branch and
    a sweep back would double the cost; ``"s2s1s2"`` on a chain, as the paper does."""
    return "s2s1" if is_tree(model) else "s2s1s2"


def load_model(name_or_path: str | os.PathLike[str] | Model) -> Model:
    """A model by name (``"arm5"``, ``"segment3"``; see :func:`model_names`) or a model read
    from a ``.toml`` file.

    A name that is not a known model but names an existing file, or that looks like a path
    (ends in ``.toml`` or contains a directory separator), is read as a TOML model. Errors are
    ``ValueError`` (a malformed model, with the file name in front of the position the core
    reports, e.g. ``"model.toml: line 3, column 5: ..."``) or ``OSError`` (an unreadable file).
    """
    if isinstance(name_or_path, Model):
        return name_or_path
    text = os.fspath(name_or_path)
    path = model_file(text)
    if path is None:
        if text in Model.builtin_names():
            return Model.builtin(text)
        return _parse(_packaged()[text], f"<model {text}>")
    if not _looks_like_path(path) and not os.path.exists(path):
        raise ValueError(
            f"unknown model {text!r}: not a known model ({', '.join(model_names())}) nor "
            "an existing .toml file"
        )
    with open(path, encoding="utf-8") as f:
        source = f.read()
    return _parse(source, path)


def model_file(name_or_path: str | os.PathLike[str]) -> str | None:
    """The file :func:`load_model` reads for ``name_or_path``, or None for the name of a
    builtin or packaged model."""
    text = os.fspath(name_or_path)
    if not _looks_like_path(text) and (text in Model.builtin_names() or text in _packaged()):
        return None
    return text


def _looks_like_path(text: str) -> bool:
    return text.endswith(".toml") or os.sep in text or (os.altsep or os.sep) in text


def _parse(source: str, where: str) -> Model:
    try:
        return Model.from_toml(source)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
