"""`evoplan compare`: two evaluations side by side, and whether the second regressed (CI gating).

Both runs are read from their ``episodes.parquet`` (a run's ``eval/``, an eval or a simulate folder) and grouped per path, method and mass bin (``mass_bin_kg`` wide, from 0 kg). Per group:

- ``time``: mean transport time of the completed runs, s; regression when B / A - 1 > tolerance
  (relative, default 0.02);
- ``violations``: violating runs (any waypoint over the force limit); regression when B - A > tolerance
  (runs, default 0);
- ``drops``: dropped runs; regression when B - A > tolerance (runs, default 0);
- ``claims``: a claim of ``summary.json`` that passes in A and not in B (no tolerance; a simulate
  folder has no summary and so no claims).

A group present in only one run is listed and never a regression (another recipe's masses are not
comparable). The comparison is a value; the command prints it and exits 1 when a metric of
``fail_on`` regressed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np
import pandas as pd

from evoplan_cli.data import read_table
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.summary import SUMMARY_FILE, read_summary

METRICS = ("time", "violations", "drops", "claims")
DEFAULT_TOLERANCE = {"time": 0.02, "violations": 0.0, "drops": 0.0}
COLUMNS = ["path", "method", "mass_kg", "executed_time_s", "violations", "dropped"]


@dataclass(frozen=True)
class Difference:
    """One metric of one (path, method, mass bin) group in runs A and B; ``regressed`` against its tolerance."""

    path: str
    method: str
    mass_lo_kg: float
    mass_hi_kg: float
    metric: str
    a: float | None
    b: float | None
    change: float | None  # relative for time, runs for violations and drops
    regressed: bool

    @property
    def name(self) -> str:
        return f"{self.path}/{self.method}/{self.mass_lo_kg:g}kg/{self.metric}"


def group_metrics(episodes: pd.DataFrame, bin_kg: float) -> pd.DataFrame:
    """Per (path, method, mass bin): runs, mean time of the completed runs (s), violating runs, drops."""
    frame = episodes[COLUMNS].copy()
    frame["mass_lo_kg"] = np.floor(frame["mass_kg"] / bin_kg + 1e-9) * bin_kg
    frame["violating"] = frame["violations"] > 0
    frame["completed_time_s"] = frame["executed_time_s"].where(~frame["dropped"])
    grouped = frame.groupby(["path", "method", "mass_lo_kg"])
    return pd.DataFrame(
        {
            "runs": grouped.size(),
            "time": grouped["completed_time_s"].mean(),
            "violations": grouped["violating"].sum(),
            "drops": grouped["dropped"].sum(),
        }
    )


def episodes_folder(run_dir: Path) -> Path:
    """``run_dir/eval`` or ``run_dir``, the first that holds an ``episodes.parquet`` (a run, eval or simulate)."""
    for folder in (Path(run_dir) / "eval", Path(run_dir)):
        if (folder / "episodes.parquet").is_file():
            return folder
    raise InputError(
        f"{run_dir}: no episodes.parquet in it or in {Path(run_dir) / 'eval'} (an eval or simulate output)"
    )


def _read_run(run_dir: Path) -> tuple[pd.DataFrame, dict | None]:
    folder = episodes_folder(run_dir)
    episodes = read_table(folder / "episodes.parquet").to_pandas()
    missing = [c for c in COLUMNS if c not in episodes.columns]
    if missing:
        raise InputError(f"{folder / 'episodes.parquet'}: no column '{missing[0]}', not an evaluation's episodes")
    summary = read_summary(folder) if (folder / SUMMARY_FILE).is_file() else None
    return episodes, summary


def _claims(summary: dict | None) -> dict[str, bool | None]:
    return {c["id"]: c["passed"] for c in summary["claims"]} if summary is not None else {}


def check_tolerances(tolerance: dict[str, float], fail_on: tuple[str, ...]) -> None:
    for metric, value in tolerance.items():
        if metric not in DEFAULT_TOLERANCE:
            raise InputError(f"--tolerance: unknown metric '{metric}' (known: {', '.join(DEFAULT_TOLERANCE)})")
        if not math.isfinite(value) or value < 0:
            raise InputError(f"--tolerance: {metric} must be a finite number >= 0, got {value}")
    for metric in fail_on:
        if metric not in METRICS:
            raise InputError(f"--fail-on: unknown metric '{metric}' (known: {', '.join(METRICS)})")


def compare_runs(
    run_a: Path,
    run_b: Path,
    tolerance: dict[str, float] | None = None,
    fail_on: tuple[str, ...] = METRICS,
    bin_kg: float = 0.5,
) -> list[Difference]:
    """Every metric of every group of run A against run B; ``regressed`` only for metrics in ``fail_on``."""
    limits = DEFAULT_TOLERANCE | (tolerance or {})
    check_tolerances(limits, fail_on)
    (episodes_a, summary_a), (episodes_b, summary_b) = _read_run(run_a), _read_run(run_b)
    a, b = group_metrics(episodes_a, bin_kg), group_metrics(episodes_b, bin_kg)
    found = []
    for key in a.index.union(b.index):
        for metric in ("time", "violations", "drops"):
            va = float(a.at[key, metric]) if key in a.index else None
            vb = float(b.at[key, metric]) if key in b.index else None
            va, vb = (None if v is not None and math.isnan(v) else v for v in (va, vb))
            change = None
            if va is not None and vb is not None:
                change = (vb / va - 1.0) if metric == "time" else vb - va
            regressed = metric in fail_on and change is not None and change > limits[metric] + 1e-12
            lo = float(key[2])
            found.append(Difference(str(key[0]), str(key[1]), lo, lo + bin_kg, metric, va, vb, change, regressed))
    claims_a, claims_b = _claims(summary_a), _claims(summary_b)
    for claim in sorted(claims_a.keys() | claims_b.keys()):
        pa, pb = claims_a.get(claim), claims_b.get(claim)
        regressed = "claims" in fail_on and pa is True and pb is not True
        found.append(Difference("claims", claim, 0.0, 0.0, "claims", _truth(pa), _truth(pb), None, regressed))
    return found


def _truth(passed: bool | None) -> float | None:
    return None if passed is None else float(passed)


def _shown(d: Difference, value: float | None) -> str:
    if value is None:
        return "–"
    if d.metric == "claims":
        return "pass" if value else "FAIL"
    return f"{value:.3f}" if d.metric == "time" else f"{value:.0f}"


def _change(d: Difference) -> str:
    if d.change is None:
        return ""
    return f"{100 * d.change:+.1f} %" if d.metric == "time" else f"{d.change:+.0f}"


def comparison_rows(found: list[Difference]) -> list[list[str]]:
    """Table rows (path, method, bin, metric, A, B, change, status), the regressions first."""
    ordered = sorted(found, key=lambda d: not d.regressed)
    return [
        [
            d.path,
            d.method,
            "" if d.metric == "claims" else f"{d.mass_lo_kg:g}-{d.mass_hi_kg:g}",
            d.metric,
            _shown(d, d.a),
            _shown(d, d.b),
            _change(d),
            "REGRESSED" if d.regressed else "ok",
        ]
        for d in ordered
    ]


HEADER = ["path", "method", "mass kg", "metric", "A", "B", "change", "status"]


def comparison_text(found: list[Difference], run_a: Path, run_b: Path) -> str:
    rows = [HEADER, *comparison_rows(found)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    regressions = sum(d.regressed for d in found)
    return "\n".join([f"A: {run_a}", f"B: {run_b}", *lines, f"{regressions} regression(s) in {len(found)} comparisons"])


def comparison_markdown(found: list[Difference], run_a: Path, run_b: Path) -> str:
    rows = comparison_rows(found)
    table = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    table += ["| " + " | ".join(row) + " |" for row in rows]
    regressions = sum(d.regressed for d in found)
    return "\n".join(
        [f"# evoplan compare\n\nA: `{run_a}`  \nB: `{run_b}`\n", *table, f"\n{regressions} regression(s)\n"]
    )


def comparison_junit(found: list[Difference]) -> str:
    """JUnit XML: one test case per comparison, a ``<failure>`` for each regression."""
    cases = []
    for d in found:
        body = ""
        if d.regressed:
            message = f"{d.metric}: A {_shown(d, d.a)}, B {_shown(d, d.b)} ({_change(d) or 'claim no longer passes'})"
            body = f"<failure message={quoteattr(message)}>{escape(message)}</failure>"
        cases.append(f"  <testcase classname={quoteattr('evoplan.compare')} name={quoteattr(d.name)}>{body}</testcase>")
    failures = sum(d.regressed for d in found)
    return "\n".join(
        [
            '<?xml version="1.0" encoding="utf-8"?>',
            f'<testsuite name="evoplan compare" tests="{len(found)}" failures="{failures}">',
            *cases,
            "</testsuite>",
            "",
        ]
    )


def comparison_json(found: list[Difference], run_a: Path, run_b: Path) -> dict:
    return {
        "a": str(run_a),
        "b": str(run_b),
        "regressions": sum(d.regressed for d in found),
        "differences": [asdict(d) for d in found],
    }
