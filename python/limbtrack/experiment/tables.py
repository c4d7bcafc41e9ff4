"""Tables of an experiment's results (the seed's Table I, per joint, NEES, every run, the
sweeps), as Markdown and CSV."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from limbtrack.experiment.conditions import QUANTITIES, Result, _runs
from limbtrack.experiment.runs import SweepResult
from limbtrack.experiment.statistics import Spread, nees_band, spread
from limbtrack.io.streams import open_output, output_folder

__all__ = [
    "Table",
    "nees_table",
    "per_joint_table",
    "report",
    "runs_table",
    "sweep_tables",
    "table_one",
    "to_markdown",
    "write_outputs",
]


@dataclass(frozen=True)
class Table:
    """A table as formatted text cells (for Markdown) and as numbers (for CSV)."""

    #: File name stem of the CSV.
    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    #: One dictionary per CSV row, the same keys in each.
    records: list[dict[str, Any]]
    #: Text under the table: what the numbers are.
    note: str = ""

    def to_markdown(self) -> str:
        lines = [
            f"**{self.title}**",
            "",
            "| " + " | ".join(self.header) + " |",
            "|" + "|".join("---" for _ in self.header) + "|",
            *("| " + " | ".join(row) + " |" for row in self.rows),
        ]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines)

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        with open_output(path) as f:
            writer = csv.DictWriter(f, fieldnames=list(self.records[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows(self.records)


def _decimals(value: float) -> int:
    """Decimals that show three significant digits of ``value``."""
    if not math.isfinite(value) or value == 0:
        return 3
    return max(0, 2 - math.floor(math.log10(abs(value))))


def _format_spread(s: Spread, decimals: int) -> str:
    if s.n < 2:
        return f"{s.mean:.{decimals}f}"
    d = decimals
    return f"{s.mean:.{d}f} ± {s.std:.{d}f} [{s.low:.{d}f}, {s.high:.{d}f}]"


def _spread_record(s: Spread) -> dict[str, float]:
    return {"mean": s.mean, "std": s.std, "ci95_low": s.low, "ci95_high": s.high, "runs": s.n}


_SPREAD_NOTE = (
    "Cells: mean over runs ± sample standard deviation across runs [95 % confidence interval "
    "of the mean, Student t with runs - 1 degrees of freedom]."
)


def _spread_rows(
    result: Result, label: Callable[[int], list[str]], per_run: Callable[[str], np.ndarray],
    keys: Callable[[int], dict[str, Any]],
) -> tuple[list[list[str]], list[dict[str, Any]]]:
    """One row per column of ``per_run(estimator)`` (runs x rows), one cell per estimator."""
    values = {e: per_run(e) for e in result.estimators}
    rows, records = [], []
    for i in range(values[result.estimators[0]].shape[1]):
        spreads = {e: spread(v[:, i]) for e, v in values.items()}
        # One number of decimals per row, so that the estimators line up.
        d = _decimals(min(s.mean for s in spreads.values()))
        rows.append([*label(i), *(_format_spread(s, d) for s in spreads.values())])
        records += [{**keys(i), "estimator": e, **_spread_record(s)} for e, s in spreads.items()]
    return rows, records


def table_one(result: Result) -> Table:
    """The seed's Table I: RMSE of q, dq and ddq averaged over the joints, one column per
    estimator, with the spread across runs."""
    rows, records = _spread_rows(
        result,
        lambda k: [f"{QUANTITIES[k][0]} [{QUANTITIES[k][1]}]"],
        result.joint_mean_rmse,
        lambda k: {"quantity": QUANTITIES[k][0], "unit": QUANTITIES[k][1]},
    )
    return Table(
        "table1",
        "Table I: RMSE averaged over the joints",
        ["", *result.estimators],
        rows,
        records,
        f"{result.describe()}. RMSE of each joint over each run, averaged over the "
        f"{len(result.joints)} joints. {_SPREAD_NOTE}",
    )


def per_joint_table(result: Result) -> Table:
    """RMSE of each joint's q, dq and ddq, one column per estimator."""
    n = len(result.joints)

    def column(i: int) -> tuple[str, str, str, str]:
        k, j = divmod(i, n)
        unit = QUANTITIES[k][1]
        return f"{'d' * k}{result.joints[j]}", result.joints[j], result.joint_labels[j], unit

    rows, records = _spread_rows(
        result,
        lambda i: [f"{column(i)[0]} [{column(i)[3]}]", column(i)[2]],
        result.rmse,
        lambda i: dict(zip(("column", "joint", "label", "unit"), column(i), strict=True)),
    )
    return Table(
        "per_joint",
        "RMSE per joint",
        ["", "joint", *result.estimators],
        rows,
        records,
        f"{result.describe()}. {_SPREAD_NOTE}",
    )


def nees_table(result: Result) -> Table:
    """Mean NEES of the whole state and of the joint angles alone, against the chi-square band;
    and the reported standard deviation of q against the actual error."""
    n = len(result.joints)
    runs = len(result.seeds)
    full_band, q_band = nees_band(3 * n, runs), nees_band(n, runs)
    rows, records = [], []
    for e in result.estimators:
        cells: list[str] = []
        record: dict[str, Any] = {"estimator": e, "runs": runs}
        for label, dof, band, q_only in (("state", 3 * n, full_band, False),
                                         ("q", n, q_band, True)):
            averaged = result.run_averaged_nees(e, q_only)
            mean = float(np.mean(averaged))
            inside = float(np.mean((averaged >= band[0]) & (averaged <= band[1])))
            if mean > band[1]:
                verdict = "above: overconfident"
            elif mean < band[0]:
                verdict = "below: too cautious"
            else:
                verdict = "inside"
            cells += [f"{mean:.2f} ({verdict})", f"{100 * inside:.0f} %"]
            record.update({
                f"nees_{label}": mean, f"dof_{label}": dof, f"band_low_{label}": band[0],
                f"band_high_{label}": band[1], f"fraction_in_band_{label}": inside,
            })
        actual = float(np.mean(result.joint_mean_rmse(e)[:, 0]))
        reported = float(np.mean([r.reported_std[:n].mean() for r in result.runs[e]]))
        cells += [f"{reported:.{_decimals(reported)}f}", f"{actual / reported:.2f}"]
        record.update({"reported_std_q": reported, "rmse_q": actual,
                       "rmse_over_reported_q": actual / reported})
        rows.append([e, *cells])
        records.append(record)
    return Table(
        "nees",
        "Consistency: normalized estimation error squared (NEES)",
        ["", f"NEES, state ({3 * n} dof)", "samples in band", f"NEES, q ({n} dof)",
         "samples in band", "reported std of q [rad]", "RMSE / reported std, q"],
        rows,
        records,
        f"{result.describe()}. NEES = e^T P^-1 e at each sample, e the error of the estimate "
        "(joint angle errors wrapped to [-pi, pi)) and P its reported covariance; averaged over "
        "the runs at each sample, then over time. For a consistent estimator the run average "
        "at one sample, times the number of runs, is chi-square with dof x runs degrees of "
        "freedom: its 95 % band, chi2.ppf([0.025, 0.975], dof x runs) / runs, is "
        f"[{full_band[0]:.2f}, {full_band[1]:.2f}] for the state and "
        f"[{q_band[0]:.2f}, {q_band[1]:.2f}] for q ({runs} runs). 'samples in band': how often "
        "the run average falls in it (95 % if consistent). The time average of that run "
        "average is compared with the same band; averaging over time narrows its spread "
        "further, so a time average outside the band is a clear sign of inconsistency. "
        "Reported std of q: root of the mean reported variance, averaged over the joints; "
        "RMSE / reported std is 1 when the reported uncertainty of q is right.",
    )


def _run_records(result: Result, extra: Mapping[str, Any]) -> list[dict[str, Any]]:
    columns = [f"{'d' * k}{j}" for k in range(3) for j in result.joints]
    return [
        {
            **extra, "estimator": e, "seed": r.seed,
            **{f"rmse_{c}": float(v) for c, v in zip(columns, r.rmse, strict=True)},
            "nees_state": float(np.mean(r.nees)), "nees_q": float(np.mean(r.nees_q)),
        }
        for e in result.estimators
        for r in result.runs[e]
    ]


def runs_table(result: Result) -> Table:
    """The raw per-run numbers: every RMSE and the mean NEES of each run (CSV only)."""
    records = _run_records(result, {})
    return Table("runs", "Per-run numbers", list(records[0]), [], records, result.describe())


def sweep_tables(result: SweepResult, reference: str = "ukf") -> list[Table]:
    """For q, dq and ddq: the joint-averaged RMSE at each value of the sweep, one column per
    estimator, with each estimator's difference from ``reference`` (paired over the same seeds);
    then the mean NEES of the whole state at each value; then the raw per-run numbers."""
    sweep, values, results = result.sweep, result.values, result.results
    first = results[0]
    estimators = first.estimators
    paired = reference in estimators
    held = f"{first.model}, {result.base.describe(sweep.field, first.defaults)}"
    seeds = f"{_runs(first.seeds)} at every value"
    tables = []
    for k, (name, unit) in enumerate(QUANTITIES):
        rows, records = [], []
        for value, res in zip(values, results, strict=True):
            per_run = {e: res.joint_mean_rmse(e)[:, k] for e in estimators}
            row = [f"{value:g}"]
            for e in estimators:
                s = spread(per_run[e])
                cell = f"{s.mean:.{_decimals(s.mean)}f}"
                versus = {"vs_reference_percent": math.nan, "vs_reference_ci95_low": math.nan,
                          "vs_reference_ci95_high": math.nan}
                if paired and e != reference:
                    d = spread(100 * (per_run[e] / per_run[reference] - 1))
                    versus = {"vs_reference_percent": d.mean, "vs_reference_ci95_low": d.low,
                              "vs_reference_ci95_high": d.high}
                    cell += f" ({_signed_percent(d)})"
                row.append(cell)
                records.append({"sweep": sweep.name, "value": value, "quantity": name,
                                "unit": unit, "estimator": e, **_spread_record(s), **versus})
            rows.append(row)
        note = (
            f" In parentheses: the difference from {reference}, mean of the per-run ratios over "
            "the same seeds, with * where its 95 % confidence interval excludes zero."
            if paired else ""
        )
        tables.append(Table(
            f"sweep_{sweep.name}_{name}",
            f"Sweep {sweep.name}: RMSE of {name} [{unit}], averaged over the joints",
            [sweep.label, *estimators],
            rows,
            records,
            f"{held}; {seeds}. Mean over runs.{note}",
        ))
    n = len(first.joints)
    band = nees_band(3 * n, len(first.seeds))
    rows, records = [], []
    for value, res in zip(values, results, strict=True):
        means = {e: float(np.mean(res.run_averaged_nees(e))) for e in estimators}
        rows.append([f"{value:g}", *(f"{means[e]:.1f}" for e in estimators)])
        records += [
            {"sweep": sweep.name, "value": value, "estimator": e, "nees_state": means[e],
             "dof": 3 * n, "band_low": band[0], "band_high": band[1]}
            for e in estimators
        ]
    tables.append(Table(
        f"sweep_{sweep.name}_nees",
        f"Sweep {sweep.name}: mean NEES of the state ({3 * n} dof)",
        [sweep.label, *estimators],
        rows,
        records,
        f"{held}; {seeds}. {3 * n} if consistent; the 95 % band of one sample's run average "
        f"is [{band[0]:.1f}, {band[1]:.1f}].",
    ))
    raw = [
        record
        for value, res in zip(values, results, strict=True)
        for record in _run_records(res, {"sweep": sweep.name, "value": value})
    ]
    tables.append(Table(f"sweep_{sweep.name}_runs", f"Sweep {sweep.name}: per-run numbers",
                        list(raw[0]), [], raw, held))
    return tables


def _signed_percent(d: Spread) -> str:
    significant = d.n > 1 and (d.low > 0 or d.high < 0)
    return f"{d.mean:+.1f} %{'*' if significant else ''}"


def report(result: Result, sweeps: Sequence[SweepResult] = ()) -> list[Table]:
    """Every table of an experiment and its sweeps, in reading order."""
    tables = [table_one(result), per_joint_table(result), nees_table(result), runs_table(result)]
    for s in sweeps:
        tables += sweep_tables(s)
    return tables


def to_markdown(tables: Sequence[Table]) -> str:
    """The tables that have rows, as Markdown, one after the other."""
    return "\n\n".join(t.to_markdown() for t in tables if t.rows) + "\n"


def write_outputs(
    directory: str | os.PathLike[str], tables: Sequence[Table], prefix: str = "synthetic"
) -> list[str]:
    """Write ``<prefix>.md`` (every table with rows) and one ``<prefix>_<table>.csv`` per
    table into ``directory`` (created if need be); returns the paths written."""
    os.makedirs(output_folder(directory), exist_ok=True)
    markdown = os.path.join(directory, f"{prefix}.md")
    with open_output(markdown) as f:
        f.write(to_markdown(tables))
    paths = [markdown]
    for table in tables:
        path = os.path.join(directory, f"{prefix}_{table.name}.csv")
        table.write_csv(path)
        paths.append(path)
    return paths
