"""The cost of the Gymnasium adapter: environment steps per second of evoplan/StrutTransfer-v0 beside
the trainer's own environment, on the same episodes.

Prints JSON (and writes it to ``benchmarks/results/gym.json``). On the quickstart recipe's pool
(planned into a temporary folder), the same ``--episodes`` episodes (sampler seed 0) and the same
random actions, in alternating rounds (``--rounds``, the median kept):

- ``core``: :class:`~evoplan_cli.learning.env.TransferEnv` stepped directly (what ``evoplan train``
  steps, without the network);
- ``gym``: ``gymnasium.make("evoplan/StrutTransfer-v0")`` (with Gymnasium's default wrappers);
  ``wrapper_cost`` = 1 - gym / core steps per second (target <= 10 %);
- ``trainer``: the trainer's :func:`~evoplan_cli.learning.train.collect` on one environment,
  epsilon 0.5 (decisions per second, the LSTM forward pass included);
- ``vector_sync`` / ``vector_async``: ``gymnasium.make_vec`` with 2 environments (async: 2 worker
  processes) for the same number of steps.

Rates are per second of this process's CPU time (:data:`clock`), the async one per wall-clock second.

    python benchmarks/bench_gym.py [--episodes 40] [--rounds 3] [--recipe recipes/quickstart.yaml]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch

from evoplan_cli.cell import Cell
from evoplan_cli.learning.agent import QNetwork
from evoplan_cli.learning.env import EpisodeSampler, VecEnv, training_seed
from evoplan_cli.learning.gym_env import ENV_ID, shared_runtime
from evoplan_cli.learning.preview import feature_names
from evoplan_cli.learning.train import collect
from evoplan_cli.learning.transfers import load_pool

RESULTS = Path(__file__).parent / "results" / "gym.json"
#: This process's CPU time, s: on a shared machine the rates of the in-process runs do not depend on the
#: other processes' load (the async vector env, whose work is in its workers, is timed on the wall clock).
clock = time.process_time


def core_rate(cell: Cell, pool, episodes: int) -> tuple[float, int]:
    """Steps/s and steps of the trainer's TransferEnv on the episodes of sampler seed 0."""
    from evoplan_cli.learning.env import TransferEnv

    env = TransferEnv(cell, shared_runtime(cell, pool), cell.strut_plant())
    sampler, rng, steps = EpisodeSampler(cell.recipe.train, cell.settings.violation_n, 0), np.random.default_rng(1), 0
    start = clock()
    for _ in range(episodes):
        env.reset(sampler.sample(pool))
        result = None
        while result is None:
            _, result = env.step(int(rng.integers(len(cell.actions))))
            steps += 1
    return steps / (clock() - start), steps


def gym_rate(env: gymnasium.Env, episodes: int) -> tuple[float, int]:
    """Steps/s and steps of the Gymnasium env on the same episodes (reset seed 0) and actions."""
    rng, steps = np.random.default_rng(1), 0
    start = clock()
    env.reset(seed=0)
    for i in range(episodes):
        terminated = False
        while not terminated:
            _, _, terminated, _, _ = env.step(int(rng.integers(env.action_space.n)))
            steps += 1
        if i + 1 < episodes:
            env.reset()
    return steps / (clock() - start), steps


def trainer_rate(cell: Cell, pool, episodes: int) -> tuple[float, int]:
    """Decisions/s of the trainer's collect() on one in-process environment (network included)."""
    cfg = cell.recipe.train
    envs = VecEnv(1, cell)
    envs.load(pool.transfers)
    network = QNetwork(len(feature_names(cfg.plan_preview, cell.actions)), cfg.hidden_size, cell.actions)
    sampler, rng, steps = EpisodeSampler(cfg, cell.settings.violation_n, 0), np.random.default_rng(0), 0
    start = clock()
    for _ in range(episodes):
        steps += sum(len(r.actions) for r in collect(envs, network, sampler, pool, 1, 0.5, rng, cell.actions))
    return steps / (clock() - start), steps


def vector_rate(recipe: str, pool_dir: Path, mode: str, steps: int) -> float:
    """Environment steps/s of make_vec with 2 environments (random actions) over ``steps`` steps in all."""
    envs = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode=mode, recipe=recipe, pool_dir=pool_dir)
    try:
        envs.reset(seed=0)
        envs.action_space.seed(1)
        timer = clock if mode == "sync" else time.perf_counter
        start = timer()
        for _ in range(steps // 2):
            envs.step(envs.action_space.sample())
        return 2 * (steps // 2) / (timer() - start)
    finally:
        envs.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="recipes/quickstart.yaml")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        env = gymnasium.make(ENV_ID, recipe=args.recipe, pool_dir=folder)
        cell = env.unwrapped.cell
        pool = load_pool(Path(folder), cell, training_seed(cell.recipe), 0)
        rounds = {"core": [], "gym": [], "trainer": []}
        for _ in range(args.rounds):
            rate, steps = core_rate(cell, pool, args.episodes)
            rounds["core"].append(rate)
            rate, gym_steps = gym_rate(env, args.episodes)
            rounds["gym"].append(rate)
            assert gym_steps == steps, "the two environments ran different episodes"
            rounds["trainer"].append(trainer_rate(cell, pool, args.episodes)[0])
        median = {key: float(np.median(values)) for key, values in rounds.items()}
        vector = {mode: vector_rate(args.recipe, Path(folder), mode, steps) for mode in ("sync", "async")}
    report = {
        "benchmark": "gym",
        "recipe": args.recipe,
        "episodes": args.episodes,
        "steps_per_round": steps,
        "rounds": args.rounds,
        "core_steps_per_s": median["core"],
        "gym_steps_per_s": median["gym"],
        "wrapper_cost": 1.0 - median["gym"] / median["core"],
        "trainer_decisions_per_s": median["trainer"],
        "vector_sync_2_steps_per_s": vector["sync"],
        "vector_async_2_workers_steps_per_s": vector["async"],
        "per_round": rounds,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "load_average": os.getloadavg(),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
