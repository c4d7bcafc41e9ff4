"""Speed of the estimators from Python, side by side with a filterpy UKF on the same model and data.

On simulated arm5 recordings (`paper` scenario, 100 Hz, model noise), prints Markdown tables of:
- microseconds per sample of the batch call (`Tracker.run` on the whole recording, best of
  several repeats, the estimators' rounds interleaved) and of the streaming call (one
  `Tracker.step` per sample) over 60 s, and the batch call over 1 h (360,000 samples), with
  each estimator's q RMSE;
- the peer: a UKF written with filterpy's `UnscentedKalmanFilter` and `MerweScaledSigmaPoints`
  (alpha = 1, beta = 2, kappa = 0), `Model.measure` as h(x) for one sigma point at a time, run on
  the same data as limbtrack's `ukf` with the same model, noise and initial state (the true state
  at the first sample, std 0.1 rad, 1 rad/s, 5 rad/s^2): times, ratios, both q RMSEs and the
  largest difference between the two estimates; beside them `limbtrack track` with `ukf` and
  no bias states from the shell, end to end, the start-up removed by the difference of two
  lengths;
- wall time of `limbtrack track FOLDER -o OUT` on several 60 s recordings with one worker
  and with one per core;
- peak memory of tracking 1 h: the growth of the process's peak resident set during
  `limbtrack.track` (which keeps its result), during chunked `Tracker.run` calls whose results
  are dropped, and during one `Tracker.run` over the whole hour, each in a fresh process, against
  60 s of the same.

    python benchmarks/speed.py [--repeats 3] [--peer-duration 60] [--long 3600] [--files 8]

Needs filterpy (`pip install '.[benchmark]'`).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from estimators import ESTIMATORS, SEED_MODEL, batch_us, interleaved_us, streaming_us
from machine import describe, load

import limbtrack
from limbtrack import _core
from limbtrack.body.spec import model_spec
from limbtrack.tracking.pipeline import CHUNK_SIZE

RATE_HZ = 100.0
#: Initial standard deviations of q, dq, ddq given to both UKFs (limbtrack's default).
INIT_STD = np.array([0.1, 1.0, 5.0])
MIB = 2.0**20


def q_rmse(mean: np.ndarray, truth: np.ndarray, n: int) -> float:
    """RMSE of the joint angles [rad] over all samples and joints, modulo 2 pi."""
    error = np.angle(np.exp(1j * (mean[:, :n] - truth[:, :n])))
    return float(np.sqrt(np.mean(error**2)))


def model_noise(model: _core.Model) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint white-jerk density and per-reading noise std, as the model file states them."""
    spec = model_spec(model)
    default = spec["noise"]
    jerk = np.array([joint.get("jerk", default["jerk"]) for joint in spec["joint"]])
    std = [
        sensor.get("noise", {}).get(channel, default[channel])
        for sensor in spec["sensor"]
        for channel in sensor.get("channels", ["gyr", "acc", "mag"])
        for _axis in "xyz"
    ]
    return jerk, np.array(std)


def filterpy_ukf(model: _core.Model, t: np.ndarray, z: np.ndarray,
                 x0: np.ndarray) -> tuple[float, np.ndarray, float]:
    """The peer, as a filterpy user writes it: seconds of the sample loop, the estimate, and
    the seconds per sample that its h(x) calls alone take (timed apart, after the loop).

    The state is the joint angles, then each joint's [dq, ddq]: the order in which limbtrack's
    UKF factors the covariance, so that both filters take the same matrix square root and draw
    the same sigma points. The estimate is returned in edge order (all q, all dq, all ddq) like
    `Tracker.run`'s.
    """
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    n = model.n_joints
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-9):
        raise ValueError("the filterpy peer is written for a fixed sampling step")
    transition = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    white_jerk = np.array([
        [dt**5 / 20, dt**4 / 8, dt**3 / 6],
        [dt**4 / 8, dt**3 / 3, dt**2 / 2],
        [dt**3 / 6, dt**2 / 2, dt],
    ])
    jerk, std = model_noise(model)
    # Position k of the filter's state holds entry order[k] of the per-joint block stack.
    order = np.r_[np.arange(0, 3 * n, 3), [i for i in range(3 * n) if i % 3]]
    F = np.kron(np.eye(n), transition)[np.ix_(order, order)]
    blocks = np.empty(3 * n)

    def fx(x, dt):  # type: ignore[no-untyped-def]
        return F @ x

    def hx(x):  # type: ignore[no-untyped-def]
        blocks[order] = x
        b = blocks.reshape(n, 3)
        return model.measure(b[None, :, 0], b[None, :, 1], b[None, :, 2])[0]

    points = MerweScaledSigmaPoints(3 * n, alpha=1.0, beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(3 * n, z.shape[1], dt, hx, fx, points)
    ukf.x = x0.reshape(3, n).T.ravel()[order]
    ukf.P = np.diag(np.tile(INIT_STD**2, n)[order])
    ukf.Q = np.kron(np.diag(jerk), white_jerk)[np.ix_(order, order)]
    ukf.R = np.diag(std**2)
    out = np.empty((len(t), 3 * n))
    start = time.perf_counter()
    # The first sample is the time of the initial state: an update without a prediction,
    # from the prior's own sigma points.
    ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)
    for k in range(len(t)):
        if k:
            ukf.predict()
        ukf.update(z[k])
        blocks[order] = ukf.x
        out[k] = blocks.reshape(n, 3).T.ravel()
    seconds = time.perf_counter() - start
    repeats = 200
    start = time.perf_counter()
    for _ in range(repeats):
        for sigma in ukf.sigmas_f:
            hx(sigma)
    return seconds, out, (time.perf_counter() - start) / repeats


def peak_resident_bytes() -> int:
    """The process's peak resident set so far (Linux). Not getrusage's ru_maxrss: Linux keeps
    that across exec, so a spawned child would start with its parent's peak."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmHWM in /proc/self/status")


def _peak_growth(kind: str, data: str) -> tuple[float, float, int]:
    """In a fresh process: growth of the peak resident set [bytes] while tracking the
    recording saved in `data`, the seconds it took, and the bytes of the result kept."""
    model = _core.Model.builtin("arm5")
    # Loaded whole, with no temporary copy, so that the peak so far is the recording itself.
    t = np.load(os.path.join(data, "t.npy"))
    z = np.load(os.path.join(data, "z.npy"))
    recording = limbtrack.Recording(t, z, list(model.measurement_columns()))
    before = peak_resident_bytes()
    start = time.perf_counter()
    if kind == "track":
        estimate = limbtrack.track(model, recording, "s2s1s2", SEED_MODEL)
        kept = estimate.mean.nbytes + estimate.std.nbytes
    elif kind == "chunks":
        tracker = _core.Tracker(model, "s2s1s2", SEED_MODEL)
        for first in range(0, len(t), CHUNK_SIZE):
            tracker.run(t[first:first + CHUNK_SIZE], z[first:first + CHUNK_SIZE])
        kept = 0
    else:
        mean, std = _core.Tracker(model, "s2s1s2", SEED_MODEL).run(t, z)
        kept = mean.nbytes + std.nbytes
    seconds = time.perf_counter() - start
    return float(peak_resident_bytes() - before), seconds, kept


def peak_growth(kind: str, data: str) -> tuple[float, float, int]:
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as pool:
        return pool.submit(_peak_growth, kind, data).result()


def many_files_seconds(folder: str, jobs: int) -> float:
    """Wall time of one `limbtrack track FOLDER -o OUT --jobs N` from the shell."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "limbtrack", "track", folder, "-o", out,
                        "--jobs", str(jobs)], check=True, capture_output=True)
        return time.perf_counter() - start


def short_table(model: _core.Model, t: np.ndarray, z: np.ndarray, truth: np.ndarray,
                repeats: int) -> dict[str, float]:
    """Batch and streaming us/sample and q RMSE of every estimator; returns the batch us."""
    print(f"## {t[-1] - t[0] + 1 / RATE_HZ:g} s arm5 recording ({len(t)} samples, "
          f"{RATE_HZ:g} Hz), best of {repeats}\n")
    print("| | " + " | ".join(ESTIMATORS) + " |")
    print("|---|" + "---|" * len(ESTIMATORS))
    batch = interleaved_us(model, ESTIMATORS, t, z, repeats)
    print("| us/sample, batch | " + " | ".join(f"{batch[e][0]:.2f}" for e in ESTIMATORS) + " |")
    streaming = [min(streaming_us(model, name, t, z) for _ in range(repeats))
                 for name in ESTIMATORS]
    print("| us/sample, streaming | " + " | ".join(f"{v:.2f}" for v in streaming) + " |")
    print("| q RMSE [rad] | " + " | ".join(
        f"{q_rmse(batch[e][1], truth, model.n_joints):.5f}" for e in ESTIMATORS) + " |")
    # The trackers' default adds a gyroscope-bias state per sensor: 21 states, not 15.
    biased = interleaved_us(model, ESTIMATORS, t, z, repeats, {"gyr_bias_walk": 1e-4})
    print("| us/sample, batch, with gyroscope-bias states (the default) | "
          + " | ".join(f"{biased[e][0]:.2f}" for e in ESTIMATORS) + " |")
    print("| the same, / ukf | "
          + " | ".join(f"{biased[e][0] / biased['ukf'][0]:.2f}" for e in ESTIMATORS) + " |")
    return {name: batch[name][0] for name in ESTIMATORS}


def peer_table(model: _core.Model, t: np.ndarray, z: np.ndarray, truth: np.ndarray,
               repeats: int, seed: int) -> None:
    n = model.n_joints
    same_start = {"init": "state", "x0": truth[0].tolist(), "init_std": INIT_STD.tolist()}
    ours_us, ours = batch_us(model, "ukf", t, z, repeats, same_start)
    ours_step_us = min(streaming_us(model, "ukf", t, z, same_start) for _ in range(repeats))
    duration = t[-1] - t[0] + 1 / RATE_HZ
    command_us = command_line_us(model, duration, seed, repeats)
    peer_seconds, peer, hx_seconds = filterpy_ukf(model, t, z, truth[0])
    peer_us = 1e6 * peer_seconds / len(t)
    print(f"\n## The same UKF in filterpy, first {duration:g} s "
          f"({len(t)} samples), both from the true initial state\n")
    print("| | limbtrack ukf, batch | limbtrack ukf, streaming | `limbtrack track`, end to end "
          "| filterpy UKF |")
    print("|---|---|---|---|---|")
    print(f"| us/sample | {ours_us:.2f} | {ours_step_us:.2f} | {command_us:.2f} | "
          f"{peer_us:.1f} |")
    print(f"| filterpy time / this | {peer_us / ours_us:.0f} | {peer_us / ours_step_us:.0f} | "
          f"{peer_us / command_us:.0f} | 1 |")
    print(f"| q RMSE [rad] | {q_rmse(ours, truth, n):.6f} | (same) | (its own start fit) | "
          f"{q_rmse(peer, truth, n):.6f} |")
    print(f"\n`limbtrack track`: `limbtrack track rec.csv -o est.csv --algorithm ukf "
          f"--gyr-bias-walk 0` from the shell, the difference of a {duration:g} s and a "
          f"{10 * duration:g} s recording, so that start-up cancels.")
    print(f"\nLargest difference between the two estimates: {np.abs(ours - peer).max():.1e} "
          f"(any state, any sample). Of the peer's {peer_us:.0f} us/sample, its "
          f"{6 * n + 1} `Model.measure` calls (h(x) at each sigma point) take "
          f"{1e6 * hx_seconds:.0f} us; the rest is filterpy's own work.")


def command_line_us(model: _core.Model, duration: float, seed: int, repeats: int) -> float:
    """Microseconds per sample of `limbtrack track REC -o EST --algorithm ukf` without bias
    states, end to end from the shell (reading the CSV, tracking, writing the CSV), the
    start-up (interpreter, imports, the start fit) removed by the difference of a recording of
    `duration` and one ten times as long; best of `repeats` rounds."""
    seconds = {}
    with tempfile.TemporaryDirectory() as folder:
        for length in (duration, 10 * duration):
            recording, _ = limbtrack.simulate(model, "paper", length, RATE_HZ, seed)
            rec, est = os.path.join(folder, "rec.csv"), os.path.join(folder, "est.csv")
            limbtrack.save_recording(rec, recording)
            argv = [sys.executable, "-m", "limbtrack", "track", rec, "-o", est,
                    "--algorithm", "ukf", "--gyr-bias-walk", "0"]
            best = np.inf
            for _ in range(repeats):
                start = time.perf_counter()
                subprocess.run(argv, check=True)
                best = min(best, time.perf_counter() - start)
            seconds[len(recording)] = best
    (short, t_short), (long, t_long) = sorted(seconds.items())
    return 1e6 * (t_long - t_short) / (long - short)


def many_files_table(model: _core.Model, files: int, duration: float, repeats: int) -> None:
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as folder:
        for seed in range(files):
            recording, _ = limbtrack.simulate(model, "paper", duration, RATE_HZ, seed)
            limbtrack.save_recording(os.path.join(folder, f"rec{seed}.csv"), recording)
        one, all_cores = (min(many_files_seconds(folder, jobs) for _ in range(repeats))
                          for jobs in (1, cores))
    print(f"\n## `limbtrack track FOLDER -o OUT`, {files} recordings of {duration:g} s "
          f"(s2s1s2; reading, tracking, writing, best of {repeats})\n")
    print("| --jobs | seconds | recordings/s |\n|---|---|---|")
    print(f"| 1 | {one:.2f} | {files / one:.2f} |")
    print(f"| {cores} | {all_cores:.2f} | {files / all_cores:.2f} |")
    print(f"\nSpeed-up with {cores} workers: {one / all_cores:.2f}")


def hour_table(model: _core.Model, t: np.ndarray, z: np.ndarray, truth: np.ndarray,
               short_us: dict[str, float]) -> None:
    print(f"\n## {t[-1] - t[0] + 1 / RATE_HZ:g} s recording ({len(t)} samples), "
          "one batch call each\n")
    print("| | " + " | ".join(ESTIMATORS) + " |")
    print("|---|" + "---|" * len(ESTIMATORS))
    hour = {name: batch_us(model, name, t, z, 1) for name in ESTIMATORS}
    print("| seconds | "
          + " | ".join(f"{hour[e][0] * len(t) / 1e6:.2f}" for e in ESTIMATORS) + " |")
    print("| us/sample | " + " | ".join(f"{hour[e][0]:.2f}" for e in ESTIMATORS) + " |")
    print("| us/sample, against the short recording | "
          + " | ".join(f"{hour[e][0] / short_us[e]:.2f}" for e in ESTIMATORS) + " |")
    print("| q RMSE [rad] | " + " | ".join(
        f"{q_rmse(hour[e][1], truth, model.n_joints):.5f}" for e in ESTIMATORS) + " |")


def memory_table(t: np.ndarray, z: np.ndarray, short: int) -> None:
    """Peak memory of tracking the first `short` samples and all of them."""
    print("\n## Memory (s2s1s2, each call in a fresh process; growth of the peak resident "
          "set during the call, beyond the recording itself)\n")
    print("| call | samples | seconds | peak growth [MiB] | result kept [MiB] | "
          "growth beyond the result [MiB] |")
    print("|---|---|---|---|---|---|")
    calls = {
        "track": f"`limbtrack.track` (chunks of {CHUNK_SIZE}, result kept)",
        "chunks": f"`Tracker.run` on chunks of {CHUNK_SIZE}, results dropped",
        "run": "`Tracker.run` on all samples at once",
    }
    with tempfile.TemporaryDirectory() as folder:
        recordings = {}
        for count in (short, len(t)):
            recordings[count] = os.path.join(folder, str(count))
            os.mkdir(recordings[count])
            np.save(os.path.join(recordings[count], "t.npy"), t[:count])
            np.save(os.path.join(recordings[count], "z.npy"), z[:count])
        for kind, label in calls.items():
            for count, data in recordings.items():
                growth, seconds, kept = peak_growth(kind, data)
                print(f"| {label} | {count} | {seconds:.2f} | {growth / MIB:.1f} | "
                      f"{kept / MIB:.1f} | {(growth - kept) / MIB:.1f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="short recording, s")
    parser.add_argument("--long", type=float, default=3600.0, help="long recording, s")
    parser.add_argument("--peer-duration", type=float, default=60.0,
                        help="length of the start of the short recording the filterpy peer "
                        "and limbtrack's ukf are compared on, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--files", type=int, default=8,
                        help="recordings in the many-files run (0: skip it)")
    args = parser.parse_args()

    import filterpy

    model = limbtrack.load_model("arm5")
    print(f"{describe()}, filterpy {filterpy.__version__}, limbtrack {limbtrack.__version__}; "
          f"{load()}\n")
    t, z, truth = _core.simulate(model, "paper", args.duration, RATE_HZ, args.seed)
    short_us = short_table(model, t, z, truth, args.repeats)
    peer = int(np.searchsorted(t, t[0] + args.peer_duration - 0.5 / RATE_HZ)) + 1
    peer_table(model, t[:peer], z[:peer], truth[:peer], args.repeats, args.seed)
    if args.files:
        many_files_table(model, args.files, args.duration, args.repeats)
    t_long, z_long, truth_long = _core.simulate(model, "paper", args.long, RATE_HZ, args.seed)
    hour_table(model, t_long, z_long, truth_long, short_us)
    del truth_long
    if sys.platform.startswith("linux"):
        memory_table(t_long, z_long, len(t))
    else:
        print("\nMemory: measured on Linux only (/proc/self/status).")
    print(f"\nAt the end: {load()}")


if __name__ == "__main__":
    main()
