"""`evoplan fmu build`, `fmu info` and `fmu check`: FMU plant models (FMI 2.0 Co-Simulation)."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import recipe_plant
from evoplan_cli.fmu.build import build_fmu
from evoplan_cli.fmu.check import check_fmu, check_text
from evoplan_cli.fmu.info import fmu_info, fmu_info_text
from evoplan_cli.plant import load_plant
from evoplan_cli.plant.checks import check_mass
from evoplan_cli.recipe import PlantSection, load_recipe

CHECK_ROBOT = "ur5"  # the arm of `fmu check` without a recipe


def build(source: Path, out: Path | None) -> tuple[dict, str]:
    """Compile the FMU source folder into ``out`` (default ``SOURCE.fmu``, see :func:`build_fmu`)."""
    target = build_fmu(source, out)
    return {"fmu": str(target)}, f"built {target}"


def info(path: Path) -> tuple[dict, str]:
    report = fmu_info(path)
    return report, fmu_info_text(report)


def check(path: Path, recipe_path: str | None, mass: float) -> tuple[dict, str]:
    """fmpy's validation plus a short simulation on the recipe's robot with its ``plant`` mapping."""
    if recipe_path is not None:
        recipe = load_recipe(recipe_path)
        plant, section = recipe_plant(recipe), recipe.plant
    else:
        plant, section = load_plant(CHECK_ROBOT), PlantSection()
    check_mass("--mass", mass, plant.payload_config)
    report = check_fmu(path, plant, section, mass)
    return report, check_text(report)
