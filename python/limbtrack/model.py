"""Finding a kinematic model by builtin name or TOML file."""

from __future__ import annotations

import os

from limbtrack._core import Model

__all__ = ["Model", "load_model"]


def load_model(name_or_path: str | os.PathLike[str] | Model) -> Model:
    """A builtin model by name (``"arm5"``) or a model read from a ``.toml`` file.

    A name that is not a builtin but names an existing file, or that looks like a path (ends
    in ``.toml`` or contains a directory separator), is read as a TOML model. Errors are
    ``ValueError`` (a malformed model, with the file name in front of the position the core
    reports, e.g. ``"model.toml: line 3, column 5: ..."``) or ``OSError`` (an unreadable file).
    """
    if isinstance(name_or_path, Model):
        return name_or_path
    text = os.fspath(name_or_path)
    builtin = list(Model.builtin_names())
    looks_like_path = (
        text.endswith(".toml") or os.sep in text or (os.altsep or os.sep) in text
    )
    if text in builtin and not looks_like_path:
        return Model.builtin(text)
    if not looks_like_path and not os.path.exists(text):
        raise ValueError(
            f"unknown model {text!r}: not a builtin model ({', '.join(builtin)}) nor an "
            "existing .toml file"
        )
    with open(text, encoding="utf-8") as f:
        source = f.read()
    try:
        return Model.from_toml(source)
    except ValueError as e:
        raise ValueError(f"{text}: {e}") from None
