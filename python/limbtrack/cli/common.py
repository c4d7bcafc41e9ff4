"""What the command groups share: argument types, the model option, the guard of writes."""

from __future__ import annotations

import argparse
import math
import textwrap
from collections.abc import Callable, Sequence
from typing import Any


class Formatter(argparse.RawDescriptionHelpFormatter):
    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=32)


class UsageError(Exception):
    pass


def wrap(text: str) -> str:
    # The formatter keeps text as written (for the examples), so descriptions are wrapped here.
    return textwrap.fill(text, width=88)


def number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive(text: str) -> float:
    value = number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not positive")
    return value


def positive_or_inf(text: str) -> float:
    """A positive number, or ``inf`` for a time constant that never lets go."""
    return math.inf if text.strip().lower() in ("inf", "infinity") else positive(text)


def probability(text: str) -> float:
    value = number(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a probability between 0 and 1")
    return value


def non_negative(text: str) -> float:
    value = number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative")
    return value


def one_or_list(item: Callable[[str], float]) -> Callable[[str], float | list[float]]:
    def parse(text: str) -> float | list[float]:
        parts = [p.strip() for p in text.split(",")]
        values = [item(p) for p in parts]
        return values[0] if len(values) == 1 else values

    return parse


def gyr_bias(text: str) -> float | list[float]:
    values = numbers(text)
    if len(values) == 1:
        if values[0] < 0:
            raise argparse.ArgumentTypeError(f"{text!r}: a standard deviation cannot be negative")
        return values[0]
    if len(values) != 3:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected one standard deviation or three bias values x,y,z"
        )
    return values


def numbers(text: str) -> list[float]:
    return [number(p.strip()) for p in text.split(",")]


def names(text: str) -> list[str]:
    names = [p.strip() for p in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"{text!r}: empty name in the comma-separated list")
    return names


def count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not at least 1")
    return value


def add_model(parser: argparse.ArgumentParser, of_file: bool = False) -> None:
    """``--model``; ``of_file``: a file's joint states are read by its header without it, as
    ``evaluate`` reads them (see :func:`limbtrack.io.recording.model_of`)."""
    if of_file:
        parser.add_argument("--model", metavar="NAME|FILE.toml",
                            help="builtin model name or TOML model file (default: the builtin "
                            "model whose joints the file's header names)")
    else:
        parser.add_argument("--model", default="arm5", metavar="NAME|FILE.toml",
                            help="builtin model name or TOML model file (default: arm5)")


def check_writes(
    outputs: Sequence[tuple[str, str | None]],
    inputs: Sequence[tuple[str, str | None]] = (),
    parents: bool = False,
) -> None:
    """Refuse, before the command does any work, what its writes would do wrong: an output
    the system would not open as the file it reads as (:func:`limbtrack.io.streams.output_target`;
    with ``parents``, its missing folders are to be made), one that is an input (the same file
    by another path or a hard link: the atomic write would replace the input with the
    result), and two outputs that are one file (one would be lost). ``outputs`` and
    ``inputs`` are pairs of what the file is ("the estimate", "the model") and its path;
    None and ``"-"`` (standard input or output) are no file."""
    from limbtrack.io.streams import file_identity, output_target

    read = [(what, path, file_identity(path)) for what, path in inputs if path not in (None, "-")]
    written: dict[tuple[object, ...], tuple[str, str]] = {}
    for what, path in outputs:
        if path is None or path == "-":
            continue
        key = file_identity(output_target(path, parents))
        for role, source, identity in read:
            if key == identity:
                raise ValueError(f"{path} is the same file as {source}: {what} would replace "
                                 f"{role}; choose another name")
        if key in written:
            other_what, other = written[key]
            raise ValueError(f"{path} is the same file as {other}: {other_what} and {what} "
                             "would overwrite each other; give them different names")
        written[key] = (what, path)


def model_input(name_or_path: str | None) -> tuple[str, str | None]:
    """The ``--model`` option as an input of :func:`check_writes`: its file, or no file for a
    builtin model's name or none given."""
    from limbtrack.body.model import model_file

    return ("the model", None if name_or_path is None else model_file(name_or_path))


def choose_one(name: str, choices: str):  # type: ignore[no-untyped-def]
    def run(args: argparse.Namespace) -> int:
        raise UsageError(f"{name}: choose one: {choices}")

    return run


def command(
    commands: argparse._SubParsersAction, name: str, **kwargs: Any  # type: ignore[type-arg]
) -> argparse.ArgumentParser:
    """A command's parser, its description wrapped and its examples kept as written."""
    kwargs["description"] = wrap(kwargs["description"])
    return commands.add_parser(name, formatter_class=Formatter, **kwargs)  # type: ignore[no-any-return]


def span(text: str) -> tuple[float, float]:
    parts = text.split(":")
    try:
        start, stop = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a time span START:STOP in seconds, e.g. 0:2.5"
        ) from None
    if not stop > start:
        raise argparse.ArgumentTypeError(f"{text!r}: STOP must come after START")
    return start, stop
