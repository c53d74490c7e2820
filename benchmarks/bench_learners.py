"""The learners side by side at the same training wall-clock budget: lstm-dqn, sb3-recurrent-ppo, sb3-dqn, sb3-qrdqn.

Prints JSON (and writes it to ``benchmarks/results/learners-<recipe stem>.json``). Each learner trains
on the recipe with ``train.time_budget_s = --budget`` (and ``--set`` overrides for all), on the same
cached RRT pool (planned once before any budget starts, copied into each run folder); then one evaluation on the meander runs
the baselines, the first learner as ``proposed`` and the others by name, on the same trials. Per
learner: training wall time, episodes, environment steps (decisions), gradient steps; on the meander:
mean time ratio to ``oracle`` per mass bin (completed runs), violating waypoints, drops.

    python benchmarks/bench_learners.py [--recipe recipes/paper-ur5.yaml] [--budget 240] [--out DIR]
        [--set planning.queries=30 --set eval.trials=20 ...]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from evoplan_cli.cell import Cell
from evoplan_cli.data import read_meta
from evoplan_cli.evaluation.runner import run_eval
from evoplan_cli.evaluation.summary import bin_index, mass_bins
from evoplan_cli.learning.env import training_seed
from evoplan_cli.learning.train import train
from evoplan_cli.learning.transfers import load_pool
from evoplan_cli.recipe import load_recipe

LEARNERS = ("lstm-dqn", "sb3-recurrent-ppo", "sb3-dqn", "sb3-qrdqn")


def meander_figures(episodes: pd.DataFrame, method: str, edges: np.ndarray) -> dict:
    """Per mass bin the mean time ratio of ``method`` to ``oracle`` (completed runs of both); violations, drops."""
    trials = episodes[~episodes.case]
    time = trials.pivot(index="trial", columns="method", values="executed_time_s")
    dropped = trials.pivot(index="trial", columns="method", values="dropped").astype(bool)
    mass = trials.pivot(index="trial", columns="method", values="mass_kg")[method]
    ok = ~dropped[method] & ~dropped["oracle"]
    ratio = (time[method] / time["oracle"])[ok]
    bins = bin_index(mass[ok], edges)
    own = trials[trials.method == method]
    return {
        "mean_time_s": float(own.executed_time_s[~own.dropped].mean()),
        "mean_ratio_to_oracle": float(ratio.mean()),
        "ratio_to_oracle_by_bin": [
            None if not (bins == b).any() else round(float(ratio[bins == b].mean()), 4) for b in range(len(edges) - 1)
        ],
        "violating_waypoints": int(own.violations.sum()),
        "violating_trials": int((own.violations > 0).sum()),
        "drops": int(own.dropped.sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml")
    parser.add_argument("--budget", type=float, default=240.0, help="training wall time per learner, s")
    parser.add_argument("--out", default="runs/bench-learners")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--learners", default=",".join(LEARNERS))
    args = parser.parse_args()
    out, learners = Path(args.out), args.learners.split(",")
    report: dict = {
        "benchmark": "learners",
        "recipe": args.recipe,
        "budget_s": args.budget,
        "overrides": args.overrides,
    }
    runs, cell = {}, Cell.from_recipe(load_recipe(args.recipe, args.overrides))
    load_pool(out / "planned", cell, training_seed(cell.recipe), 0)  # planned once, outside every budget
    for learner in learners:
        overrides = [*args.overrides, f"train.algorithm={learner}", f"train.time_budget_s={args.budget}"]
        run = out / learner
        if not (run / "pools").exists():
            shutil.copytree(out / "planned" / "pools", run / "pools")
        cell = Cell.from_recipe(load_recipe(args.recipe, overrides))
        summary = train(cell, run, progress=False)
        meta = read_meta(run)
        steps = len(pd.read_parquet(run / "steps.parquet", columns=["index"]))
        runs[learner] = run
        report[learner] = {
            "train_wall_time_s": summary["wall_time_s"],
            "episodes": summary["episodes"],
            "env_steps": steps,
            "gradient_steps": meta["updates"],
            "train_window_time_ratio": summary["mean_time_ratio"],
            "train_window_violation_rate": summary["violation_rate"],
        }
    cell = Cell.from_recipe(load_recipe(args.recipe, args.overrides))
    names = {learners[0]: "proposed"} | {learner: learner for learner in learners[1:]}
    run_eval(cell, runs[learners[0]], out / "eval", models={names[n]: runs[n] for n in learners[1:]})
    episodes = pd.read_parquet(out / "eval" / "episodes.parquet")
    edges = mass_bins(cell.recipe)
    report["mass_bins_kg"] = edges.tolist()
    report["eval_trials"] = cell.recipe.eval.trials
    for learner in learners:
        report[learner]["meander"] = meander_figures(episodes, names[learner], edges)
    for method in ("original", "speed-adjust", "oracle"):
        report[method] = {"meander": meander_figures(episodes, method, edges)}
    report["cores"], report["load_average"] = os.cpu_count(), os.getloadavg()
    path = Path(__file__).parent / "results" / f"learners-{Path(args.recipe).stem}.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
