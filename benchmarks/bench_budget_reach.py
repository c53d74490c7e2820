"""Constant-budget reach of shear-budget on the meander (no learned policy), beside the plant's limit
(rigid: oracle; FMU: oracle-compliant) and speed-adjust.

usage: python benchmarks/bench_budget_reach.py --masses 2.5,4.89 --fractions 1,0.9,0.8 --plants rigid,fmu
           [--shapers none,zv,range] [--stiffness 0.3,1,3] [--damping 0.5,2] [--then 0.8]
           [--recipe recipes/robust-ur5.yaml]
(needs fmus/suction_gripper.fmu: evoplan fmu build fmus/suction_gripper). ``--stiffness`` / ``--damping``
scale the FMU's cup stiffnesses / dampings (the shapers stay tuned at the nominal cup: the controller is not
told); the limit is measured at the nominal FMU only. ``--then F``: each fraction on the first segment only,
F on every later one (what the first segment alone does; e.g. the stiffness test's probe). Prints one JSON object: per (plant, stiffness, mass) per method
[executed time s, peak shear N, violating waypoints, dropped], and the time over the limit.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from evoplan_cli.baselines.methods import baseline_timing
from evoplan_cli.cell import Cell
from evoplan_cli.learning.budget import Shaping, ShearBudgetPlan
from evoplan_cli.learning.env import DAMPINGS, STIFFNESSES
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import PlantSection, load_recipe
from evoplan_cli.simulation.executor import Episode, execute
from evoplan_cli.timing.actions import ActionSpace


def numbers(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def result(ep: Episode) -> list:
    return [round(ep.executed_time_s, 3), round(float(ep.peak_shear.max()), 2), ep.violations, ep.dropped]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="recipes/robust-ur5.yaml")
    parser.add_argument("--masses", type=numbers, default=[2.5, 3.5, 4.5, 4.89])
    parser.add_argument("--fractions", type=numbers, default=[1.0, 0.9, 0.8])
    parser.add_argument("--plants", default="rigid,fmu")
    parser.add_argument("--shapers", default="none,zv,range")
    parser.add_argument("--stiffness", type=numbers, default=[1.0])
    parser.add_argument("--damping", type=numbers, default=[1.0])
    parser.add_argument("--then", type=float, default=None)
    args = parser.parse_args()
    cell = Cell.from_recipe(load_recipe(args.recipe))
    tr, st = cell.meander, cell.settings
    original = tr.original()
    planned = np.diff(original.t_grid[original.knot_index])
    cup = cell.cup_model(cell.recipe.plant)
    rows = []
    for name in args.plants.split(","):
        section = PlantSection() if name == "rigid" else cell.recipe.plant
        cups = [(k, d) for k in args.stiffness for d in args.damping] if name == "fmu" else [(1.0, 1.0)]
        for factor, damping in cups:
            plant = cell.strut_plant(section)
            if name == "fmu":
                values = {n: factor * plant.nominal(n) for n in STIFFNESSES}
                plant.set_episode_parameters(values | {n: damping * plant.nominal(n) for n in DAMPINGS})
            for mass in args.masses:
                payload = Payload(mass)
                row: dict = {"plant": name, "stiffness_factor": factor, "damping_factor": damping, "mass_kg": mass}
                limit = "oracle" if name == "rigid" else "oracle-compliant"
                methods = ["speed-adjust", *([limit] if (factor, damping) == (1.0, 1.0) else [])]
                for method in methods:
                    timing, _ = baseline_timing(
                        method, tr, cell.plant, plant, payload, st, cell.worst_case, 1, cup if name == "fmu" else None
                    )
                    row[method] = result(execute(timing, plant, payload, tr.q_start, st, seed=1))
                for shaper in args.shapers.split(","):
                    shaping = Shaping(shaper, cup, (0.3, 3.0))
                    for f in args.fractions:
                        plan = ShearBudgetPlan(
                            tr, cell.plant, st.violation_n, ActionSpace(np.array([f])), planned, shaping, dt=st.dt
                        )
                        then = f if args.then is None else args.then
                        ep = execute(
                            plan, plant, payload, tr.q_start, st, lambda k, o, f=f, g=then: g if k else f, seed=1
                        )
                        row[f"budget_{shaper}_{f:g}"] = result(ep)
                if limit in row:
                    row["over_limit"] = {
                        k: round(v[0] / row[limit][0], 3) for k, v in row.items() if isinstance(v, list)
                    }
                rows.append(row)
    print(json.dumps({"recipe": args.recipe, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
