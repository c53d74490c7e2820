"""Planning-stage benchmark: prints JSON.

Over N random obstacle heights of a recipe (default paper-ur5, 100 queries): success rate, median
and p95 RRT solve time, median and largest count of the planner's state checks (``planning.max_checks``),
median time-parameterization time, median and p95 whole query (wall and CPU seconds, with the machine's
load average, since other processes share it); side by side on the first ``--reference`` queries, the
exact reference planner (``TransferPlanner(certify=False)``: OMPL's own motion check, every sample of the
dense re-check) and whether it plans the same paths; collision checks per second (exact meshes and the
planner's convex hulls); and the evaluation meander's peak horizontal payload acceleration and duration.

    python benchmarks/bench_planning.py [--recipe paper-ur5] [--queries 100] [--reference 10]
        [--set planning.tool_orientation=free]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from evoplan_cli.cell import Cell
from evoplan_cli.planning.meander import peak_horizontal_acceleration
from evoplan_cli.planning.pool import TransferPlanner, obstacle_heights, waypoint_hash
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.parameterize import time_parameterize


def checks_per_second(scene, lower: np.ndarray, upper: np.ndarray, n: int = 20000) -> float:
    configurations = np.random.default_rng(0).uniform(lower, upper, (n, len(lower)))
    start = time.perf_counter()
    for q in configurations:
        scene.is_valid(q)
    return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="paper-ur5")
    parser.add_argument("--queries", type=int, default=100)
    parser.add_argument("--reference", type=int, default=10, help="Queries planned again by the exact reference.")
    parser.add_argument("--set", action="append", default=[], help="Recipe override KEY=VALUE (repeatable).")
    args = parser.parse_args()
    recipe = load_recipe(args.recipe, [*args.set, f"planning.queries={args.queries}"])
    cell = Cell.from_recipe(recipe)
    planner, plant, timing = cell.planner, cell.plant, recipe.timing

    solve, checks, total, cpu, parameterize, lengths, durations, reasons = [], [], [], [], [], [], [], []
    hashes = []
    load_before = os.getloadavg()[0]
    for plan_id, height in enumerate(obstacle_heights(recipe)):
        start, start_cpu = time.perf_counter(), time.process_time()
        transfer = planner.plan(plan_id, float(height))
        total.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
        hashes.append(waypoint_hash(transfer.plan.path.waypoints) if transfer.ok else transfer.plan.reason)
        if not transfer.ok:
            reasons.append(transfer.plan.reason)
            continue
        solve.append(transfer.plan.solve_time_s)
        checks.append(transfer.plan.state_checks)
        lengths.append(transfer.plan.path.length)
        durations.append(transfer.trajectory.duration)
        start = time.perf_counter()
        time_parameterize(
            transfer.plan.path,
            plant.velocity_limit,
            plant.acceleration_limit,
            timing.velocity_scaling,
            timing.acceleration_scaling,
            timing.grid_per_segment,
        )
        parameterize.append(time.perf_counter() - start)

    load_after = os.getloadavg()[0]
    unbounded = recipe.model_copy(update={"planning": recipe.planning.model_copy(update={"max_checks": 10**9})})
    exact = TransferPlanner(unbounded, plant, certify=False)  # it counts every state of every motion
    exact_cpu, fast_cpu, same = [], [], 0
    for plan_id, height in list(enumerate(obstacle_heights(recipe)))[: args.reference]:
        start_cpu = time.process_time()
        transfer = exact.plan(plan_id, float(height))
        exact_cpu.append(time.process_time() - start_cpu)
        fast_cpu.append(cpu[plan_id])
        same += hashes[plan_id] == (
            waypoint_hash(transfer.plan.path.waypoints) if transfer.ok else transfer.plan.reason
        )

    height = float(np.mean(recipe.scene.obstacle_height_m))
    meander = cell.meander.original()
    report = {
        "recipe": str(recipe.source),
        "planner": recipe.planning.planner,
        "tool_orientation": recipe.planning.tool_orientation,
        "queries": args.queries,
        "success_rate": len(solve) / args.queries,
        "failure_reasons": sorted(set(reasons)),
        "rrt_solve_time_s": {"median": float(np.median(solve)), "p95": float(np.percentile(solve, 95))},
        "rrt_state_checks": {"median": float(np.median(checks)), "max": int(np.max(checks))},
        "query_time_s": {"median": float(np.median(total)), "p95": float(np.percentile(total, 95))},
        "query_cpu_s": {"median": float(np.median(cpu)), "p95": float(np.percentile(cpu, 95))},
        "load_average_1min": {"before": load_before, "after": load_after, "cores": os.cpu_count()},
        "exact_reference": {
            "queries": len(exact_cpu),
            "same_paths": same,
            "query_cpu_s_median": float(np.median(exact_cpu)),
            "fast_query_cpu_s_median": float(np.median(fast_cpu)),
            "speedup_cpu_total": float(np.sum(exact_cpu) / np.sum(fast_cpu)),
        },
        "time_parameterization_s": {"median": float(np.median(parameterize))},
        "path_length_rad": {"median": float(np.median(lengths))},
        "trajectory_duration_s": {"median": float(np.median(durations))},
        "collision_checks_per_s": {
            "exact_meshes": checks_per_second(planner.workcell.scene(height), planner.lower, planner.upper),
            "planning_hulls": checks_per_second(planner.workcell.planning_scene(height), planner.lower, planner.upper),
        },
        "meander": {
            "duration_s": meander.duration,
            "peak_horizontal_payload_accel_mps2": peak_horizontal_acceleration(plant, meander),
            "measured_at": "payload centre of mass, per horizontal sensor axis, 1 kHz samples",
        },
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
