"""`evoplan eval`: evaluate a trained policy on the meander (paper IV), or the weights study (paper V)."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.evaluation.pipeline import evaluate
from evoplan_cli.recipe import load_recipe


def default_out(model_dir: Path) -> Path:
    """``MODEL/eval``."""
    return Path(model_dir) / "eval"


def run(recipe_path: str, overrides: list[str], model_dir: Path, out: Path | None) -> tuple[dict, str]:
    recipe = load_recipe(recipe_path, overrides)
    folder = Path(out) if out is not None else default_out(model_dir)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder, evaluation_path=True, model_dir=model_dir)
        result, text = evaluate(cell, model_dir, folder)
    return result, f"{text}\nwrote {result['out']}"
