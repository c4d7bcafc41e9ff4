"""The description of the machine that every benchmark prints beside its numbers."""

from __future__ import annotations

import os
import platform

import numpy as np


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def describe() -> str:
    """Cores, CPU model, OS, Python and numpy versions (and any OpenBLAS override in force,
    since it changes numpy's small-matrix speed)."""
    parts = [
        f"{os.cpu_count()} cores", cpu_model(), platform.system(),
        f"Python {platform.python_version()}", f"numpy {np.__version__}",
    ]
    parts += [f"{k}={os.environ[k]}" for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
              if k in os.environ]
    return ", ".join(parts)


def load() -> str:
    """The 1-minute load average: above the core count, other work shared the machine and
    the timings beside it are slower than the machine can do."""
    return f"load average {os.getloadavg()[0]:.2f}"
