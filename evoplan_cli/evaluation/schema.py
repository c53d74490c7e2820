"""The pieces of the evaluation's JSON contracts shared by ``summary.json`` and ``transfer_study.json``.

Pydantic models (unknown keys are errors); a value the runs give no evidence for is ``null``, never
NaN. Times in s, forces in N (strut shear, sensor frame), masses in kg. A reader checks the file's
``schema_version`` first (:func:`read_contract`), so a file of another version is one clear line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
from pydantic import BaseModel, ConfigDict, ValidationError

from evoplan_cli.errors import InputError
from evoplan_cli.inputs import read_text

Number = float | None


class Schema(BaseModel):
    model_config = ConfigDict(extra="forbid")


def number(x: float | None) -> Number:
    """``x`` as a JSON number, or None where it is missing or not finite."""
    return None if x is None or not math.isfinite(x) else float(x)


class MethodStats(Schema):
    """One method over a set of runs: ``episodes``, ``completed`` (not dropped), ``mean_time_s`` and
    ``max_time_s`` (transport time of the completed runs), ``max_abs_fx_n``/``max_abs_fy_n`` (over all
    ticks, up to a drop), ``violations`` (violating waypoints, summed), ``violating_episodes``, ``drops``."""

    episodes: int
    completed: int
    mean_time_s: Number
    max_time_s: Number
    max_abs_fx_n: float
    max_abs_fy_n: float
    violations: int
    violating_episodes: int
    drops: int


Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile: two-sided 95 % intervals


def wilson_interval(count: int, runs: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of the proportion ``count`` / ``runs`` (``runs`` > 0): the
    rates p whose normal test |count/runs - p| <= z sqrt(p (1 - p) / runs) does not reject."""
    if runs <= 0 or not 0 <= count <= runs:
        raise ValueError(f"wilson_interval: need 0 <= count <= runs and runs > 0, got {count} of {runs}")
    p, z2 = count / runs, z * z
    centre = (p + z2 / (2 * runs)) / (1 + z2 / runs)
    half = z * math.sqrt(p * (1 - p) / runs + z2 / (4 * runs * runs)) / (1 + z2 / runs)
    return max(0.0, centre - half), min(1.0, centre + half)


class Rate(Schema):
    """``count`` of ``runs`` runs, its ``rate`` and 95 % Wilson interval [``lo``, ``hi``] (null for no runs)."""

    count: int
    runs: int
    rate: Number
    lo: Number
    hi: Number


def rate(flags: pd.Series) -> Rate:
    """The :class:`Rate` of the true values among ``flags`` (one bool per run)."""
    count, runs = int(flags.astype(bool).sum()), len(flags)
    if runs == 0:
        return Rate(count=0, runs=0, rate=None, lo=None, hi=None)
    lo, hi = wilson_interval(count, runs)
    return Rate(count=count, runs=runs, rate=count / runs, lo=lo, hi=hi)


def method_stats(episodes: pd.DataFrame) -> MethodStats:
    """:class:`MethodStats` from rows of an ``episodes.parquet``."""
    done = episodes[~episodes.dropped]
    return MethodStats(
        episodes=len(episodes),
        completed=len(done),
        mean_time_s=number(done.executed_time_s.mean()),
        max_time_s=number(done.executed_time_s.max()),
        max_abs_fx_n=float(episodes.peak_fx_n.max()),
        max_abs_fy_n=float(episodes.peak_fy_n.max()),
        violations=int(episodes.violations.sum()),
        violating_episodes=int((episodes.violations > 0).sum()),
        drops=int(episodes.dropped.sum()),
    )


def read_contract(path: Path, schema: type[Schema], version: int) -> dict:
    """Read and validate the JSON file ``path`` of ``schema`` at schema ``version``; any problem,
    another version included, is one :class:`InputError` line naming the file."""
    what = f"evoplan {path.stem.replace('_', ' ')}"
    try:
        data = json.loads(read_text(path))
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not an {what} ({type(e).__name__})") from None
    found = data.get("schema_version") if isinstance(data, dict) else None
    if found != version:
        raise InputError(
            f"{path}: {what} of schema version {found}, this code reads version {version}: re-run `evoplan eval`"
        )
    try:
        return schema.model_validate(data).model_dump(mode="json")
    except ValidationError as e:
        raise InputError(f"{path}: not an {what} ({type(e).__name__})") from None
