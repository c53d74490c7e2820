"""The `oracle`: time-optimal timing along a fixed path under joint limits AND the strut force limit.

Knowing the true mass and centre of mass, the fastest motion along the same geometric path that keeps
|F_x|, |F_y| under the limit is the physical limit for any acceleration-reduction policy ("critically
fast"). With x = sdot^2 and u = sddot on a grid s_0 < ... < s_N (Verscheure et al., 2009):

    minimise   T = sum_i 2 (s_{i+1} - s_i) / (sqrt(x_i) + sqrt(x_{i+1})),   u_i = (x_{i+1} - x_i) / (2 (s_{i+1} - s_i))
    subject to
               0 <= x_i <= min_j (v_j / |q'_j(s_i)|)^2           (joint velocity)
               |q'(s) u_i + q''(s) x| <= a_max at s_i and s_{i+1}  (joint acceleration)
               |a u_i + b x + c| <= F_limit at s_i and s_{i+1}        (strut shear, linear: ShearConstraint)
               x_0 = x_start, x_N = 0.

The objective is convex and every constraint linear, so the optimum is global. Two solvers find it:

- ``topp`` (the default): the TOPP-RA passes of :mod:`~evoplan_cli.timing.reachability` (every row is
  linear in (u, x) at a grid point: closed-form controllable sets, greedy forward pass), certified
  optimal when no falling line bounds a step, else polished by an interior point method on the same
  problem (tridiagonal Newton systems); IPOPT from the greedy profile where the polish cannot run. About 10 x faster than IPOPT, the same time within 1e-8
  (``python benchmarks/bench_oracle.py``).
- ``ipopt``: IPOPT through CasADi, the cross-check. The CasADi problem is built once per grid size with
  the path data as parameters, so a solve costs only IPOPT's iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple

import casadi as ca
import numpy as np
import pinocchio as pin

from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.plant import Plant
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.reachability import InfeasiblePath, profile_duration, time_optimal_profile, velocity_bound
from evoplan_cli.timing.shear import PLANNING_MARGIN, ShearConstraint, force_limited_rows
from evoplan_cli.timing.transfer import Transfer

_EPS = 1e-9  # (rad/s)^2 added under the square roots: keeps the gradient finite at rest
SOLVERS: tuple[str, ...] = ("topp", "ipopt")
#: the statuses of a solved problem: IPOPT's, and the TOPP-RA profile certified or polished to optimality
SOLVED = ("Solve_Succeeded", "greedy", "polished")


@dataclass(frozen=True)
class OracleSolution:
    s: np.ndarray  # (N+1,) rad
    x: np.ndarray  # (N+1,) sdot^2
    u: np.ndarray  # (N,) sddot
    duration_s: float
    solve_time_s: float
    status: str  # IPOPT's return status, or the TOPP-RA profile's method (reachability.Profile)
    solver: str

    @property
    def solved(self) -> bool:
        """The optimum was found (a ``greedy-uncertified`` profile is feasible but possibly slower)."""
        return self.status in SOLVED


IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.max_iter": 500,
    "ipopt.bound_relax_factor": 0.0,
}


def duration_of(x: ca.SX, ds: ca.SX) -> ca.SX:
    """T = sum_i 2 ds_i / (sqrt(x_i) + sqrt(x_{i+1})), s, with x = sdot^2 on the grid."""
    return ca.sum1(2.0 * ds / (ca.sqrt(x[:-1] + _EPS) + ca.sqrt(x[1:] + _EPS)))


def at_ends(coef_u: ca.SX, coef_x: ca.SX, u: ca.SX, x: ca.SX) -> ca.SX:
    """The rows coef_u u_i + coef_x x of every interval i at both of its ends (x_i, then x_{i+1}):
    ``coef_*`` (N+1, width) on the grid, u (N,), x (N+1,); returns (2 N width,), left ends first."""
    width = coef_u.shape[1]
    left = coef_u[:-1, :] * ca.repmat(u, 1, width) + coef_x[:-1, :] * ca.repmat(x[:-1], 1, width)
    right = coef_u[1:, :] * ca.repmat(u, 1, width) + coef_x[1:, :] * ca.repmat(x[1:], 1, width)
    return ca.vertcat(ca.vec(left), ca.vec(right))


@lru_cache(maxsize=8)
def _solver(n: int, nq: int) -> ca.Function:
    """IPOPT over x (N+1,) alone: u_i = (x_{i+1} - x_i) / (2 ds_i) is eliminated, every row stays linear."""
    x = ca.SX.sym("x", n + 1)
    ds = ca.SX.sym("ds", n)
    dq, ddq = ca.SX.sym("dq", n + 1, nq), ca.SX.sym("ddq", n + 1, nq)
    shear_a, shear_b = ca.SX.sym("shear_a", n + 1, 2), ca.SX.sym("shear_b", n + 1, 2)
    u = (x[1:] - x[:-1]) / (2.0 * ds)
    nlp = {
        "x": x,
        "p": ca.vertcat(ds, ca.vec(dq), ca.vec(ddq), ca.vec(shear_a), ca.vec(shear_b)),
        "f": duration_of(x, ds),
        "g": ca.vertcat(at_ends(dq, ddq, u, x), at_ends(shear_a, shear_b, u, x)),
    }
    options = IPOPT_OPTIONS | {"ipopt.jac_c_constant": "yes", "ipopt.jac_d_constant": "yes"}
    return ca.nlpsol("oracle", "ipopt", nlp, options)


class OracleProblem(NamedTuple):
    """One force-limited time-optimal problem on grid ``s`` (N+1,) rad: q'(s), q''(s) there (N+1, nq), the
    joint limits (nq,) rad/s and rad/s^2, the strut shear on the grid, the limit (N) and x = sdot^2 at s_0."""

    s: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    shear: ShearConstraint
    force_limit_n: float
    x_start: float


def solve_oracle(
    path: JointPath,
    s: np.ndarray,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    shear: ShearConstraint,
    force_limit_n: float,
    x_start: float = 0.0,
    x_guess: np.ndarray | None = None,
    solver: str = "topp",
) -> OracleSolution:
    """Solve the force-limited time-optimal problem on grid ``s`` (rad); ``shear`` is given on ``s``.
    ``solver``: ``topp`` or ``ipopt`` (module docstring); ``x_guess`` warm-starts IPOPT only."""
    _, dq, ddq = path.evaluate(s)
    problem = OracleProblem(s, dq, ddq, velocity_limit, acceleration_limit, shear, force_limit_n, x_start)
    if solver == "topp":
        fast = _solve_topp(problem)
        if fast.status != "greedy-uncertified":
            return fast
        # the polish could not run: IPOPT from the feasible greedy profile
        slow = _solve_ipopt(problem, fast.x)
        return replace(slow, solve_time_s=fast.solve_time_s + slow.solve_time_s)
    if solver == "ipopt":
        return _solve_ipopt(problem, x_guess)
    raise InputError(f"solver: unknown oracle solver '{solver}' (known: {', '.join(SOLVERS)})")


def _solve_topp(problem: OracleProblem) -> OracleSolution:
    """The TOPP-RA passes (and the polish) over the joint acceleration and strut shear rows at both ends."""
    s, dq, ddq, velocity_limit, acceleration_limit, shear, force_limit_n, x_start = problem
    start = time.perf_counter()
    rows = force_limited_rows(s, dq, ddq, acceleration_limit, shear, force_limit_n)
    try:
        profile = time_optimal_profile(rows, velocity_bound(dq, velocity_limit), x_start)
    except InfeasiblePath as e:
        nan = np.full(len(s), np.nan)
        return OracleSolution(
            np.asarray(s, dtype=float), nan, nan[:-1], np.inf, time.perf_counter() - start, f"infeasible: {e}", "topp"
        )
    solve_time = time.perf_counter() - start
    x = profile.x
    return OracleSolution(
        s=np.asarray(s, dtype=float),
        x=x,
        u=np.diff(x) / (2.0 * np.diff(s)),
        duration_s=profile_duration(s, x),
        solve_time_s=solve_time,
        status=profile.method,
        solver="topp",
    )


def _solve_ipopt(problem: OracleProblem, x_guess: np.ndarray | None) -> OracleSolution:
    """IPOPT over x with u eliminated (the cross-check), warm-started from ``x_guess`` where given."""
    s, dq, ddq, velocity_limit, acceleration_limit, shear, force_limit_n, x_start = problem
    n, nq = len(s) - 1, dq.shape[1]
    ds = np.diff(s)
    x_max = velocity_bound(dq, velocity_limit)
    lbx, ubx = np.zeros(n + 1), x_max.copy()
    lbx[0] = ubx[0] = x_start
    lbx[n] = ubx[n] = 0.0
    acc = np.tile(np.repeat(acceleration_limit, n), 2)
    # shear bounds shifted by the gravity part c; a point where gravity alone exceeds the limit is infeasible
    f0 = np.vstack([shear.c[:-1], shear.c[1:]])  # left ends then right ends, (2n, 2)
    f_upper = np.concatenate([force_limit_n - f0[:n].T.ravel(), force_limit_n - f0[n:].T.ravel()])
    f_lower = np.concatenate([-force_limit_n - f0[:n].T.ravel(), -force_limit_n - f0[n:].T.ravel()])
    lbg = np.concatenate([-acc, f_lower])
    ubg = np.concatenate([acc, f_upper])
    params = np.concatenate([ds, dq.T.ravel(), ddq.T.ravel(), shear.a.T.ravel(), shear.b.T.ravel()])
    if x_guess is None:
        x_guess = np.minimum(x_max, 0.1 * np.ones(n + 1))
        x_guess[0], x_guess[-1] = x_start, 0.0
    x_guess = np.clip(x_guess, 0.0, x_max)
    solver = _solver(n, nq)
    start = time.perf_counter()
    result = solver(x0=x_guess, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    solve_time = time.perf_counter() - start
    stats = solver.stats()
    x = np.maximum(np.asarray(result["x"]).ravel(), 0.0)
    return OracleSolution(
        s=np.asarray(s, dtype=float),
        x=x,
        u=np.diff(x) / (2.0 * ds),
        duration_s=profile_duration(s, x),
        solve_time_s=solve_time,
        status=str(stats["return_status"]),
        solver="ipopt",
    )


def oracle_trajectory(
    kinematics: Plant,
    transfer: Transfer,
    body: pin.Inertia,
    force_limit_n: float,
    margin: float = PLANNING_MARGIN,
    solver: str = "topp",
) -> tuple[Trajectory, OracleSolution]:
    """The force-limited time-optimal trajectory of ``transfer`` for a known payload: ``body`` is its
    spatial inertia with the strut (:meth:`~evoplan_cli.plant.model.Plant.payload_body`), carried by
    the sensor frame of ``kinematics``.

    The limits hold exactly at the grid points; between them the force can overshoot by a fraction of
    a percent, so the problem is solved for ``(1 - margin) * force_limit_n`` and the executed motion
    stays under the limit when re-checked at 1 kHz. ``solver``: ``topp`` or ``ipopt`` (IPOPT is
    warm-started from half the joint-limited optimum).
    """
    path = transfer.path
    grid = path_grid(path, transfer.grid_per_segment)
    solution = solve_oracle(
        path,
        grid.s,
        transfer.velocity_limit,
        transfer.acceleration_limit,
        ShearConstraint.on_grid(kinematics, grid, body),
        (1.0 - margin) * force_limit_n,
        x_guess=0.5 * transfer.original().x_grid if solver == "ipopt" else None,
        solver=solver,
    )
    if not solution.solved:
        raise OracleError(f"oracle: {solver} returned {solution.status} (is the force limit below the static shear?)")
    x = solution.x
    return Trajectory(path, grid.s, x, np.diff(x) / (2.0 * np.diff(grid.s))), solution


class OracleError(RunFailure):
    """The force-limited problem could not be solved (e.g. gravity alone exceeds the shear limit)."""
