"""End to end against in-process: what reading and writing add to tracking.

For each estimator (defaults) and file format, on simulated arm5 recordings (`paper` scenario,
100 Hz) of two lengths, times

- end to end: `limbtrack track rec.FMT -o est.FMT --algorithm ALG` from the shell, wall time;
- in-process: `Tracker(model, ALG).run(t, z)` on the same recording, already in memory;
- the reader and the writer alone: `load_recording` and `save_estimate` in-process,

each the best of `--repeats` rounds, a round running each of them once. Costs are per sample
from the difference of the two lengths, so that start-up (the interpreter, imports, the
tracker's start) cancels. The peak resident memory of the end-to-end command at each length
(the kernel's count for that process, as `/usr/bin/time -v` gives it) shows whether it grows
with the recording. Prints a Markdown table;
`--save FILE.json` keeps the numbers and `--before FILE.json` adds a saved run's end-to-end
cost and peak beside them (run the old code with `PYTHONPATH` pointing at its package to make
one).

    python benchmarks/io.py [--durations 60 600] [--repeats 3] [--save after.json]
        [--before before.json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial

import limbtrack

ALGORITHMS = ("ukf", "s2s1", "s2s1s2")


def formats() -> list[str]:
    # The package before the format registry wrote CSV whatever the extension.
    return ["csv", "parquet"] if importlib.util.find_spec("limbtrack.io.formats") else ["csv"]


def best_of_each(repeats: int, actions: dict[str, Callable[[], object]]) -> dict[str, float]:
    """The shortest wall time of each action over ``repeats`` rounds; each round runs every
    action once, so that a change in the machine's load falls on all of them alike."""
    seconds: dict[str, list[float]] = {name: [] for name in actions}
    for _ in range(repeats):
        for name, action in actions.items():
            start = time.perf_counter()
            action()
            seconds[name].append(time.perf_counter() - start)
    return {name: min(values) for name, values in seconds.items()}


def command_usage(argv: list[str]) -> tuple[float, float]:
    """Run ``argv`` to its end under ``/usr/bin/time``; its peak resident memory, MB (MiB),
    and the processor time it took, user and system, s (beside its wall time: the command
    tracks on one thread while others read, check and write). Not from this process's
    ``os.wait4``: Linux carries the peak of the process that forks across ``exec``, and this
    one holds the recordings and estimates."""
    with tempfile.NamedTemporaryFile("r") as out:
        subprocess.run(["/usr/bin/time", "-f", "%M %U %S", "-o", out.name, *argv], check=True)
        # %M: kilobytes (KiB); the last line, after any notes of time's own.
        peak, user, system = out.read().splitlines()[-1].split()
        return int(peak) / 1024, float(user) + float(system)


def run_tracker(model: limbtrack.Model, algorithm: str, recording: limbtrack.Recording) -> None:
    limbtrack.Tracker(model, algorithm).run(recording.t, recording.z)


def measure(durations: list[float], repeats: int) -> dict[str, dict[str, float]]:
    """Per (algorithm, format): seconds of each kind at each length, and the sample counts."""
    model = limbtrack.load_model("arm5")
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as folder:
        for duration in durations:
            recording, _ = limbtrack.simulate(model, "paper", duration=duration, seed=1)
            n = len(recording)
            for fmt in formats():
                rec = os.path.join(folder, f"rec{n}.{fmt}")
                est = os.path.join(folder, f"est{n}.{fmt}")
                limbtrack.save_recording(rec, recording)
                for algorithm in ALGORITHMS:
                    argv = [sys.executable, "-m", "limbtrack", "track", rec, "-o", est,
                            "--algorithm", algorithm]
                    usage = [command_usage(argv)]
                    estimate = limbtrack.load_estimate(est, model)
                    seconds = best_of_each(repeats, {
                        "end_to_end": lambda argv=argv, usage=usage: usage.append(
                            command_usage(argv)),
                        "run": partial(run_tracker, model, algorithm, recording),
                        "load": partial(limbtrack.load_recording, rec, model),
                        "save": partial(limbtrack.save_estimate, est, estimate),
                    })
                    row = results.setdefault(f"{algorithm} {fmt}", {})
                    row.update({f"{kind} {n}": value for kind, value in seconds.items()})
                    row[f"samples {n}"] = n
                    row[f"peak_mb {n}"] = max(peak for peak, _ in usage)
                    row[f"cpu {n}"] = min(cpu for _, cpu in usage[1:])
    return results


def lengths(row: dict[str, float]) -> tuple[int, int]:
    short, long = (int(k.split()[1]) for k in row if k.startswith("samples"))
    return short, long


def per_sample_us(row: dict[str, float], kind: str) -> float:
    short, long = lengths(row)
    return 1e6 * (row[f"{kind} {long}"] - row[f"{kind} {short}"]) / (long - short)


def peaks(row: dict[str, float]) -> str:
    """The end-to-end peaks at the two lengths, MB; a saved run may have none."""
    if not any(k.startswith("peak_mb") for k in row):
        return "(not measured)"
    return " / ".join(f"{row[f'peak_mb {n}']:.0f}" for n in lengths(row))


def table(results: dict[str, dict[str, float]],
          before: dict[str, dict[str, float]] | None) -> str:
    head = ["estimator", "format", "end to end µs/sample", "Tracker.run µs/sample", "ratio",
            "end to end, processor time µs/sample", "load_recording µs/sample",
            "save_estimate µs/sample", "peak MB short / long"]
    if before is not None:
        head += ["before: end to end µs/sample", "before: ratio", "before: peak MB"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, row in results.items():
        cost = {k: per_sample_us(row, k) for k in ("end_to_end", "run", "load", "save")}
        cpu = f"{per_sample_us(row, 'cpu'):.1f}" if any(k.startswith("cpu") for k in row) else ""
        cells = [*key.split(), f"{cost['end_to_end']:.1f}", f"{cost['run']:.1f}",
                 f"{cost['end_to_end'] / cost['run']:.2f}", cpu, f"{cost['load']:.2f}",
                 f"{cost['save']:.2f}", peaks(row)]
        if before is not None:
            if key in before:
                old_e2e = per_sample_us(before[key], "end_to_end")
                old_run = per_sample_us(before[key], "run")
                cells += [f"{old_e2e:.1f}", f"{old_e2e / old_run:.2f}", peaks(before[key])]
            else:
                cells += ["(no such format)", "", ""]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--durations", type=float, nargs=2, default=[60.0, 600.0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--save", metavar="FILE.json", help="keep the measured seconds")
    parser.add_argument("--before", metavar="FILE.json", help="a saved run to compare with")
    args = parser.parse_args()
    results = measure(args.durations, args.repeats)
    if args.save:
        with open(args.save, "w") as f:
            json.dump(results, f, indent=1)
    before = None
    if args.before:
        with open(args.before) as f:
            before = json.load(f)
    print(table(results, before))


if __name__ == "__main__":
    main()
