"""What the command groups share: argument types, the model option, output checks."""

from __future__ import annotations

import argparse
import math
import os
import textwrap
from collections.abc import Callable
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


def add_model(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="arm5", metavar="NAME|FILE.toml",
                        help="builtin model name or TOML model file (default: arm5)")


def check_output(path: str | None, *inputs: str | None, clash: str = "") -> None:
    """Refuse an output that cannot be written before doing the work, not after, and one
    that is one of ``inputs`` (the same file by another path or a hard link): the atomic
    write would replace that file with the result, and the input would be lost."""
    from limbtrack.io import same_file

    if path is None or path == "-":
        return
    if os.path.isdir(path):
        raise IsADirectoryError(21, "Is a directory", path)
    if not os.path.isdir(os.path.dirname(os.path.realpath(path))):
        raise FileNotFoundError(2, "No such file or directory", path)
    for source in inputs:
        if source is not None and source != "-" and same_file(path, source):
            raise ValueError(f"{path} is the same file as {source}: {clash}")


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
