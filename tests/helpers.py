"""Plain functions and constants the test modules share (fixtures are in conftest.py)."""

import subprocess
import sys

import numpy as np

#: The command line, run as the installed package's module so that it is this checkout's.
LIMBTRACK = [sys.executable, "-m", "limbtrack"]


def run(*args, stdin=None, cwd=None):
    """``limbtrack`` with ``args``, its output captured as text."""
    return subprocess.run(
        [*LIMBTRACK, *map(str, args)], input=stdin, capture_output=True, text=True, cwd=cwd,
        timeout=300,
    )


def unit(v):
    return v / np.linalg.norm(v)


def wrap_deg(angle):
    """Angles moved into [-180, 180) degrees."""
    return (angle + 180.0) % 360.0 - 180.0
