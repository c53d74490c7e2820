"""Constant-budget reach of shear-budget on the meander (no learned policy), beside oracle and speed-adjust;
usage: python benchmarks/bench_budget_reach.py MASSES FRACTIONS PLANTS, e.g. 3,4,4.89 1,0.55,0.45 rigid,fmu
(needs fmus/suction_gripper.fmu: evoplan fmu build fmus/suction_gripper). Prints one JSON line per (plant, mass):
per method [executed time s, peak shear N, violating waypoints, dropped]."""

import json
import sys

import numpy as np

from evoplan_cli.baselines.methods import baseline_timing
from evoplan_cli.cell import Cell
from evoplan_cli.learning.budget import ShearBudgetPlan
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import PlantSection, load_recipe
from evoplan_cli.simulation.executor import execute
from evoplan_cli.timing.actions import ActionSpace

cell = Cell.from_recipe(load_recipe("recipes/robust-ur5.yaml"))
tr, st = cell.meander, cell.settings
o = tr.original()
planned = np.diff(o.t_grid[o.knot_index])
plants = {"rigid": cell.strut_plant(PlantSection()), "fmu": cell.strut_plant(cell.recipe.plant)}
out = []
MASSES = [float(x) for x in sys.argv[1].split(",")]
FRACTIONS = [float(x) for x in sys.argv[2].split(",")]
plants = {k: v for k, v in plants.items() if k in sys.argv[3].split(",")}
for name, plant in plants.items():
    for m in MASSES:
        row = {"plant": name, "mass": m}
        for method in ("oracle", "speed-adjust"):
            timing, _ = baseline_timing(method, tr, cell.plant, plant, Payload(m), st, cell.worst_case, 1)
            ep = execute(timing, plant, Payload(m), tr.q_start, st, seed=1)
            row[method] = (
                round(ep.executed_time_s, 3),
                round(float(ep.peak_shear.max()), 1),
                ep.violations,
                ep.dropped,
            )
        for f in FRACTIONS:
            plan = ShearBudgetPlan(tr, cell.plant, st.violation_n, ActionSpace(np.array([f])), planned)
            ep = execute(plan, plant, Payload(m), tr.q_start, st, controller=lambda k, obs, f=f: f, seed=1)
            row[f"budget_{f}"] = (
                round(ep.executed_time_s, 3),
                round(float(ep.peak_shear.max()), 1),
                ep.violations,
                ep.dropped,
            )
        print(json.dumps(row), flush=True)
