"""Exit codes under load: `limbtrack evaluate`, `track` and `simulate`, each run many times on
CSV and on Parquet files beside a concurrent CPU load, and how many of the runs did not exit 0.

The inputs are made once by `limbtrack simulate` in a temporary folder (a recording, its
truth, and the estimate `limbtrack track` makes of it, in each format). The load is two
busy-loop processes, started here and stopped at the end whatever happens; each also stops
by itself once this script is gone or the time allowed for all runs is up. The runs of the
commands and formats take turns, so that a change in the machine's load falls on all of them
alike. Each run has a time limit (`--timeout`); one over it counts as `timeout`. Prints a
Markdown table: per command and format, the runs, the non-zero exits and the exit codes seen
(a negative code is the signal that ended the process: -6 is SIGABRT, a shell's 134), and
the last line a run of each such code wrote to standard error.

    python benchmarks/exits.py [--runs 300] [--duration 10] [--timeout 120]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator

FORMATS = ("csv", "parquet")

#: A process that keeps one core busy until its parent is gone or ``end`` (monotonic) passed.
BUSY_LOOP = """
import os, sys, time
parent, end = os.getppid(), float(sys.argv[1])
while os.getppid() == parent and time.monotonic() < end:
    for _ in range(100_000):
        pass
"""


def commands(fmt: str) -> dict[str, list[str]]:
    """The command lines of each command on the files of ``fmt``, run in the inputs' folder."""
    return {
        "evaluate": ["evaluate", f"est.{fmt}", "--truth", f"truth.{fmt}"],
        "track": ["track", f"rec.{fmt}", "-o", f"out.{fmt}"],
        "simulate": ["simulate", "--duration", "10", "-o", f"sim.{fmt}",
                     "--truth", f"simtruth.{fmt}"],
    }


def limbtrack(*args: str) -> list[str]:
    return [sys.executable, "-m", "limbtrack", *args]


def make_inputs(folder: str, duration: float) -> None:
    for fmt in FORMATS:
        subprocess.run(limbtrack("simulate", "--duration", str(duration), "-o", f"rec.{fmt}",
                                 "--truth", f"truth.{fmt}"), cwd=folder, check=True)
        subprocess.run(limbtrack("track", f"rec.{fmt}", "-o", f"est.{fmt}"), cwd=folder,
                       check=True)


@contextlib.contextmanager
def cpu_load(processes: int, seconds: float) -> Iterator[None]:
    """``processes`` busy loops for at most ``seconds``, stopped when the block ends."""
    end = time.monotonic() + seconds
    loops = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP, str(end)])
             for _ in range(processes)]
    try:
        yield
    finally:
        for loop in loops:
            loop.terminate()
        for loop in loops:
            try:
                loop.wait(timeout=5)
            except subprocess.TimeoutExpired:
                loop.kill()
                loop.wait()


def exit_code(argv: list[str], folder: str, timeout: float) -> tuple[int | str, str]:
    """How the run of ``argv`` ended, and the last line it wrote to standard error."""
    try:
        run = subprocess.run(argv, cwd=folder, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, errors="replace",
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", ""
    return run.returncode, (run.stderr.strip().splitlines() or [""])[-1]


def describe(code: int | str) -> str:
    if isinstance(code, int) and code < 0:
        return f"{code} ({signal.Signals(-code).name})"
    return str(code)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=300, help="runs of each command and format")
    parser.add_argument("--duration", type=float, default=10.0,
                        help="length of the recording read, s")
    parser.add_argument("--timeout", type=float, default=120.0, help="time limit of a run, s")
    parser.add_argument("--load", type=int, default=2, help="busy-loop processes beside")
    args = parser.parse_args()

    codes: dict[tuple[str, str], collections.Counter[int | str]] = collections.defaultdict(
        collections.Counter)
    said: dict[int | str, str] = {}
    order = [(name, fmt, argv) for fmt in FORMATS for name, argv in commands(fmt).items()]
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as folder:
        make_inputs(folder, args.duration)
        with cpu_load(args.load, args.runs * len(order) * args.timeout):
            for run in range(args.runs):
                for name, fmt, argv in order:
                    code, last = exit_code(limbtrack(*argv), folder, args.timeout)
                    codes[name, fmt][code] += 1
                    if code != 0:
                        said.setdefault(code, last)
                if (run + 1) % 25 == 0:
                    print(f"{run + 1} runs each, {time.monotonic() - start:.0f} s",
                          file=sys.stderr, flush=True)

    print(f"{args.runs} runs of each, {args.load} busy loops beside, "
          f"{time.monotonic() - start:.0f} s, load average at the end "
          f"{os.getloadavg()[0]:.2f}\n")
    print("| command | format | runs | non-zero exits | exit codes seen |")
    print("|---|---|---|---|---|")
    for name, fmt, _ in order:
        seen = codes[name, fmt]
        failed = sum(n for code, n in seen.items() if code != 0)
        listed = ", ".join(f"{describe(code)} ×{n}" for code, n in sorted(seen.items(), key=str))
        print(f"| {name} | {fmt} | {sum(seen.values())} | {failed} | {listed} |")
    for code, last in said.items():
        print(f"\n{describe(code)}: {last or '(nothing on standard error)'}")


if __name__ == "__main__":
    main()
