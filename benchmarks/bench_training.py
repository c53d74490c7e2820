"""Training throughput: lock-step environments with one batched forward pass, and gradient steps.

Prints JSON. The environments run the quickstart recipe's transfer pool (planned into a temporary
folder) in this process; for n_envs = 1, 8 and 32 side by side: environment steps (decisions) and
episodes per second over the same number of episodes, and the share of that time spent in the
batched forward pass. Then the time of one gradient step (double-DQN loss, backward, clipping, Adam)
on a replay of those episodes. Optional:

    python benchmarks/bench_training.py [--episodes 64] [--updates 50]
    python benchmarks/bench_training.py --train recipes/paper-ur5.yaml [--out DIR] [--against OLD_CHECKOUT]
        # + that run from scratch in a child process: wall and CPU time (workers included), the load
        # average, peak RSS, decisions and gradient steps per second, and its meander; with --against the
        # same with another checkout's code right after it, and whether both wrote the same model.pt
    python benchmarks/bench_training.py --meander RUN_DIR [--recipe recipes/paper-ur5.yaml]

``--meander`` evaluates a trained policy on the evaluation meander (never seen in training) at
masses 0.5..5 kg next to ``original``, ``speed-adjust`` and ``oracle``: executed time, peak shear,
violations and drops per mass; and the best action sequence for the known mass (beam search on the
plan), the bound of any policy over the six reductions.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.learning.agent import EpisodeReplay, QNetwork, td_loss
from evoplan_cli.learning.env import EpisodeSampler, VecEnv
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.learning.preview import feature_names
from evoplan_cli.learning.train import collect
from evoplan_cli.learning.transfers import load_pool, shear_per_kg
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.recipe import PlantSection, load_recipe
from evoplan_cli.simulation.executor import RetimedTiming, execute
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.transfer import Transfer

REPOSITORY = Path(__file__).resolve().parents[1]  # the checkout this script belongs to
MEANDER_MASSES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 4.89, 5.0)


class TimedNetwork(QNetwork):
    """A Q-network that adds up the time of its forward passes."""

    seconds = 0.0

    def forward(self, obs, state=None):
        start = time.perf_counter()
        out = super().forward(obs, state)
        TimedNetwork.seconds += time.perf_counter() - start
        return out


def throughput(episodes: int, updates: int) -> dict:
    recipe = load_recipe("recipes/quickstart.yaml")
    cell, cfg = Cell.from_recipe(recipe), recipe.train
    with tempfile.TemporaryDirectory() as folder:
        pool = load_pool(Path(folder), cell, recipe.seed, 0)
    names = feature_names(cfg.plan_preview, cell.actions)
    torch.set_num_threads(1)
    rows, replay = [], EpisodeReplay(10_000)
    for n_envs in (1, 8, 32):
        envs = VecEnv(n_envs, cell)
        envs.load(pool.transfers)
        network = TimedNetwork(len(names), cfg.hidden_size, cell.actions)
        sampler, rng = EpisodeSampler(cfg, recipe.limits.violation_n, 0), np.random.default_rng(0)
        TimedNetwork.seconds, steps, done = 0.0, 0, 0
        start = time.perf_counter()
        while done < episodes:
            n = min(n_envs, episodes - done)
            results = collect(envs, network, sampler, pool, n, 0.5, rng, cell.actions)
            done += len(results)
            steps += sum(len(r.actions) for r in results)
            for r in results:
                replay.add(r.observations, r.actions, r.rewards)
        seconds = time.perf_counter() - start
        rows.append(
            {
                "n_envs": n_envs,
                "episodes": done,
                "env_steps": steps,
                "seconds": seconds,
                "env_steps_per_s": steps / seconds,
                "episodes_per_s": done / seconds,
                "forward_share": TimedNetwork.seconds / seconds,
            }
        )

    online, target = (QNetwork(len(names), cfg.hidden_size, cell.actions) for _ in range(2))
    optimizer = torch.optim.Adam(online.parameters(), lr=cfg.lr)
    rng, times = np.random.default_rng(1), []
    for _ in range(updates):
        start = time.perf_counter()
        loss = td_loss(online, target, replay.sample(rng, cfg.batch_size), cfg.gamma, cfg.n_step)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(online.parameters(), cfg.grad_clip)
        optimizer.step()
        times.append(time.perf_counter() - start)
    return {
        "recipe": "recipes/quickstart.yaml",
        "transfers": len(pool.transfers),
        "environments": rows,
        "gradient_step_s": float(np.median(times)),
        "gradient_steps_per_s": 1.0 / float(np.median(times)),
        "batch_episodes": cfg.batch_size,
        "hidden_size": cfg.hidden_size,
    }


def full_training(recipe_path: str, out: str, code: Path) -> dict:
    """``evoplan train RECIPE`` from scratch (pool planning included) with the checkout ``code`` (its
    ``evoplan_cli`` on PYTHONPATH, the recipe of that checkout where it has one) in a child process: wall
    time, CPU time (user + system, the child and its workers), the 1-minute load average before and after
    (the machine is shared), peak RSS of the largest process, and the run's rates."""
    out = str(Path(out).resolve())
    shutil.rmtree(out, ignore_errors=True)
    own = code / recipe_path  # the checkout's own recipe where it has one (an older one may lack newer keys)
    command = [
        sys.executable,
        "-m",
        "evoplan_cli.cli",
        "train",
        str((own if own.exists() else Path(recipe_path)).resolve()),
    ]
    environment = os.environ | {"PYTHONPATH": str(code.resolve())}
    before, load_before = resource.getrusage(resource.RUSAGE_CHILDREN), os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(  # in the checkout: ``python -m`` puts the working directory first on sys.path
        [*command, "--out", out, "--quiet", "--json"], env=environment, capture_output=True, cwd=code.resolve()
    )
    wall = time.perf_counter() - start
    after, load_after = resource.getrusage(resource.RUSAGE_CHILDREN), os.getloadavg()[0]
    if done.returncode:
        raise SystemExit(f"{code}: evoplan train failed: {done.stderr.decode()[-2000:]}")
    summary = json.loads(done.stdout)
    env_steps = pq.read_metadata(Path(out) / "steps.parquet").num_rows
    return {
        "code": str(code),
        "recipe": recipe_path,
        "wall_time_s": wall,
        "cpu_time_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "load_1min": [load_before, load_after],
        "peak_rss_mib": after.ru_maxrss / 1024.0,
        "env_steps": env_steps,
        "env_steps_per_s": env_steps / wall,
        "gradient_steps_per_s": summary["updates"] / wall,
        "model_sha256": hashlib.sha256((Path(out) / "model.pt").read_bytes()).hexdigest(),
        "summary": summary,
    }


def compare_training(recipe_path: str, out: str, against: str | None) -> dict:
    """:func:`full_training` with this checkout and, with ``against``, another one (the old code) right
    after it; each run's meander, and whether the two ``model.pt`` are the same bytes."""
    runs = {"new": full_training(recipe_path, out, REPOSITORY)}
    if against is not None:
        runs["old"] = full_training(recipe_path, f"{out}-old", Path(against))
    report: dict = {"runs": runs}
    if against is not None:
        report["same_model"] = runs["new"]["model_sha256"] == runs["old"]["model_sha256"]
        report["cpu_ratio_old_over_new"] = runs["old"]["cpu_time_s"] / runs["new"]["cpu_time_s"]
    report["meander"] = {name: meander(run["summary"]["run_dir"], recipe_path) for name, run in runs.items()}
    return report


def best_action_sequence(
    kinematics: Plant, transfer: Transfer, actions: ActionSpace, load_kg: float, limit_n: float, width: int = 60
) -> tuple[float, str]:
    """The fastest per-waypoint action sequence the plan expects to stay within ``limit_n`` for a
    known ``load_kg`` (kg at the sensor), by beam search: after each segment, the ``width`` fastest
    partial sequences in each of 20 bands of path velocity are kept (a fast arrival that is too fast
    for the next corner must not crowd out a slower one). A bound on what any policy over the six
    reductions can reach on this path, with the mass known; (time s, actions)."""
    retimer = transfer.retimer()
    shear = shear_per_kg(kinematics, retimer.grid)
    beams = [(0.0, 0.0, "")]  # (elapsed s, path velocity at the knot rad/s, actions so far)
    for k in range(retimer.n_segments):
        children = []
        for elapsed, sdot, chosen in beams:
            for a, scale in enumerate(actions.scales):
                segment = retimer.segment(k, sdot, float(scale))
                if load_kg * shear.segment_peak(segment) <= limit_n:
                    children.append((elapsed + segment.duration, segment.sdot_end, chosen + str(a)))
        if not children:
            return float("nan"), ""
        top = max(c[1] for c in children) + 1e-9
        bands: dict[int, list[tuple[float, float, str]]] = {}
        for child in sorted(children):
            band = bands.setdefault(int(20 * child[1] / top), [])
            if len(band) < width:
                band.append(child)
        beams = [child for band in bands.values() for child in band]
    elapsed, _, best = min(beams)
    return elapsed, best


def meander(run_dir: str, recipe_path: str) -> dict:
    """The trained policy next to the baselines on the evaluation meander, per mass."""
    recipe = load_recipe(recipe_path)
    cell = Cell.from_recipe(recipe)
    plant, settings, transfer, worst = cell.plant, cell.settings, cell.meander, cell.worst_case
    strut = cell.strut_plant(PlantSection())  # the rigid strut, whatever the recipe's plant
    policy = LearnedPolicy.load(run_dir)
    rows = []
    for mass in MEANDER_MASSES:
        controller = policy.controller(transfer, plant)
        episodes = {
            "proposed": execute(
                RetimedTiming(transfer.retimer()), strut, Payload(mass), transfer.q_start, settings, controller, seed=1
            )
        }
        for method in ("original", "speed-adjust", "oracle"):
            episodes[method] = run_baseline(method, transfer, plant, strut, Payload(mass), settings, worst, seed=1)
        load = mass + plant.payload_config.strut.mass_kg
        bound_s, bound_actions = best_action_sequence(plant, transfer, policy.actions, load, recipe.limits.violation_n)
        row = {
            "mass_kg": mass,
            "actions": "".join(map(str, controller.actions)),
            "best_sequence": {"time_s": bound_s, "actions": bound_actions},
        }
        for method, episode in episodes.items():
            row[method] = {
                "time_s": episode.executed_time_s,
                "peak_shear_n": float(episode.peak_shear.max()),
                "violations": episode.violations,
                "dropped": episode.dropped,
            }
        row["proposed_over_oracle"] = row["proposed"]["time_s"] / row["oracle"]["time_s"]
        row["proposed_over_speed_adjust"] = row["proposed"]["time_s"] / row["speed-adjust"]["time_s"]
        row["best_sequence_over_oracle"] = bound_s / row["oracle"]["time_s"]
        rows.append(row)
    proposed = [r["proposed"] for r in rows]
    return {
        "run_dir": run_dir,
        "recipe": recipe_path,
        "per_mass": rows,
        "proposed_violations": sum(p["violations"] for p in proposed),
        "proposed_drops": sum(p["dropped"] for p in proposed),
        "max_proposed_over_oracle": max(r["proposed_over_oracle"] for r in rows),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--updates", type=int, default=50)
    parser.add_argument("--train", default=None, help="Also train this recipe: wall and CPU time, load, peak RSS.")
    parser.add_argument("--out", default="runs/bench-training", help="Run folder for --train (replaced).")
    parser.add_argument("--against", default=None, help="With --train: also train with this checkout (old code).")
    parser.add_argument("--meander", default=None, help="Evaluate this run folder on the meander instead.")
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml", help="Recipe of the meander (with --meander).")
    args = parser.parse_args()
    report: dict = {"machine": platform.processor() or platform.machine(), "torch_threads": 1}
    if args.meander:
        report["meander"] = meander(args.meander, args.recipe)
    else:
        report["throughput"] = throughput(args.episodes, args.updates)
        if args.train:
            report["training"] = compare_training(args.train, args.out, args.against)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
