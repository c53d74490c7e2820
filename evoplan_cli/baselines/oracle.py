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

The objective is convex and every constraint linear, so IPOPT (through CasADi) finds the global optimum.
The CasADi problem is built once per grid size with the path data as parameters, so a solve costs only
IPOPT's iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
import pinocchio as pin

from evoplan_cli.errors import RunFailure
from evoplan_cli.plant import Plant
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.shear import ShearConstraint
from evoplan_cli.timing.transfer import Transfer

_EPS = 1e-9  # (rad/s)^2 added under the square roots: keeps the gradient finite at rest
PLANNING_MARGIN = 0.01  # the force limit is planned 1 % tight: the grid-point constraints then hold at 1 kHz


@dataclass(frozen=True)
class OracleSolution:
    s: np.ndarray  # (N+1,) rad
    x: np.ndarray  # (N+1,) sdot^2
    u: np.ndarray  # (N,) sddot
    duration_s: float
    solve_time_s: float
    status: str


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


def velocity_bound(dq: np.ndarray, velocity_limit: np.ndarray) -> np.ndarray:
    """(N+1,) the largest x = sdot^2 at each grid point under the joint velocity limits (rad/s)."""
    with np.errstate(divide="ignore"):
        return np.min((velocity_limit / np.maximum(np.abs(dq), 1e-12)) ** 2, axis=1)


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


def solve_oracle(
    path: JointPath,
    s: np.ndarray,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    shear: ShearConstraint,
    force_limit_n: float,
    x_start: float = 0.0,
    x_guess: np.ndarray | None = None,
) -> OracleSolution:
    """Solve the force-limited time-optimal problem on grid ``s`` (rad); ``shear`` is given on ``s``."""
    n, nq = len(s) - 1, path.nq
    _, dq, ddq = path.evaluate(s)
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
        duration_s=float(np.sum(2.0 * ds / (np.sqrt(x[:-1]) + np.sqrt(x[1:])))),
        solve_time_s=solve_time,
        status=str(stats["return_status"]),
    )


def oracle_trajectory(
    kinematics: Plant,
    transfer: Transfer,
    body: pin.Inertia,
    force_limit_n: float,
    margin: float = PLANNING_MARGIN,
) -> tuple[Trajectory, OracleSolution]:
    """The force-limited time-optimal trajectory of ``transfer`` for a known payload: ``body`` is its
    spatial inertia with the strut (:meth:`~evoplan_cli.plant.model.Plant.payload_body`), carried by
    the sensor frame of ``kinematics``.

    The limits hold exactly at the grid points; between them the force can overshoot by a fraction of
    a percent, so the problem is solved for ``(1 - margin) * force_limit_n`` and the executed motion
    stays under the limit when re-checked at 1 kHz. Warm-started from half the joint-limited optimum.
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
        x_guess=0.5 * transfer.original().x_grid,
    )
    if solution.status != "Solve_Succeeded":
        raise OracleError(f"oracle: IPOPT returned {solution.status} (is the force limit below the static shear?)")
    x = solution.x
    return Trajectory(path, grid.s, x, np.diff(x) / (2.0 * np.diff(grid.s))), solution


class OracleError(RunFailure):
    """The force-limited problem could not be solved (e.g. gravity alone exceeds the shear limit)."""
