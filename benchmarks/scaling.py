"""Cost per sample against model size: the full UKF against message passing (s2s1).

Serial chains (the default): for n = 1..15 joints, a random serial chain
(`limbtrack.body.chains.serial_chain`, fixed seed) with a sensor on every k-th segment and on the
last is simulated (`random` scenario, 100 Hz) and tracked by `Tracker.run` from the true
initial state, so that only the filter step is timed, not the initial posture fit. Prints a
Markdown table of microseconds per sample (best of several repeats) and q RMSE, fits the
growth exponent p of us/sample ~ n^p by least squares on log-log axes, and plots both to a PNG.

    python benchmarks/scaling.py [--max-joints 15] [--every 3] [--plot docs/figures/scaling.png]

Trees (`--trees`): for 1..6 limbs, `limbtrack.body.chains.limbed_tree` (a root of three joints on a
free base with one sensor, carrying limbs of arm5's build with two sensors each: 8..33
joints, 3..13 sensors) is simulated (`random`, carried about: 0.2 m peak below 0.8 Hz) and
tracked as the chains are but from the start posture the trackers fit (the state of a free
base has more than the joints' blocks); the cost is fitted and plotted against the number of
sensors, where message passing runs each sensor's transform over the root and its own limb.

    python benchmarks/scaling.py --trees [--max-limbs 6] [--plot docs/figures/scaling-trees.png]
"""

from __future__ import annotations

import argparse

import numpy as np
from estimators import batch_us
from machine import describe, load

from limbtrack import _core
from limbtrack.body.chains import limbed_tree, serial_chain

ESTIMATORS = ("ukf", "s2s1")
INIT_STD = [0.1, 1.0, 5.0]


def sigma_points(model: _core.Model) -> tuple[int, int]:
    """Sigma points per sample: the UKF's 6n + 1 over the whole state, each pushed through
    every sensor in one pass along the chain; s2s1's 6a + 1 per sensor over its a ancestor
    joints, each through that sensor alone."""
    ancestors = [len(model.depends_on(s)) for s in model.sensor_names]
    return 6 * model.n_joints + 1, sum(6 * a + 1 for a in ancestors)


def growth_exponent(n: np.ndarray, cost: np.ndarray) -> float:
    """p of cost ~ c n^p, least squares on log-log axes."""
    return float(np.polyfit(np.log(n), np.log(cost), 1)[0])


def plot(path: str, n: np.ndarray, cost: dict[str, np.ndarray], fit_from: int, machine: str,
         xlabel: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0), dpi=150)
    tail = n >= fit_from
    for (name, values), marker in zip(cost.items(), ("o", "s"), strict=False):
        p_all = growth_exponent(n, values)
        p_tail = growth_exponent(n[tail], values[tail])
        (line,) = ax.plot(n, values, marker=marker, linestyle=":", linewidth=0.8,
                          label=f"{name}: p = {p_all:.2f} (all), {p_tail:.2f} (x >= {fit_from})")
        slope, intercept = np.polyfit(np.log(n[tail]), np.log(values[tail]), 1)
        grid = np.linspace(fit_from, n.max(), 50)
        ax.plot(grid, np.exp(intercept) * grid**slope, color=line.get_color(), linewidth=1.2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = [v for v in (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 15) if v in n]
    ax.set_xticks(ticks, [str(v) for v in ticks])
    ax.minorticks_off()
    ax.set_xlabel(xlabel)
    ax.set_ylabel("microseconds per sample (batch call from Python)")
    ax.set_title(title)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(title=f"us/sample ~ x^p; lines: fit over x >= {fit_from}", loc="upper left")
    fig.text(0.99, 0.01, machine, ha="right", va="bottom", fontsize=7, color="0.4")
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-joints", type=int, default=15)
    parser.add_argument("--every", type=int, default=3, help="a sensor on every k-th segment")
    parser.add_argument("--duration", type=float, default=10.0, help="s per recording")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0, help="seed of the chains' geometry")
    parser.add_argument("--fit-from", type=int, default=5,
                        help="smallest n of the second exponent fit, where the per-call "
                        "overheads no longer dominate (default: 5)")
    parser.add_argument("--plot", metavar="PNG", help="write the figure here")
    parser.add_argument("--trees", action="store_true",
                        help="trees of 1..--max-limbs limbs in place of serial chains")
    parser.add_argument("--max-limbs", type=int, default=6)
    args = parser.parse_args()
    if args.trees:
        trees(args)
        return
    if not 1 <= args.fit_from < args.max_joints:
        parser.error("the exponent fits need --fit-from >= 1 and at least two sizes from it "
                     "to --max-joints")

    machine = f"{describe()}; {load()}"
    print(f"{machine}; {args.duration:g} s per chain at 100 Hz, "
          f"best of {args.repeats}\n")
    print("| n | sensors | readings | sigma points ukf, s2s1 | "
          + " | ".join(f"{e} us/sample" for e in ESTIMATORS) + " | ukf / s2s1 | "
          + " | ".join(f"{e} q RMSE [deg]" for e in ESTIMATORS) + " |")
    print("|---|---|---|---|" + "---|" * (2 * len(ESTIMATORS) + 1))
    sizes = np.arange(1, args.max_joints + 1)
    cost = {name: np.empty(len(sizes)) for name in ESTIMATORS}
    for i, n in enumerate(sizes):
        model = _core.Model.from_toml(serial_chain(int(n), args.every, args.seed))
        t, z, truth = _core.simulate(model, "random", args.duration, 100.0, args.seed)
        errors = []
        for name in ESTIMATORS:
            params = {"init": "state", "x0": truth[0].tolist(), "init_std": INIT_STD}
            cost[name][i], mean = batch_us(model, name, t, z, args.repeats, params)
            error = np.angle(np.exp(1j * (mean[:, :n] - truth[:, :n])))
            errors.append(np.degrees(np.sqrt(np.mean(error**2))))
        print(f"| {n} | {len(model.sensor_names)} | {z.shape[1]} | "
              + ", ".join(map(str, sigma_points(model))) + " | "
              + " | ".join(f"{cost[e][i]:.1f}" for e in ESTIMATORS)
              + f" | {cost['ukf'][i] / cost['s2s1'][i]:.2f} | "
              + " | ".join(f"{v:.3f}" for v in errors) + " |", flush=True)

    tail = sizes >= args.fit_from
    print("\nGrowth exponent p of us/sample ~ n^p (log-log least squares):")
    for name in ESTIMATORS:
        print(f"  {name}: {growth_exponent(sizes, cost[name]):.2f} over n = 1..{sizes[-1]}, "
              f"{growth_exponent(sizes[tail], cost[name][tail]):.2f} over "
              f"n = {args.fit_from}..{sizes[-1]}")
    print(f"At the end: {load()}")
    if args.plot:
        every = f"{args.every}{'st' if args.every == 1 else 'rd' if args.every == 3 else 'th'}"
        plot(args.plot, sizes, cost, args.fit_from, machine, "joints n (state dimension 3n)",
             f"Cost per sample against chain size: a sensor on every {every} segment and "
             "the last")
        print(f"\nfigure: {args.plot}")


def trees(args: argparse.Namespace) -> None:
    """The tree table, exponents against the number of sensors, and figure."""
    machine = f"{describe()}; {load()}"
    print(f"{machine}; {args.duration:g} s per tree at 100 Hz, best of {args.repeats}\n")
    print("| limbs | joints | sensors | sigma points ukf, s2s1 | "
          + " | ".join(f"{e} us/sample" for e in ESTIMATORS) + " | ukf / s2s1 | "
          + " | ".join(f"{e} q RMSE [deg]" for e in ESTIMATORS) + " |")
    print("|---|---|---|---|" + "---|" * (2 * len(ESTIMATORS) + 1))
    limbs = np.arange(1, args.max_limbs + 1)
    sensors = np.empty(len(limbs))
    cost = {name: np.empty(len(limbs)) for name in ESTIMATORS}
    for i, k in enumerate(limbs):
        model = _core.Model.from_toml(limbed_tree(int(k)))
        n = model.n_joints
        sensors[i] = len(model.sensor_names)
        t, z, truth = _core.simulate(model, "random", args.duration, 100.0, args.seed,
                                     {"base_motion": [0.2, 0.8]})
        errors = []
        for name in ESTIMATORS:
            cost[name][i], mean = batch_us(model, name, t, z, args.repeats)
            error = np.angle(np.exp(1j * (mean[:, :n] - truth[:, :n])))
            errors.append(np.degrees(np.sqrt(np.mean(error[t >= 1.0] ** 2))))
        print(f"| {k} | {n} | {int(sensors[i])} | "
              + ", ".join(map(str, sigma_points(model))) + " | "
              + " | ".join(f"{cost[e][i]:.0f}" for e in ESTIMATORS)
              + f" | {cost['ukf'][i] / cost['s2s1'][i]:.2f} | "
              + " | ".join(f"{v:.2f}" for v in errors) + " |", flush=True)
    print("\nGrowth exponent p of us/sample ~ sensors^p (log-log least squares):")
    for name in ESTIMATORS:
        print(f"  {name}: {growth_exponent(sensors, cost[name]):.2f} over "
              f"{int(sensors[0])}..{int(sensors[-1])} sensors")
    print(f"At the end: {load()}")
    if args.plot:
        plot(args.plot, sensors, cost, int(sensors[0]), machine,
             "sensors (a root sensor and two per limb)",
             "Cost per sample against tree size: 1 to "
             f"{args.max_limbs} limbs of arm5's build on a free root")
        print(f"\nfigure: {args.plot}")


if __name__ == "__main__":
    main()
