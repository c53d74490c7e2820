"""The `evoplan run` command: plan + train + eval + report in one run folder, the README's main job.

Run folder (default ``runs/<recipe stem>``, the training stage's default):

- ``pools/000/``: the planned transfer pool (``evoplan plan``), where training reads it back;
- the training run: ``model.pt``, ``train_log.parquet``, ``steps.parquet``, checkpoints, ``meta/``;
- ``eval/``: ``episodes.parquet``, ``ticks.parquet``, ``summary.json`` (or ``transfer_study.json``
  for a recipe with ``eval.weights``, paper Section V), ``figures/``;
- ``report.md``.

An FMU plant (``plant`` or ``eval.plant``) whose ``.fmu`` is missing, or older than its source folder's
``modelDescription.xml`` or ``sources/`` (the folder is the ``.fmu`` path without its suffix, as for
``evoplan fmu build``), is built first.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evoplan_cli.evaluation.report import run_report
from evoplan_cli.evaluation.runner import check_eval_plant, run_eval
from evoplan_cli.evaluation.summary import summary_text
from evoplan_cli.evaluation.transfer_study import run_transfer_study, study_text
from evoplan_cli.fmu.build import build_fmu, stale
from evoplan_cli.learning.train import default_run_dir, train
from evoplan_cli.learning.train import summary_text as train_text
from evoplan_cli.planning.pool import run_plan
from evoplan_cli.planning.pool import summary_text as plan_text
from evoplan_cli.recipe import PlantSection, Recipe


def _quiet(line: str) -> None:
    """Print nothing (the sweep's runs)."""


def evaluate(recipe: Recipe, model_dir: Path, out: Path | None = None) -> tuple[dict, str]:
    """The recipe's evaluation of ``model_dir``: the weights study (Section V) if it has ``eval.weights``,
    else the random trials (Section IV); returns its JSON content and its terminal text."""
    if recipe.eval.weights is not None:
        study = run_transfer_study(recipe, model_dir, out)
        return study, study_text(study)
    summary = run_eval(recipe, model_dir, out)
    return summary, summary_text(summary)


def train_and_evaluate(recipe: Recipe, run_dir: Path, echo: Callable[[str], None] = _quiet) -> dict:
    """Train into ``run_dir`` and evaluate into ``run_dir/eval``; returns the evaluation's JSON content."""
    echo(f"[2/4] train -> {run_dir}")
    echo(train_text(train(recipe, run_dir)))
    echo(f"[3/4] eval -> {run_dir / 'eval'}")
    result, text = evaluate(recipe, run_dir)
    echo(text)
    return result


def build_plant_fmus(recipe: Recipe, echo: Callable[[str], None] = _quiet) -> None:
    """Build the FMU of each FMU plant of the recipe whose source folder is newer (or the FMU missing)."""
    sections: list[PlantSection] = [s for s in (recipe.plant, recipe.eval.plant) if s is not None and s.kind == "fmu"]
    for fmu in dict.fromkeys(s.fmu for s in sections):
        source = fmu.with_suffix("")
        if (source / "modelDescription.xml").is_file() and stale(fmu, source):
            echo(f"[0/4] fmu build {source} -> {fmu}")
            build_fmu(source, fmu)


def run_pipeline(recipe: Recipe, out: Path | None = None, echo: Callable[[str], None] = print) -> Path:
    """Plan, train, evaluate and report ``recipe`` into ``out``; returns the report's path."""
    run_dir = Path(out) if out is not None else default_run_dir(recipe)
    build_plant_fmus(recipe, echo)
    check_eval_plant(recipe)  # a bad evaluation plant fails here, before training
    pool = run_dir / "pools" / "000"  # pool 0 where training caches it (evoplan_cli.learning.transfers)
    echo(f"[1/4] plan -> {pool}")
    echo(plan_text(run_plan(recipe, pool)))
    train_and_evaluate(recipe, run_dir, echo)
    report = run_report(run_dir)
    echo(f"[4/4] report -> {report}")
    return report
