"""`evoplan plan`: plan the recipe's pool of pallet -> conveyor transfers into a dataset folder."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.planning.pool import summarize, summary_text, write_plans
from evoplan_cli.recipe import Recipe, load_recipe


def default_out(recipe: Recipe) -> Path:
    """``datasets/plan-<recipe stem>`` (relative to the working directory)."""
    return Path("datasets") / f"plan-{recipe.source.stem}"


def plan_pool(cell: Cell, folder: Path) -> dict:
    """Plan the cell's pool and write it into ``folder``; the summary (with ``out``)."""
    transfers = cell.planner.pool()
    write_plans(folder, cell.recipe, transfers)
    return {**summarize(transfers), "out": str(folder)}


def run(recipe_path: str, overrides: list[str], out: Path | None) -> tuple[dict, str]:
    recipe = load_recipe(recipe_path, overrides)
    folder = Path(out) if out is not None else default_out(recipe)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder)
        summary = plan_pool(cell, folder)
    return summary, summary_text(summary)
