"""Execution, retimer and oracle speed, and the meander table of the baselines (README results).

Prints JSON. Rates are measured side by side in one run (a bare `pinocchio.rnea` loop as the yardstick),
since absolute rates on a shared machine are noisy.
    python benchmarks/bench_execution.py [--recipe recipes/paper-ur5.yaml]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import pinocchio as pin

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.executor import FixedTiming, execute

METHODS = ("original", "speed-adjust", "oracle", "identify-oracle")


def _best_time(fn, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--recipe", default="recipes/paper-ur5.yaml")
    args = parser.parse_args()
    cell = Cell.from_recipe(load_recipe(args.recipe))
    plant, settings, transfer = cell.plant, cell.settings, cell.meander
    strut = cell.strut_plant()
    original = transfer.original()
    timing = FixedTiming(original)

    episode = execute(timing, strut, Payload(2.0), transfer.q_start, settings)
    n_ticks = len(episode.t)
    exec_s = _best_time(lambda: execute(timing, strut, Payload(2.0), transfer.q_start, settings))
    q, v, a = episode.q, episode.qd, episode.qdd
    rnea_s = _best_time(lambda: [pin.rnea(plant.model, plant.data, q[i], v[i], a[i]) for i in range(n_ticks)])

    retimer = transfer.retimer()
    sdots = [0.0]
    for k in range(retimer.n_segments - 1):
        sdots.append(retimer.segment(k, sdots[-1], 0.7).sdot_end)
    calls = 200
    retime_s = _best_time(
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
                "ticks_per_episode": n_ticks,
                "execution_ticks_per_s": round(n_ticks / exec_s),
                "bare_rnea_per_s": round(n_ticks / rnea_s),
                "ratio_execution_to_rnea": round(rnea_s / exec_s, 3),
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
