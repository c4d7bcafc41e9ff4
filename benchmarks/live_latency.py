"""Latency of live tracking over Lab Streaming Layer, as a user meets it.

A simulated arm5 recording (`paper` scenario, 100 Hz) is published in real time by
`limbtrack replay` and tracked by `limbtrack live`, each its own process; this script is the
consumer of the estimates, a pylsl inlet on the same machine. Per estimate:

- end to end: its arrival here less its LSL time stamp, which is the input sample's, stamped
  when replay sent it: two LSL hops, the waiting, the tracking step, the publishing;
- in live: `limbtrack live`'s own line, from the input's time stamp to the estimate leaving
  live, and from the sample leaving live's inlet to the estimate leaving live.

Prints the median and the 95th percentile, the samples that came back, and the machine.

    python benchmarks/live_latency.py [--duration 60] [--speed 1] [--algorithm s2s1s2]
        [--view-save live.rrd]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import numpy as np
import pylsl

import limbtrack
from limbtrack.live.lsl import require_pylsl

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from machine import describe, load  # noqa: E402

LIMBTRACK = [sys.executable, "-m", "limbtrack"]


def consume(name: str, arrivals: list[float], stamps: list[float], stop: threading.Event,
            connected: threading.Event) -> None:
    found = pylsl.resolve_byprop("name", name, 1, 60.0)
    if not found:
        raise SystemExit(f"no stream {name}")
    inlet = pylsl.StreamInlet(found[0], recover=True)
    inlet.time_correction(60.0)
    inlet.open_stream(60.0)
    connected.set()
    while not stop.is_set():
        row, stamp = inlet.pull_sample(0.1)
        if row is not None:
            arrivals.append(pylsl.local_clock())
            stamps.append(stamp)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="recording length, s")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed (1: real time)")
    parser.add_argument("--algorithm", default="s2s1s2")
    parser.add_argument("--view-save", help="have live draw the 3D view into this .rrd file")
    args = parser.parse_args()
    require_pylsl()  # liblsl's log off here too
    model = limbtrack.load_model("arm5")
    recording, _ = limbtrack.simulate(model, "paper", args.duration, 100.0, seed=0)
    lsl_in, lsl_out = (f"limbtrack-bench-{what}-{uuid.uuid4().hex[:8]}" for what in "io")
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "rec.csv")
        limbtrack.save_recording(path, recording)
        live_args = ["live", "--lsl-in", lsl_in, "--lsl-out", lsl_out, "--timeout", "30",
                     "--algorithm", args.algorithm]
        if args.view_save:
            live_args += ["--view-save", args.view_save]
        live = subprocess.Popen([*LIMBTRACK, *live_args], stderr=subprocess.PIPE, text=True)
        arrivals: list[float] = []
        stamps: list[float] = []
        stop, connected = threading.Event(), threading.Event()
        consumer = threading.Thread(target=consume,
                                    args=(lsl_out, arrivals, stamps, stop, connected))
        consumer.start()
        connected.wait(60.0)
        start = time.monotonic()
        replay = subprocess.run([*LIMBTRACK, "replay", path, "--lsl", lsl_in, "--speed",
                                 str(args.speed)], capture_output=True, text=True)
        if replay.returncode:
            raise SystemExit(replay.stderr)
        _, live_err = live.communicate(timeout=120)
        stop.set()
        consumer.join()
    latency = 1e3 * (np.array(arrivals) - np.array(stamps))
    print(f"arm5, {args.algorithm}, {len(recording)} samples at 100 Hz, replay speed "
          f"{args.speed:g} ({time.monotonic() - start:.0f} s)"
          + (", with the 3D view written" if args.view_save else ""))
    print(f"came back: {len(latency)} of {len(recording)}")
    print(f"end to end (replay's time stamp to arrival here): median {np.median(latency):.2f} "
          f"ms, 95th percentile {np.percentile(latency, 95):.2f} ms, max {latency.max():.2f} ms "
          f"(estimate {int(latency.argmax())}); after the start's first second: max "
          f"{latency[100:].max():.2f} ms")
    print(live_err.strip().splitlines()[-1])
    print(f"{describe()}; {load()}")


if __name__ == "__main__":
    main()
