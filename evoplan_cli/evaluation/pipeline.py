"""Training followed by the recipe's evaluation, into one run folder (`evoplan run`, `evoplan sweep`).

Run folder layout:

- the training run: ``model.pt``, ``train_log.parquet``, ``steps.parquet``, ``checkpoints/``,
  ``meta/``, and the cached transfer pools ``pools/`` (:mod:`~evoplan_cli.learning.transfers`);
- ``eval/``: ``episodes.parquet``, ``ticks.parquet``, ``summary.json`` (or ``transfer_study.json``
  for a recipe with ``eval.weights``, paper Section V), ``figures/`` once reported.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.runner import run_eval
from evoplan_cli.evaluation.summary import summary_text
from evoplan_cli.evaluation.transfer_study import run_transfer_study, study_text
from evoplan_cli.learning.train import summary_text as train_text
from evoplan_cli.learning.train import train


def _quiet(line: str) -> None:
    """Print nothing (the sweep's runs)."""


def evaluate(cell: Cell, model_dir: Path, folder: Path, models: dict[str, Path] | None = None) -> tuple[dict, str]:
    """The recipe's evaluation of ``model_dir`` (and of ``models`` beside it, name -> run folder) into
    ``folder``: the weights study (Section V) if it has ``eval.weights``, else the random trials
    (Section IV); returns its JSON content and its terminal text."""
    if cell.recipe.eval.weights is not None:
        if models:
            raise InputError(f"--model {next(iter(models))}=...: the weights study (eval.weights) evaluates one model")
        study = run_transfer_study(cell, model_dir, folder)
        return study, study_text(study)
    summary = run_eval(cell, model_dir, folder, models=models)
    return summary, summary_text(summary)


def train_and_evaluate(cell: Cell, run_dir: Path, echo: Callable[[str], None] = _quiet) -> dict:
    """Train into ``run_dir`` and evaluate into ``run_dir/eval``; returns the evaluation's JSON content."""
    echo(f"[2/4] train -> {run_dir}")
    echo(train_text(train(cell, run_dir)))
    echo(f"[3/4] eval -> {run_dir / 'eval'}")
    result, text = evaluate(cell, run_dir, run_dir / "eval")
    echo(text)
    return result
