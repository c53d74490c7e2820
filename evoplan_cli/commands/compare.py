"""`evoplan compare RUN_A RUN_B`: per-method, per-bin differences of two evaluations; regressions gate CI."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.data import atomic_write
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.compare import (
    METRICS,
    compare_runs,
    comparison_json,
    comparison_junit,
    comparison_markdown,
    comparison_text,
)


def parse_tolerances(items: list[str]) -> dict[str, float]:
    """``["time=0.05", "drops=1"]`` -> ``{"time": 0.05, "drops": 1.0}``."""
    found = {}
    for item in items:
        metric, sep, value = item.partition("=")
        try:
            found[metric.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise InputError(f"--tolerance: expected METRIC=NUMBER, got '{item}'")
    return found


def run(
    run_a: Path,
    run_b: Path,
    tolerances: list[str],
    fail_on: list[str],
    markdown: Path | None,
    junit: Path | None,
) -> tuple[dict, str]:
    """Compare, write the Markdown / JUnit summaries asked for, and return (JSON payload, text)."""
    found = compare_runs(run_a, run_b, parse_tolerances(tolerances), tuple(fail_on) or METRICS)
    if markdown is not None:
        atomic_write(markdown, lambda f: f.write(comparison_markdown(found, run_a, run_b).encode()))
    if junit is not None:
        atomic_write(junit, lambda f: f.write(comparison_junit(found).encode()))
    return comparison_json(found, run_a, run_b), comparison_text(found, run_a, run_b)
