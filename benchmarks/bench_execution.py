"""Execution beside MuJoCo's mj_step and a bare pinocchio.rnea loop, retimer and oracle speed, and the meander table of the baselines (README results).

Prints JSON. Rates are measured side by side in one run, interleaved and best of ``--repeats``, since
absolute rates on a shared machine are noisy: the executor's whole work on the meander (timing sample,
strut wrench, sensor model, violation and drop checks, the settle period included) at 2 kg, with the
rigid plant's path evaluation (``step_on_path``) and with the exact per-tick Pinocchio plant; as many
bare ``pinocchio.rnea`` calls on the executed ticks; as many ``mujoco.mj_step`` calls on the same UR5
built by MuJoCo from the same URDF (visual and collision geometry dropped: no contacts, 1 ms step).
Ratios above 1 mean the executor is faster than the yardstick. ``first_episode_ms`` is the first
episode on a path, which includes fitting that path's series.
    python benchmarks/bench_execution.py [--recipe recipes/paper-ur5.yaml] [--repeats 15]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as evoplan_cli sets it, before numpy loads (mujoco imports it)

import argparse
import json
import re
import statistics
import time

import mujoco
import numpy as np
import pinocchio as pin
from timer import best_time

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.executor import FixedTiming, RetimedTiming, execute
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant

METHODS = ("original", "speed-adjust", "oracle", "identify-oracle")


def _interleaved(functions: dict, repeats: int) -> dict[str, float]:
    """Best wall time (s) of each function, the functions run in turn ``repeats`` times."""
    best = dict.fromkeys(functions, float("inf"))
    for _ in range(repeats):
        for name, fn in functions.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def mujoco_model(urdf_text: str) -> mujoco.MjModel:
    """The arm as MuJoCo compiles its URDF, without visual or collision geometry, at a 1 ms step."""
    model = mujoco.MjModel.from_xml_string(re.sub(r"<(visual|collision)>.*?</\1>", "", urdf_text, flags=re.S))
    model.opt.timestep = 1e-3
    return model


def execution_figures(cell: Cell, repeats: int) -> dict:
    """Executor, exact executor, rnea and mj_step on the meander's ticks, side by side."""
    plant, settings, transfer = cell.plant, cell.settings, cell.meander
    fast, exact = cell.strut_plant(), PinocchioStrutPlant(plant, settings.dt, exact=True)
    timing, payload = FixedTiming(transfer.original()), Payload(2.0)
    retimed = RetimedTiming(transfer.retimer())
    scales = (1.0, 0.7, 0.5)

    def controller(k: int, observation: np.ndarray) -> float:
        return scales[k % len(scales)]

    start = time.perf_counter()
    episode = execute(timing, fast, payload, transfer.q_start, settings)
    first_s = time.perf_counter() - start
    n_ticks = len(episode.t)
    q, v, a = episode.q, episode.qd, episode.qdd
    mj_model = mujoco_model(plant.config.urdf_path().read_text())
    mj_data = mujoco.MjData(mj_model)
    mj_data.qpos[:] = transfer.q_start
    n_retimed = len(execute(retimed, fast, payload, transfer.q_start, settings, controller).t)

    def mj_steps() -> None:
        for _ in range(n_ticks):
            mujoco.mj_step(mj_model, mj_data)

    best = _interleaved(
        {
            "execution": lambda: execute(timing, fast, payload, transfer.q_start, settings),
            "execution_exact": lambda: execute(timing, exact, payload, transfer.q_start, settings),
            "execution_retimed": lambda: execute(retimed, fast, payload, transfer.q_start, settings, controller),
            "rnea": lambda: [pin.rnea(plant.model, plant.data, q[i], v[i], a[i]) for i in range(n_ticks)],
            "mj_step": mj_steps,
        },
        repeats,
    )
    per_tick = {
        name: seconds / (n_retimed if name == "execution_retimed" else n_ticks) for name, seconds in best.items()
    }
    return {
        "ticks_per_episode": n_ticks,
        "ticks_per_s": {name: round(1.0 / seconds) for name, seconds in per_tick.items()},
        "ratio_execution_to_rnea": round(per_tick["rnea"] / per_tick["execution"], 3),
        "ratio_execution_to_mj_step": round(per_tick["mj_step"] / per_tick["execution"], 3),
        "ratio_retimed_execution_to_rnea": round(per_tick["rnea"] / per_tick["execution_retimed"], 3),
        "ratio_exact_execution_to_rnea": round(per_tick["rnea"] / per_tick["execution_exact"], 3),
        "speedup_over_exact": round(per_tick["execution_exact"] / per_tick["execution"], 2),
        "first_episode_ms": round(1e3 * first_s, 2),
        "mujoco": mujoco.__version__,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    cell = Cell.from_recipe(load_recipe(args.recipe))
    plant, settings, transfer = cell.plant, cell.settings, cell.meander
    strut = cell.strut_plant()
    execution = execution_figures(cell, args.repeats)

    retimer = transfer.retimer()
    sdots = [0.0]
    for k in range(retimer.n_segments - 1):
        sdots.append(retimer.segment(k, sdots[-1], 0.7).sdot_end)
    calls = 200
    retime_s = best_time(
        lambda: [retimer.segment(k % retimer.n_segments, sdots[k % retimer.n_segments], 0.7) for k in range(calls)]
    )

    table, solve_times = [], []
    for mass in (0.0, 1.0, 2.0, 3.0, 4.0, 4.89, 5.0):
        row: dict = {"mass_kg": mass}
        for method in METHODS:
            ep = run_baseline(method, transfer, plant, strut, Payload(mass), settings, cell.worst_case)
            row[method] = {
                "time_s": round(ep.executed_time_s, 3),
                "peak_shear_n": round(float(ep.peak_shear.max()), 2),
                "violations": ep.violations,
                "dropped": ep.dropped,
            }
            if "oracle_solve_time_s" in ep.extra:
                solve_times.append(ep.extra["oracle_solve_time_s"])
        table.append(row)

    print(
        json.dumps(
            {
                "path": transfer.name,
                "execution": execution,
                "retimer_segment_calls_per_s": round(calls / retime_s),
                "oracle_solve_time_median_s": round(statistics.median(solve_times), 4),
                "oracle_grid_points": transfer.grid_per_segment * retimer.n_segments + 1,
                "meander": table,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
