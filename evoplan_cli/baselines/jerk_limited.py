"""`jerk-limited`: the time-optimal timing along the path under joint velocity, acceleration AND jerk limits.

A smooth baseline: bounded jerk excites the cup's 14-28 Hz mode less than the bang-bang accelerations
of the time-optimal ``original``; it knows nothing of the payload. On the path grid s_0 < ... < s_N the
path jerk sdddot is constant on each interval i of duration tau_i, so sdot, sddot and the joint
accelerations qdd = q' sddot + q'' sdot^2 are continuous. With the path velocity v_i and acceleration
a_i at the grid points and j_i = (a_{i+1} - a_i) / tau_i (Verscheure-style direct transcription):

    minimise   sum_i tau_i
    subject to v_{i+1} = v_i + (a_i + a_{i+1}) tau_i / 2,    Delta_i = v_i tau_i + (2 a_i + a_{i+1}) tau_i^2 / 6,
               v_0 = a_0 = v_N = a_N = 0,
               |q'_i v_i| <= v_max,   |q'_i a_i + q''_i v_i^2| <= a_max            (every grid point)
               |q' j_i + 3 q'' v a_i + q''' v^3| <= j_max   at both ends of every interval (qddd, chain rule).

The rows hold at the grid points; between them the joint jerk can overshoot by O(Delta^2) like the
acceleration rows of :mod:`~evoplan_cli.timing.parameterize` (the tests re-check it on a fine grid).
IPOPT (CasADi) is warm-started from the joint-limited ``original``; the problem is not convex. Where
IPOPT does not converge from there it starts again from the same timing slowed down uniformly by the factor
k that brings its joint jerk at the grid points within the bound (v -> v / k, a -> a / k^2, tau -> k tau
keep the two integration rows and scale every jerk term by 1 / k^3), a point near the feasible set.
"""

from __future__ import annotations

import time
from functools import lru_cache

import casadi as ca
import numpy as np

from evoplan_cli.baselines.oracle import IPOPT_OPTIONS, OracleError
from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.transfer import Transfer

MIN_INTERVAL_S = 1e-4


class JerkTrajectory(Trajectory):
    """A timing with constant path jerk on each grid interval: path velocity ``sdot`` and acceleration
    ``sddot`` (n+1,) at the grid points, interval durations ``tau`` (n,) s. ``x_grid`` = sdot^2 and
    ``u_grid`` (the interval's mean sddot over s) keep the base class's meaning for its readers."""

    def __init__(self, path: JointPath, s_grid: np.ndarray, sdot: np.ndarray, sddot: np.ndarray, tau: np.ndarray):
        x = np.asarray(sdot, dtype=float) ** 2
        super().__init__(path, s_grid, x, np.diff(x) / (2.0 * np.diff(s_grid)))
        self.sdot, self.sddot, self.tau = np.asarray(sdot, float), np.asarray(sddot, float), np.asarray(tau, float)
        self.sdot_grid = self.sdot
        self.t_grid = np.concatenate(([0.0], np.cumsum(self.tau)))
        self.jerk = np.diff(self.sddot) / self.tau

    def piece(self, a: int, b: int) -> "JerkTrajectory":
        return JerkTrajectory(
            self.path, self.s_grid[a : b + 1], self.sdot[a : b + 1], self.sddot[a : b + 1], self.tau[a:b]
        )

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_grid[-1])
        i = np.clip(np.searchsorted(self.t_grid, t, side="right") - 1, 0, len(self.tau) - 1)
        r = t - self.t_grid[i]
        v0, a0, j = self.sdot[i], self.sddot[i], self.jerk[i]
        s = np.minimum(self.s_grid[i] + r * (v0 + r * (a0 / 2.0 + r * j / 6.0)), self.s_grid[i + 1])
        sdot = np.maximum(v0 + r * (a0 + r * j / 2.0), 0.0)
        q, dq_ds, d2q_ds2 = self.path.evaluate(s)
        return q, dq_ds * sdot[:, None], dq_ds * (a0 + r * j)[:, None] + d2q_ds2 * (sdot**2)[:, None]


@lru_cache(maxsize=8)
def _solver(n: int, nq: int) -> ca.Function:
    v, a, tau = ca.SX.sym("v", n + 1), ca.SX.sym("a", n + 1), ca.SX.sym("tau", n)
    ds, dq, ddq, dddq = (
        ca.SX.sym("ds", n),
        ca.SX.sym("dq", n + 1, nq),
        ca.SX.sym("ddq", n + 1, nq),
        ca.SX.sym("dddq", n, nq),
    )
    j = (a[1:] - a[:-1]) / tau
    rows_v = dq * ca.repmat(v, 1, nq)
    rows_a = dq * ca.repmat(a, 1, nq) + ddq * ca.repmat(v**2, 1, nq)

    def jerk(end: slice) -> ca.SX:
        ve, ae = v[end], a[end]
        return (
            dq[end, :] * ca.repmat(j, 1, nq)
            + 3.0 * ddq[end, :] * ca.repmat(ve * ae, 1, nq)
            + dddq * ca.repmat(ve**3, 1, nq)
        )

    nlp = {
        "x": ca.vertcat(v, a, tau),
        "p": ca.vertcat(ds, ca.vec(dq), ca.vec(ddq), ca.vec(dddq)),
        "f": ca.sum1(tau),
        "g": ca.vertcat(
            v[1:] - v[:-1] - (a[:-1] + a[1:]) * tau / 2.0,
            ds - v[:-1] * tau - (2.0 * a[:-1] + a[1:]) * tau**2 / 6.0,
            ca.vec(rows_v),
            ca.vec(rows_a),
            ca.vec(jerk(slice(0, n))),
            ca.vec(jerk(slice(1, n + 1))),
        ),
    }
    return ca.nlpsol("jerk_limited", "ipopt", nlp, IPOPT_OPTIONS | {"ipopt.max_iter": 3000})


def jerk_limited_trajectory(transfer: Transfer, jerk_limit: np.ndarray) -> tuple[JerkTrajectory, dict]:
    """The jerk-limited time-optimal timing of ``transfer`` (joint jerk limit (nq,) rad/s^3) and its
    solve time; :class:`OracleError` if IPOPT does not converge."""
    path = transfer.path
    grid = path_grid(path, transfer.grid_per_segment)
    n, nq = grid.n_intervals, path.nq
    dddq = path.third_derivative(0.5 * (grid.s[:-1] + grid.s[1:]))  # constant on each interval
    guess = transfer.original()
    sdot = guess.sdot_grid
    sddot = np.concatenate(([0.0], 0.5 * (guess.u_grid[:-1] + guess.u_grid[1:]), [0.0]))
    tau = np.diff(guess.t_grid) * 1.2
    lbx = np.concatenate([np.zeros(n + 1), np.full(n + 1, -np.inf), np.full(n, MIN_INTERVAL_S)])
    ubx = np.full(3 * n + 2, np.inf)
    for index in (0, n, n + 1, 2 * n + 1):  # at rest and not accelerating at both ends
        lbx[index] = ubx[index] = 0.0
    jerk = np.broadcast_to(np.asarray(jerk_limit, dtype=float), (nq,))
    limits = [  # joint-major, as CasADi's vec of a (points, nq) matrix
        np.repeat(transfer.velocity_limit, n + 1),
        np.repeat(transfer.acceleration_limit, n + 1),
        np.repeat(jerk, n),
        np.repeat(jerk, n),
    ]
    ubg = np.concatenate([np.zeros(2 * n), *limits])
    lbg = np.concatenate([np.zeros(2 * n), *(-limit for limit in limits)])
    solver = _solver(n, nq)
    params = np.concatenate([grid.delta, grid.dq_ds.T.ravel(), grid.d2q_ds2.T.ravel(), dddq.T.ravel()])
    start, statuses = time.perf_counter(), []
    for attempt in ("original", "slowed"):  # the original's timing, then the same slowed into the jerk bound
        k = 1.0 if attempt == "original" else jerk_slowdown(grid.dq_ds, grid.d2q_ds2, dddq, sdot, sddot, tau, jerk)
        guess = np.concatenate([sdot / k, sddot / k**2, tau * k])
        result = solver(x0=guess, p=params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        statuses.append(str(solver.stats()["return_status"]))
        if statuses[-1] in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            break
    else:
        raise OracleError(f"jerk-limited: IPOPT returned {' then '.join(statuses)} (warm starts: original, slowed)")
    solve_time = time.perf_counter() - start
    z = np.asarray(result["x"]).ravel()
    v = np.maximum(z[: n + 1], 0.0)
    trajectory = JerkTrajectory(path, grid.s, v, z[n + 1 : 2 * n + 2], z[2 * n + 2 :])
    return trajectory, {"jerk_solve_time_s": solve_time, "jerk_warm_starts": len(statuses)}


def jerk_slowdown(
    dq: np.ndarray,
    ddq: np.ndarray,
    dddq: np.ndarray,
    sdot: np.ndarray,
    sddot: np.ndarray,
    tau: np.ndarray,
    jerk_limit: np.ndarray,
) -> float:
    """The uniform slow-down k >= 1 that brings the joint jerk of the timing (sdot, sddot (n+1,), tau (n,))
    within ``jerk_limit`` (nq,) at both ends of every interval (path derivatives (n+1, nq), ``dddq`` (n, nq)),
    with 10 % to spare: every term of q''' scales by 1 / k^3."""
    j = np.diff(sddot) / tau
    worst = 0.0
    for end in (slice(0, -1), slice(1, None)):
        v, a = sdot[end, None], sddot[end, None]
        qddd = dq[end] * j[:, None] + 3.0 * ddq[end] * v * a + dddq * v**3
        worst = max(worst, float(np.max(np.abs(qddd) / jerk_limit)))
    return max(1.0, 1.1 * np.cbrt(worst))
