"""`evoplan recipe keys` and `evoplan recipe check`: the recipe schema, and a recipe checked without running it."""

from __future__ import annotations

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import preflight
from evoplan_cli.recipe import load_recipe
from evoplan_cli.recipe_keys import keys_json, keys_text, recipe_keys


def keys(section: str | None) -> tuple[list[dict], str]:
    """Every recipe key (or ``section``'s) with its type, default, unit and doc."""
    found = recipe_keys(section)
    return keys_json(found), keys_text(found)


def check(recipe_path: str, overrides: list[str]) -> tuple[dict, str]:
    """Load ``recipe_path`` and check everything a run reads (:func:`preflight`), without planning or training."""
    recipe = load_recipe(recipe_path, overrides)
    preflight(Cell.from_recipe(recipe), evaluation_path=recipe.evaluation_path is not None, builds_fmus=True)
    meander = "" if recipe.evaluation_path is not None else " (no evaluation_path: plan and train only)"
    return {"recipe": str(recipe.source), "ok": True}, f"{recipe.source}: ok{meander}"
