"""The oracle's TOPP-RA solver against IPOPT on the same grid (meander and RRT transfers, UR5 and RV-7FL,
several masses), and its trajectories re-checked on a fine time grid with the exact strut wrench."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from evoplan_cli.baselines.oracle import PLANNING_MARGIN, OracleError, OracleSolution, oracle_trajectory, solve_oracle
from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Payload, mount_motion, wrench_from_motion
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.reachability import IntervalRows, _Tridiagonal, profile_duration, time_optimal_profile
from evoplan_cli.timing.shear import ShearConstraint
from evoplan_cli.timing.transfer import Transfer

RECIPES = ("recipes/paper-ur5.yaml", "recipes/paper-rv7fl.yaml")
MASSES_KG = (1.0, 3.0, 4.89)
RRT_QUERIES = 2
SAME_TIME = 1e-5  # relative: both solve the same convex problem (the issue asks for 0.1 %)
LIMIT_TOLERANCE = 0.01  # joint limits between grid points at 20 intervals per segment (timing module)


@dataclass(frozen=True)
class Case:
    cell: Cell
    transfer: Transfer
    mass_kg: float
    topp: OracleSolution
    ipopt: OracleSolution
    trajectory: Trajectory


def _solve(cell: Cell, transfer: Transfer, mass: float, solver: str) -> tuple[Trajectory, OracleSolution]:
    body = cell.plant.payload_body(Payload(mass))
    return oracle_trajectory(cell.plant, transfer, body, cell.settings.violation_n, solver=solver)


@pytest.fixture(scope="module")
def cases() -> list[Case]:
    found = []
    for recipe in RECIPES:
        cell = Cell.from_recipe(load_recipe(recipe))
        planned = [cell.planner.plan(i, 0.3) for i in range(RRT_QUERIES)]
        transfers = [cell.meander] + [cell.planned_transfer(p) for p in planned if p.ok]
        assert len(transfers) == 1 + RRT_QUERIES, recipe
        for transfer in transfers:
            for mass in MASSES_KG:
                trajectory, topp = _solve(cell, transfer, mass, "topp")
                _, ipopt = _solve(cell, transfer, mass, "ipopt")
                found.append(Case(cell, transfer, mass, topp, ipopt, trajectory))
    return found


def test_topp_and_ipopt_find_the_same_time(cases: list[Case]) -> None:
    for case in cases:
        label = f"{case.cell.plant.name} {case.transfer.name} {case.mass_kg} kg"
        assert case.ipopt.status == "Solve_Succeeded", label
        assert case.topp.solver == "topp" and case.topp.solved, label
        assert case.topp.duration_s == pytest.approx(case.ipopt.duration_s, rel=SAME_TIME), label
        assert case.trajectory.duration == pytest.approx(case.topp.duration_s, rel=1e-12)
    # both paths of the solver are exercised: a greedy profile certified optimal, and a polished one
    assert {c.topp.status for c in cases} == {"greedy", "polished"}


def _grid_shear(case: Case) -> np.ndarray:
    """max |F_x|, |F_y| at every grid point with the u of each adjacent interval (exact wrench), N."""
    trajectory, kinematics = case.trajectory, case.cell.plant
    body = kinematics.payload_body(Payload(case.mass_kg))
    s, x, u = trajectory.s_grid, trajectory.x_grid, trajectory.u_grid
    q, dq, ddq = trajectory.path.evaluate(s)
    sdot = np.sqrt(x)[:, None]
    peaks = []
    for points, controls in ((slice(0, -1), u), (slice(1, None), u)):
        qd = dq[points] * sdot[points]
        qdd = dq[points] * controls[:, None] + ddq[points] * x[points, None]
        shear = wrench_from_motion(body, mount_motion(kinematics, q[points], qd, qdd)).shear
        peaks.append(np.abs(shear).max(axis=1))
    return np.maximum(*peaks)


def test_the_shear_limit_holds_at_the_grid_points_and_on_a_fine_time_grid(cases: list[Case]) -> None:
    for case in cases:
        limit = case.cell.settings.violation_n
        assert _grid_shear(case).max() <= (1.0 - PLANNING_MARGIN) * limit * (1.0 + 1e-9)
        kinematics, trajectory = case.cell.plant, case.trajectory
        q, qd, qdd = trajectory.sample(np.arange(0.0, trajectory.duration, 2e-4))
        shear = wrench_from_motion(kinematics.payload_body(Payload(case.mass_kg)), mount_motion(kinematics, q, qd, qdd))
        assert np.abs(shear.shear).max() <= limit, f"{case.transfer.name} {case.mass_kg} kg"
        assert np.all(np.abs(qd) <= case.transfer.velocity_limit * (1.0 + LIMIT_TOLERANCE))
        assert np.all(np.abs(qdd) <= case.transfer.acceleration_limit * (1.0 + LIMIT_TOLERANCE))


def test_with_a_loose_force_limit_the_oracle_is_the_joint_limited_optimum(cases: list[Case]) -> None:
    """No shear row binds: the TOPP-RA profile is the time parameterization's where that one is certified
    (same passes, written independently), and never slower."""
    for case in cases[:: len(MASSES_KG)]:
        body = case.cell.plant.payload_body(Payload(0.0))
        _, loose = oracle_trajectory(case.cell.plant, case.transfer, body, 1e6)
        original = case.transfer.original()
        assert loose.duration_s <= original.duration * (1.0 + 1e-12)
        if loose.status == "greedy":
            np.testing.assert_allclose(loose.x, original.x_grid, rtol=1e-9, atol=1e-12)


def test_a_force_limit_below_the_static_shear_is_an_oracle_error(cases: list[Case]) -> None:
    case = cases[0]
    body = case.cell.plant.payload_body(Payload(5.0))
    static = np.abs(ShearConstraint.on_grid(case.cell.plant, path_grid(case.transfer.path), body).c).max()
    for solver in ("topp", "ipopt"):
        with pytest.raises(OracleError, match=solver):
            oracle_trajectory(case.cell.plant, case.transfer, body, 0.5 * static, margin=0.0, solver=solver)


def test_an_unknown_solver_is_an_input_error(cases: list[Case]) -> None:
    case = cases[0]
    grid = path_grid(case.transfer.path)
    shear = ShearConstraint.on_grid(case.cell.plant, grid, case.cell.plant.payload_body(Payload(1.0)))
    with pytest.raises(InputError, match="solver"):
        solve_oracle(
            case.transfer.path,
            grid.s,
            case.transfer.velocity_limit,
            case.transfer.acceleration_limit,
            shear,
            15.0,
            solver="x",
        )


def _falling_row_problem(upper: float) -> IntervalRows:
    """Three intervals of length 1 with |u| <= 1 at both ends, and on interval 1 the row
    3 x_1 + 4 u_1 = x_1 + 2 x_2 <= ``upper`` (x_2 = x_1 + 2 u_1): a falling line, g = 1 - 2 * 3 / 4 < 0."""
    delta, ones = np.ones(3), np.ones((4, 1))
    box = IntervalRows.at_both_ends(delta, ones, np.zeros((4, 1)), -ones, ones)
    column = np.array([[0.0], [1.0], [0.0]])
    return IntervalRows(
        delta,
        np.hstack([box.alpha, 4.0 * column]),
        np.hstack([box.beta, 3.0 * column]),
        np.hstack([box.lower, np.full((3, 1), -10.0)]),
        np.hstack([box.upper, np.where(column > 0.0, upper, 10.0)]),
    )


def test_the_polish_finds_the_optimum_that_the_greedy_pass_misses() -> None:
    """Greedy: x_1 = 2 (from rest at |u| = 1), then x_2 = 0.5; the optimum lowers x_1 to raise x_2. A brute
    force search over (x_1, x_2) on a fine grid of the feasible set is never faster than the polish."""
    rows, bound, s = _falling_row_problem(3.0), np.full(4, 10.0), np.arange(4.0)
    profile = time_optimal_profile(rows, bound)
    assert profile.method == "polished"
    x1, x2 = np.meshgrid(*(2 * [np.linspace(1e-6, 2.0, 1201)]), indexing="ij")
    feasible = (np.abs(x2 - x1) <= 2.0) & (x1 + 2.0 * x2 <= 3.0)
    brute = np.where(feasible, 2.0 / np.sqrt(x1) + 2.0 / (np.sqrt(x1) + np.sqrt(x2)) + 2.0 / np.sqrt(x2), np.inf)
    best = float(brute.min())
    assert profile_duration(s, profile.x) <= best * (1.0 + 1e-12)
    assert profile_duration(s, profile.x) == pytest.approx(best, rel=1e-3)  # the brute force grid: 1.7e-3
    assert profile_duration(s, profile.x) < 0.95 * profile_duration(s, np.array([0.0, 2.0, 0.5, 0.0]))
    assert profile.x[1] + 2.0 * profile.x[2] <= 3.0 * (1.0 + 1e-12)


def test_a_greedy_profile_that_stops_inside_is_left_uncertified() -> None:
    """With x_1 + 2 x_2 <= 1.5 the greedy pass reaches x_1 = 1.5 and must stop at x_2 = 0: the polish
    cannot start inside the feasible set, and the profile is reported as uncertified."""
    profile = time_optimal_profile(_falling_row_problem(1.5), np.full(4, 10.0))
    assert profile.method == "greedy-uncertified"
    np.testing.assert_allclose(profile.x, [0.0, 1.5, 0.0, 0.0], atol=1e-12)


def test_the_oracle_falls_back_to_ipopt_where_the_polish_cannot_start(cases: list[Case]) -> None:
    """A shear row tight at rest (gravity shear equal to the limit at one grid point) leaves no strictly
    feasible start for the polish; the oracle then solves with IPOPT and still agrees with it."""
    case = next(c for c in cases if c.topp.status == "polished")
    grid = path_grid(case.transfer.path, case.transfer.grid_per_segment)
    shear = ShearConstraint.on_grid(case.cell.plant, grid, case.cell.plant.payload_body(Payload(case.mass_kg)))
    limit = (1.0 - PLANNING_MARGIN) * case.cell.settings.violation_n
    c = shear.c.copy()
    c[len(c) // 2, 0] = limit
    tight = ShearConstraint(shear.a, shear.b, c, shear.knot_index)
    args = (case.transfer.path, grid.s, case.transfer.velocity_limit, case.transfer.acceleration_limit, tight, limit)
    fallback = solve_oracle(*args)
    reference = solve_oracle(*args, solver="ipopt")
    assert fallback.solver == "ipopt" and fallback.solved
    assert fallback.duration_s == pytest.approx(reference.duration_s, rel=SAME_TIME)


def test_the_tridiagonal_solve_equals_a_dense_solve() -> None:
    rng = np.random.default_rng(0)
    diagonal, off, rhs = 3.0 + rng.random(50), rng.normal(size=49), rng.normal(size=50)
    dense = np.diag(diagonal) + np.diag(off, 1) + np.diag(off, -1)
    solution = _Tridiagonal(diagonal.tolist(), off.tolist()).solve(rhs.tolist())
    np.testing.assert_allclose(solution, np.linalg.solve(dense, rhs), rtol=1e-12, atol=1e-12)
