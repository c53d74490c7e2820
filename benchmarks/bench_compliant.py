"""The compliant limit (`oracle-compliant`) and the smooth baseline (`jerk-limited`) beside `original`,
`speed-adjust` and `oracle` on the meander, on the FMU plant (fmus/suction_gripper, the recipe's
parameters or its defaults) and on the rigid Pinocchio strut.

Prints JSON: per recipe, plant, mass and method the executed duration (s), peak |F_x|, |F_y| (N),
violating segments, drop, and the method's solve time (s, CPU of this process); per recipe and plant
the ratio of each method's duration to that plant's limit (rigid: `oracle`, FMU: `oracle-compliant`).
    python benchmarks/bench_compliant.py [--recipe recipes/paper-rv7fl.yaml --masses 1.25 2.25 ...]
Default: the RV-7FL study's masses on recipes/paper-rv7fl.yaml and five masses on recipes/paper-ur5.yaml.
Build the FMU first: evoplan fmu build fmus/suction_gripper.
"""

from __future__ import annotations

import argparse
import json
import time

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import PlantSection, load_recipe

METHODS = ("original", "speed-adjust", "oracle", "oracle-compliant", "jerk-limited")
FMU = PlantSection(kind="fmu", fmu="fmus/suction_gripper.fmu")
DEFAULT_CASES = (("recipes/paper-rv7fl.yaml", None), ("recipes/paper-ur5.yaml", (1.0, 2.5, 3.5, 4.5, 4.89)))


def measure(recipe_path: str, masses: tuple[float, ...] | None) -> dict:
    """Every method at every mass on both plants of one recipe's meander."""
    recipe = load_recipe(recipe_path)
    cell = Cell.from_recipe(recipe)
    masses = masses or tuple(recipe.eval.weights.masses_kg)
    fmu_section = recipe.eval.plant if recipe.eval.plant is not None and recipe.eval.plant.kind == "fmu" else FMU
    out: dict = {"recipe": recipe_path, "jerk_limit_rad_s3": recipe.timing.jerk_limit_rad_s3, "plants": {}}
    for plant_name, section in (("fmu", fmu_section), ("rigid", PlantSection())):
        strut, cup = cell.strut_plant(section), cell.cup_model(section)
        runs = []
        for mass in masses:
            for method in METHODS:
                start = time.process_time()
                episode = run_baseline(
                    method, cell.meander, cell.plant, strut, Payload(mass), cell.settings, cell.worst_case, 0, cup
                )
                runs.append(
                    {
                        "mass_kg": mass,
                        "method": method,
                        "duration_s": round(episode.executed_time_s, 3),
                        "peak_shear_n": round(float(episode.peak_shear.max()), 2),
                        "violations": episode.violations,
                        "dropped": episode.dropped,
                        "method_cpu_s": round(time.process_time() - start, 2),
                    }
                )
        limit = "oracle-compliant" if plant_name == "fmu" else "oracle"
        ratios = {}
        for method in METHODS:
            pairs = [
                (r["duration_s"], s["duration_s"])
                for r in runs
                if r["method"] == method
                for s in runs
                if s["method"] == limit and s["mass_kg"] == r["mass_kg"] and not r["dropped"]
            ]
            ratios[method] = [round(a / b, 3) for a, b in pairs]
        out["plants"][plant_name] = {"limit": limit, "runs": runs, "duration_over_limit": ratios}
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recipe")
    parser.add_argument("--masses", type=float, nargs="*")
    args = parser.parse_args()
    cases = ((args.recipe, tuple(args.masses) if args.masses else None),) if args.recipe else DEFAULT_CASES
    print(json.dumps({"cases": [measure(recipe, masses) for recipe, masses in cases]}, indent=1))


if __name__ == "__main__":
    main()
