"""Training followed by the recipe's evaluation, into one run folder (`evoplan run`, `evoplan sweep`).

Run folder layout:

- the training run: ``model.pt``, ``train_log.parquet``, ``steps.parquet``, ``checkpoints/``,
  ``meta/``, and the cached transfer pools ``pools/`` (:mod:`~evoplan_cli.learning.transfers`);
- ``eval/``: ``episodes.parquet``, ``ticks.parquet``, ``summary.json`` (or ``transfer_study.json``
  for a recipe with ``eval.weights``, paper Section V), ``meta/``, ``figures/`` once reported.

Each is a result of its own with its ``meta/manifest.json`` (:mod:`evoplan_cli.data.folder`): the
training run's files, each pool, ``eval/`` and ``eval/figures/``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.data import publish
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
    (Section IV); returns its JSON content (with ``out``) and its terminal text. The folder's files are
    published together (:func:`~evoplan_cli.data.publish`)."""
    study = cell.recipe.eval.weights is not None
    if study and models:
        raise InputError(f"--model {next(iter(models))}=...: the weights study (eval.weights) evaluates one model")
    with publish(folder) as staging:
        if study:
            result = run_transfer_study(cell, model_dir, staging)
        else:
            result = run_eval(cell, model_dir, staging, models=models)
    result = {**result, "out": str(folder)}
    return result, study_text(result) if study else summary_text(result)


def train_and_evaluate(cell: Cell, run_dir: Path, echo: Callable[[str], None] = _quiet) -> dict:
    """Train into ``run_dir`` and evaluate into ``run_dir/eval``; returns the evaluation's JSON content."""
    echo(f"[2/4] train -> {run_dir}")
    echo(train_text(train(cell, run_dir)))
    echo(f"[3/4] eval -> {run_dir / 'eval'}")
    result, text = evaluate(cell, run_dir, run_dir / "eval")
    echo(text)
    return result
