"""Evaluate a shear-budget model on the meander, rigid or FMU (run_eval with original, shear-budget,
speed-adjust and the plant's limit: rigid oracle, FMU oracle-compliant): per 0.5 kg bin the time ratio to the
limit and to speed-adjust, violating runs, drops, with 95 % Wilson upper bounds; prints one JSON line.
usage: python benchmarks/eval_budget_bins.py RECIPE MODEL OUT rigid|fmu [KEY=VALUE overrides ...]"""

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from evoplan_cli.cell import Cell
from evoplan_cli.evaluation.runner import run_eval
from evoplan_cli.recipe import load_recipe


def wilson_upper(k: int, n: int, z: float = 1.96) -> float:
    if n == 0:
        return float("nan")
    p = k / n
    centre = p + z * z / (2 * n)
    margin = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return float((centre + margin) / (1 + z * z / n))


def main() -> None:
    recipe_path, model, out, plant = sys.argv[1:5]
    overrides = list(sys.argv[5:])
    if plant == "fmu":
        overrides += ["eval.plant.kind=fmu", "eval.plant.fmu=fmus/suction_gripper.fmu"]
    cell = Cell.from_recipe(load_recipe(recipe_path, overrides))
    limit = "oracle" if plant == "rigid" else "oracle-compliant"
    methods = ("original", "shear-budget", "speed-adjust", limit)
    run_eval(cell, Path(model), Path(out), methods)
    ep = pd.read_parquet(Path(out) / "episodes.parquet")
    trials = ep[~ep.case]
    time = trials.pivot(index="trial", columns="method", values="executed_time_s")
    mass = trials.pivot(index="trial", columns="method", values="mass_kg").max(axis=1)
    viol = trials.pivot(index="trial", columns="method", values="violations")
    drop = trials.pivot(index="trial", columns="method", values="dropped").astype(bool)
    bins = np.floor(mass / 0.5) * 0.5
    rows = []
    for lo in sorted(bins.unique()):
        sel = bins == lo
        ok = sel & ~drop["shear-budget"]
        row = {"bin_kg": [lo, lo + 0.5], "n": int(sel.sum())}
        row["ratio_to_limit"] = round(float((time["shear-budget"][ok] / time[limit][ok]).mean()), 3)
        row["ratio_to_speed_adjust"] = round(float((time["shear-budget"][ok] / time["speed-adjust"][ok]).mean()), 3)
        row["violating_runs"] = int((viol["shear-budget"][sel] > 0).sum())
        row["drops"] = int(drop["shear-budget"][sel].sum())
        rows.append(row)
    n = len(trials.trial.unique())
    vr, dr = int((viol["shear-budget"] > 0).sum()), int(drop["shear-budget"].sum())
    case = ep[ep.case].set_index("method")
    summary = {
        "plant": plant,
        "limit": limit,
        "trials": n,
        "bins": rows,
        "violating_runs": vr,
        "violating_runs_upper95": round(wilson_upper(vr, n), 3),
        "violating_waypoints": int(viol["shear-budget"].sum()),
        "drops": dr,
        "drops_upper95": round(wilson_upper(dr, n), 3),
        "limit_violating_runs": int((viol[limit] > 0).sum()),
        "limit_drops": int(drop[limit].sum()),
        "case": {
            m: [
                round(float(case.loc[m, "executed_time_s"]), 3),
                int(case.loc[m, "violations"]),
                bool(case.loc[m, "dropped"]),
            ]
            for m in case.index
        },
    }
    summary["case_shorter_than_speed_adjust_pct"] = round(
        100 * (1 - summary["case"]["shear-budget"][0] / summary["case"]["speed-adjust"][0]), 1
    )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
