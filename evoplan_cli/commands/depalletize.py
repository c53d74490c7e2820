"""`evoplan depalletize`: a shift of picks from a mixed pallet, registry + learned policy against the
worst-case manual speed and the oracle."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.data import publish
from evoplan_cli.depalletize.registry import load_registry
from evoplan_cli.depalletize.shift import report_text, run_depalletize
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.recipe import load_recipe


def default_out(model_dir: Path) -> Path:
    """``MODEL/depalletize``."""
    return Path(model_dir) / "depalletize"


def run(
    recipe_path: str, overrides: list[str], registry_file: Path, model_dir: Path, out: Path | None
) -> tuple[dict, str]:
    recipe, registry = load_recipe(recipe_path, overrides), load_registry(registry_file)
    folder = Path(out) if out is not None else default_out(model_dir)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder, model_dir=model_dir, registry_file=registry_file)
        policy = LearnedPolicy.load(model_dir)
        with publish(folder) as staging:
            report = run_depalletize(cell, registry, policy, model_dir, staging)
    return report, report_text(report, folder)
