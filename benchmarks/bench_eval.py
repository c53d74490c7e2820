"""Evaluation cost: seconds per meander episode of each method (one process) and the wall time of a
whole `evoplan eval` (meander and held-out transfers) with one worker and with one per core. Prints JSON.

    python benchmarks/bench_eval.py [--model RUN_DIR] [--recipe recipes/paper-ur5.yaml] [--trials 5]

Without ``--model`` it first trains a stand-in policy for a few episodes (the cost of an episode does
not depend on what the policy has learnt).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from evoplan_cli.cell import Cell
from evoplan_cli.evaluation.runner import METHODS, EpisodeRunner, Run, check_model, eval_trials, run_eval
from evoplan_cli.learning.train import train
from evoplan_cli.recipe import LEARNED_METHODS, load_recipe

STAND_IN = ["train.episodes=64", "train.learning_starts=16", "train.n_envs=8", "planning.queries=4"]


def per_episode(recipe_path: str, model: Path, trials: int) -> dict[str, float]:
    recipe = load_recipe(recipe_path)
    runner = EpisodeRunner(Cell.from_recipe(recipe), model)
    chosen = [Run(trial) for trial in eval_trials(recipe)[:trials]]
    learned = check_model(recipe, model).method  # the learned method the model is, not the other one
    seconds = {}
    for method in (m for m in METHODS if m not in LEARNED_METHODS or m == learned):
        runner.episode(method, chosen[0], 0)  # warm caches (retimer scales, worst-case tuning)
        start = time.perf_counter()
        for run in chosen:
            runner.episode(method, run, 0)
        seconds[method] = (time.perf_counter() - start) / len(chosen)
    return seconds


def whole_eval(recipe_path: str, model: Path, workers: int) -> dict[str, float]:
    recipe = load_recipe(recipe_path, [f"eval.workers={workers}"])
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        run_eval(Cell.from_recipe(recipe), model, Path(out))
        wall = time.perf_counter() - start
        episodes = pq.read_metadata(Path(out) / "episodes.parquet").num_rows  # meander and held-out
    return {
        "workers": workers or os.cpu_count(),
        "episodes": episodes,
        "wall_time_s": wall,
        "episodes_per_s": episodes / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="run folder of `evoplan train` (default: a stand-in)")
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml")
    parser.add_argument("--trials", type=int, default=5, help="trials per method for the per-episode timing")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        model = args.model
        if model is None:
            model = Path(scratch)
            train(Cell.from_recipe(load_recipe(args.recipe, STAND_IN)), model, progress=False)
        print(
            json.dumps(
                {
                    "recipe": args.recipe,
                    "cpu_count": os.cpu_count(),
                    "model": str(args.model or "stand-in (64 episodes)"),
                    "seconds_per_episode": per_episode(args.recipe, model, args.trials),
                    "eval": [whole_eval(args.recipe, model, 1), whole_eval(args.recipe, model, 0)],
                },
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
