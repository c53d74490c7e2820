"""`evoplan run`: plan + train + eval + report in one run folder, the README's main job.

Run folder (default ``runs/<recipe stem>``, the training command's default): ``pools/000/`` (the
planned transfer pool, where training reads it back), the training run, ``eval/`` and ``report.md``
(:mod:`evoplan_cli.evaluation.pipeline`).

An FMU plant (``plant`` or ``eval.plant``) whose ``.fmu`` is missing, or older than its source folder's
``modelDescription.xml`` or ``sources/`` (the folder is the ``.fmu`` path without its suffix, as for
``evoplan fmu build``), is built first.

The command holds the run folder's lock throughout; each part (the pool, the training run, ``eval/``,
the figures) is published whole with its manifest (:mod:`evoplan_cli.data.folder`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.plan import plan_pool
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.commands.train import default_run_dir
from evoplan_cli.evaluation.pipeline import train_and_evaluate
from evoplan_cli.evaluation.report import run_report
from evoplan_cli.fmu.build import build_fmu
from evoplan_cli.paths import find_data
from evoplan_cli.planning.pool import summary_text as plan_text
from evoplan_cli.recipe import PlantSection, Recipe, load_recipe


def stale(fmu: Path, source: Path) -> bool:
    """Whether ``fmu`` is missing or older than what it is built from (``modelDescription.xml``, ``sources/``)."""
    if not fmu.is_file():
        return True
    inputs = [source / "modelDescription.xml", *(f for f in (source / "sources").rglob("*") if f.is_file())]
    return max(f.stat().st_mtime for f in inputs) > fmu.stat().st_mtime


def build_plant_fmus(recipe: Recipe, echo: Callable[[str], None]) -> None:
    """Build the FMU of each FMU plant of the recipe whose source folder is newer (or the FMU missing)."""
    sections: list[PlantSection] = [s for s in (recipe.plant, recipe.eval.plant) if s is not None and s.kind == "fmu"]
    for fmu in dict.fromkeys(s.fmu for s in sections):
        source = find_data(fmu.with_suffix(""))  # the packaged source where the working directory has none
        if (source / "modelDescription.xml").is_file() and stale(fmu, source):
            echo(f"[0/4] fmu build {source} -> {fmu}")
            build_fmu(source, fmu)


def run(recipe_path: str, overrides: list[str], out: Path | None, echo: Callable[[str], None]) -> Path:
    """Plan, train, evaluate and report into the run folder, echoing each stage's lines; the report's path."""
    recipe = load_recipe(recipe_path, overrides)
    run_dir = Path(out) if out is not None else default_run_dir(recipe)
    with claim_output(run_dir):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=run_dir, evaluation_path=True, builds_fmus=True)
        build_plant_fmus(recipe, echo)
        cell.check_evaluation_plant()  # a bad evaluation plant fails here, before training
        pool = run_dir / "pools" / "000"  # pool 0 where training caches it (evoplan_cli.learning.transfers)
        echo(f"[1/4] plan -> {pool}")
        echo(plan_text(plan_pool(cell, pool)))
        train_and_evaluate(cell, run_dir, echo)
        report = run_report(run_dir)
    echo(f"[4/4] report -> {report}")
    return report
