"""Oracle solve time: the TOPP-RA solver beside IPOPT (and the toppra package where installed), same problem.

Prints JSON. The force-limited time-optimal problem of the paper-ur5 meander (181 grid points) at seven
masses, solved by both solvers in turn, ``--repeats`` times each: median solve time (the solver call,
from the path data to x), the TOPP-RA passes alone (without the polish: what toppra computes), median
wall time of the whole ``oracle_trajectory`` (shear coefficients included), the process CPU time of a
solve (less sensitive to a loaded machine), their ratios, and the largest relative difference of the
optimal times. The agreement is also measured on ``--queries`` RRT transfers of paper-ur5 and
paper-rv7fl at the same masses. Where the ``toppra`` package imports (a peer, not a dependency:
``pip install toppra`` in a private venv), it solves the meander with the same grid, rows and
discretization (constraints at both interval ends).
    python benchmarks/bench_oracle.py [--repeats 20] [--queries 4]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from datetime import datetime, timezone

import numpy as np

from evoplan_cli.baselines.oracle import PLANNING_MARGIN, oracle_trajectory, solve_oracle
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.parameterize import path_grid
from evoplan_cli.timing.reachability import profile_duration, reachability_profile, velocity_bound
from evoplan_cli.timing.shear import ShearConstraint, force_limited_rows
from evoplan_cli.timing.transfer import Transfer

MASSES_KG = (0.0, 1.0, 2.0, 3.0, 4.0, 4.89, 5.0)
RECIPES = ("recipes/paper-ur5.yaml", "recipes/paper-rv7fl.yaml")


def _relative(a: float, b: float) -> float:
    return (a - b) / b


def _toppra_solver(cell: Cell, transfer: Transfer, force_limit_n: float):
    """A function solving the meander at a mass with toppra (seidel LP solver), or None if it is not installed."""
    try:
        import toppra
        import toppra.constraint as constraint
    except ImportError:
        return None
    grid = path_grid(transfer.path, transfer.grid_per_segment)
    interpolation = constraint.DiscretizationType.Interpolation

    class Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, s, order=0):
            return transfer.path.evaluate(np.atleast_1d(s))[order]

        @property
        def dof(self):
            return transfer.path.nq

        @property
        def path_interval(self):
            return np.array([transfer.path.knots[0], transfer.path.knots[-1]])

    class Shear(constraint.LinearConstraint):
        def __init__(self, shear: ShearConstraint) -> None:
            super().__init__()
            self.shear, self.identical = shear, True

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            s, eye, bound = self.shear, np.eye(2), np.full(4, force_limit_n)
            return constraint.canlinear_colloc_to_interpolate(
                s.a, s.b, s.c, np.vstack([eye, -eye]), bound, None, None, gridpoints, identical=True
            )

    path = Path()
    limits = [
        constraint.JointVelocityConstraint(transfer.velocity_limit),
        constraint.JointAccelerationConstraint(transfer.acceleration_limit, interpolation),
    ]

    def solve(mass: float) -> tuple[float, float]:
        shear = ShearConstraint.on_grid(cell.plant, grid, cell.plant.payload_body(Payload(mass)))
        start = time.perf_counter()
        instance = toppra.algorithm.TOPPRA([*limits, Shear(shear)], path, gridpoints=grid.s, solver_wrapper="seidel")
        _, sd, _, _ = instance.compute_parameterization(0.0, 0.0, return_data=True)
        elapsed = time.perf_counter() - start
        return elapsed, profile_duration(grid.s, np.asarray(sd) ** 2)

    return solve


def meander_figures(repeats: int) -> dict:
    cell = Cell.from_recipe(load_recipe(RECIPES[0]))
    transfer, limit = cell.meander, cell.settings.violation_n
    grid = path_grid(transfer.path, transfer.grid_per_segment)
    planned_limit = (1.0 - PLANNING_MARGIN) * limit
    toppra_solve = _toppra_solver(cell, transfer, planned_limit)
    solve_ms = {"topp": [], "ipopt": [], "toppra": [], "greedy": []}
    _, dq, ddq = transfer.path.evaluate(grid.s)
    x_bound = velocity_bound(dq, transfer.velocity_limit)
    wall_ms, cpu_ms = {"topp": [], "ipopt": []}, {"topp": [], "ipopt": []}
    table = []
    for mass in MASSES_KG:
        body = cell.plant.payload_body(Payload(mass))
        shear = ShearConstraint.on_grid(cell.plant, grid, body)
        row: dict = {"mass_kg": mass}
        for _ in range(repeats):
            for solver in ("topp", "ipopt"):
                start = time.perf_counter()
                _, solution = oracle_trajectory(cell.plant, transfer, body, limit, solver=solver)
                wall_ms[solver].append(1e3 * (time.perf_counter() - start))
                cpu = time.process_time()
                solved = solve_oracle(
                    transfer.path,
                    grid.s,
                    transfer.velocity_limit,
                    transfer.acceleration_limit,
                    shear,
                    planned_limit,
                    x_guess=0.5 * transfer.original().x_grid,
                    solver=solver,
                )
                cpu_ms[solver].append(1e3 * (time.process_time() - cpu))  # path evaluation included
                solve_ms[solver].append(1e3 * solved.solve_time_s)
                row[solver] = {"time_s": solution.duration_s, "status": solution.status}
            start = time.perf_counter()  # the TOPP-RA passes alone, rows included (what toppra computes)
            reachability_profile(
                force_limited_rows(grid.s, dq, ddq, transfer.acceleration_limit, shear, planned_limit), x_bound
            )
            solve_ms["greedy"].append(1e3 * (time.perf_counter() - start))
            if toppra_solve is not None:
                elapsed, duration = toppra_solve(mass)
                solve_ms["toppra"].append(1e3 * elapsed)
                row["toppra"] = {"time_s": duration}
        row["topp_over_ipopt_time"] = _relative(row["topp"]["time_s"], row["ipopt"]["time_s"])
        if toppra_solve is not None:
            row["toppra_over_ipopt_time"] = _relative(row["toppra"]["time_s"], row["ipopt"]["time_s"])
        table.append(row)
    median = {k: statistics.median(v) for k, v in solve_ms.items() if v}
    figures = {
        "grid_points": len(grid.s),
        "repeats_per_mass": repeats,
        "topp_solve_median_ms": round(median["topp"], 3),
        "ipopt_solve_median_ms": round(median["ipopt"], 3),
        "ipopt_over_topp_solve": round(median["ipopt"] / median["topp"], 2),
        "topp_passes_only_median_ms": round(median["greedy"], 3),
        "topp_solve_cpu_median_ms": round(statistics.median(cpu_ms["topp"]), 3),
        "ipopt_solve_cpu_median_ms": round(statistics.median(cpu_ms["ipopt"]), 3),
        "topp_oracle_trajectory_median_ms": round(statistics.median(wall_ms["topp"]), 3),
        "ipopt_oracle_trajectory_median_ms": round(statistics.median(wall_ms["ipopt"]), 3),
        "max_abs_relative_time_difference": max(abs(r["topp_over_ipopt_time"]) for r in table),
    }
    if "toppra" in median:
        figures |= {
            "toppra_solve_median_ms": round(median["toppra"], 3),
            "toppra_over_topp_solve": round(median["toppra"] / median["topp"], 2),
            "toppra_over_topp_passes_only": round(median["toppra"] / median["greedy"], 2),
            "toppra_max_abs_relative_time_difference": max(abs(r["toppra_over_ipopt_time"]) for r in table),
        }
    return figures | {"masses": table}


def rrt_agreement(queries: int) -> dict:
    figures = {}
    for recipe in RECIPES:
        cell = Cell.from_recipe(load_recipe(recipe))
        planned = [cell.planner.plan(i, 0.3) for i in range(queries)]
        differences, statuses = [], {}
        for transfer in [cell.planned_transfer(p) for p in planned if p.ok]:
            for mass in MASSES_KG:
                body = cell.plant.payload_body(Payload(mass))
                times = {}
                for solver in ("topp", "ipopt"):
                    _, solution = oracle_trajectory(
                        cell.plant, transfer, body, cell.settings.violation_n, solver=solver
                    )
                    times[solver] = solution.duration_s
                    if solver == "topp":
                        statuses[solution.status] = statuses.get(solution.status, 0) + 1
                differences.append(abs(_relative(times["topp"], times["ipopt"])))
        figures[cell.plant.name] = {
            "problems": len(differences),
            "max_abs_relative_time_difference": max(differences),
            "topp_status_counts": statuses,
        }
    return figures


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--queries", type=int, default=4)
    args = parser.parse_args()
    result = {"meander": meander_figures(args.repeats), "rrt": rrt_agreement(args.queries)}
    result["measured_at"] = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
