"""The `evoplan run` command: plan + train + eval + report in one run folder, the README's main job.

Run folder (default ``runs/<recipe stem>``, the training stage's default):

- ``pools/000/``: the planned transfer pool (``evoplan plan``), where training reads it back;
- the training run: ``model.pt``, ``train_log.parquet``, ``steps.parquet``, checkpoints, ``meta/``;
- ``eval/``: ``episodes.parquet``, ``ticks.parquet``, ``summary.json``, ``figures/``;
- ``report.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evoplan_cli.evaluation.report import run_report
from evoplan_cli.evaluation.runner import run_eval
from evoplan_cli.evaluation.summary import summary_text
from evoplan_cli.learning.train import default_run_dir, train
from evoplan_cli.learning.train import summary_text as train_text
from evoplan_cli.planning.pool import run_plan
from evoplan_cli.planning.pool import summary_text as plan_text
from evoplan_cli.recipe import Recipe


def _quiet(line: str) -> None:
    """Print nothing (the sweep's runs)."""


def train_and_evaluate(recipe: Recipe, run_dir: Path, echo: Callable[[str], None] = _quiet) -> dict:
    """Train into ``run_dir`` and evaluate into ``run_dir/eval``; returns the evaluation summary."""
    echo(f"[2/4] train -> {run_dir}")
    echo(train_text(train(recipe, run_dir)))
    echo(f"[3/4] eval -> {run_dir / 'eval'}")
    summary = run_eval(recipe, run_dir)
    echo(summary_text(summary))
    return summary


def run_pipeline(recipe: Recipe, out: Path | None = None, echo: Callable[[str], None] = print) -> Path:
    """Plan, train, evaluate and report ``recipe`` into ``out``; returns the report's path."""
    run_dir = Path(out) if out is not None else default_run_dir(recipe)
    pool = run_dir / "pools" / "000"  # pool 0 where training caches it (evoplan_cli.learning.transfers)
    echo(f"[1/4] plan -> {pool}")
    echo(plan_text(run_plan(recipe, pool)))
    train_and_evaluate(recipe, run_dir, echo)
    report = run_report(run_dir)
    echo(f"[4/4] report -> {report}")
    return report
