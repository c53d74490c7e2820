"""Time-optimal parameterization of a joint path under joint velocity and acceleration limits.

Along the path q(s), with the path velocity sdot and the state x = sdot^2 and control u = sddot,

    qd = q'(s) sdot,      qdd = q'(s) u + q''(s) x,      dx/ds = 2 u,

so the box limits |qd_j| <= v_j and |qdd_j| <= a_j are linear in (u, x) at every s (TOPP-RA,
Pham & Pham 2018). On a grid s_0 < ... < s_N, u is constant on each interval i and
x_{i+1} = x_i + 2 Delta_i u_i. The acceleration limits of interval i are imposed at BOTH its end
points, s_i and s_{i+1} (written with x_i: qdd(s_{i+1}) = (q'_{i+1} + 2 Delta_i q''_{i+1}) u_i + q''_{i+1} x_i),
so every row m of interval i reads  |alpha_m u + beta_m x_i| <= a_m.  In the variables of the recurrence,

    x_i + 2 Delta_i u_i  is bounded by  g_m x_i - p_m  <=  x_{i+1}  <=  g_m x_i + p_m   for every row m,
    p_m = 2 Delta_i a_m / |alpha_m|,   g_m = 1 - 2 Delta_i beta_m / alpha_m,

a band of straight lines, so both passes are closed form:

- backward pass (controllable sets, from rest at the end): X_N = 0 and
  X_i = min(S_i, min_{g_m > 0} (X_{i+1} + p_m) / g_m), where S_i is the static bound of x_i
  (velocity limit, and where the rows cross);
- forward pass (greedy from rest at the start): x_{i+1} = min(X_{i+1}, min_m (g_m x_i + p_m)).

The recurrences run over plain Python floats; everything else is vectorised.

Tolerance: the limits hold exactly (to rounding, ~1e-12 relative) at every grid point, the
acceleration with the u of both adjacent intervals. Between grid points u is constant and x linear
in s while q'(s) is quadratic, so |qd| and |qdd| can overshoot their end-point values by O(Delta^2):
on a dense (1 kHz) re-check of random 6-axis random-walk paths, at most 5 % (velocity) and 3 %
(acceleration) with the default 10 intervals per path segment, 2 % and 0.6 % with 20; paths that
bend less overshoot less (the UR5 meander: 2.4 % acceleration). This is the grid that the oracle
(:mod:`~evoplan_cli.timing.reachability`, IPOPT as its cross-check) uses too, so both solve the same
discretized problem.

The greedy forward pass is time-optimal when every one-step reach g_m x + p_m grows with x. A row
with g_m < 0 (a joint reversing within about 2 Delta, its q'' x term dominating) breaks this
and the greedy profile can dip there: IPOPT on the same grid is up to ~1 % faster on random paths.
A row with |alpha_m| < ALPHA_MIN (the joint does not move there) is a pure state bound |beta_m| x <= a_m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evoplan_cli.errors import InputError
from evoplan_cli.timing.path import JointPath

GRID_PER_SEGMENT = 20  # intervals per path segment: limits within 1 % between grid points
ALPHA_MIN = 1e-9  # rad/rad: |alpha| below this makes a row a pure state bound (error < 1e-9 u)


@dataclass(frozen=True)
class PathGrid:
    """The path sampled on the s grid that the time parameterization, the retimer and the oracle share.

    ``s`` (N+1,) rad: every path knot plus ``grid_per_segment - 1`` equally spaced points inside each
    segment; ``dq_ds`` (N+1, nq) rad/rad and ``d2q_ds2`` (N+1, nq) 1/rad: q'(s), q''(s) there;
    ``knot_index`` (K,): the grid index of knot k, k * grid_per_segment.
    """

    path: JointPath
    s: np.ndarray
    dq_ds: np.ndarray
    d2q_ds2: np.ndarray
    knot_index: np.ndarray

    @property
    def delta(self) -> np.ndarray:
        """(N,) interval lengths, rad."""
        return np.diff(self.s)

    @property
    def n_intervals(self) -> int:
        return len(self.s) - 1


def path_grid(path: JointPath, grid_per_segment: int = GRID_PER_SEGMENT) -> PathGrid:
    """Sample ``path`` with ``grid_per_segment`` (>= 2) equal intervals in every segment between knots."""
    if int(grid_per_segment) != grid_per_segment or grid_per_segment < 2:
        raise InputError(f"grid_per_segment: need an integer >= 2, got {grid_per_segment}")
    fraction = np.arange(grid_per_segment) / grid_per_segment
    inside = path.knots[:-1, None] + np.diff(path.knots)[:, None] * fraction
    s = np.append(inside.ravel(), path.knots[-1])
    _, dq_ds, d2q_ds2 = path.evaluate(s)
    knot_index = np.arange(len(path.knots)) * int(grid_per_segment)
    return PathGrid(path, s, dq_ds, d2q_ds2, knot_index)


class PathConstraints:
    """Joint velocity and acceleration limits as bands of lines (p, g) on every grid interval.

    ``velocity_limit`` and ``acceleration_limit`` (nq,) rad/s and rad/s^2 are the limits that
    ``scale = 1`` stands for; an acceleration scale c multiplies every p (and every acceleration
    bound on x) by c. ``x_velocity`` (N+1,) and ``x_acceleration`` (N,) are the static bounds of x_i
    from the velocity limit and, at scale 1, from the acceleration rows alone (where a lower line
    crosses an upper one, where x_{i+1} >= 0 stops being reachable, pure state rows). ``p_rows``,
    ``g_rows`` and ``w_rows`` (w = 1/g where g > 0, else inf; N lists of M = 2 nq rows: the joints at
    s_i, then at s_{i+1}) are the rows as Python floats for the recurrences.
    """

    def __init__(self, grid: PathGrid, velocity_limit: np.ndarray, acceleration_limit: np.ndarray) -> None:
        self.grid = grid
        delta = grid.delta
        dq, d2q = grid.dq_ds.T, grid.d2q_ds2.T  # (nq, N+1): rows first, reductions run along the rows
        alpha = np.concatenate([dq[:, :-1], dq[:, 1:] + 2.0 * delta * d2q[:, 1:]])  # (M, N)
        beta = np.concatenate([d2q[:, :-1], d2q[:, 1:]])
        limit = np.tile(acceleration_limit, 2)[:, None]
        moving = np.abs(alpha) >= ALPHA_MIN
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.where(moving, 2.0 * delta * limit / np.abs(alpha), np.inf)
            g = np.where(moving, 1.0 - 2.0 * delta * beta / alpha, 0.0)
            state_bound = np.where(moving | (beta == 0.0), np.inf, limit / np.abs(beta)).min(axis=0)
            crossing = np.full(len(delta), np.inf)  # where the lower line of one row meets the upper of another
            for k in range(len(p) - 1):
                np.minimum(crossing, ((p[k] + p[k + 1 :]) / np.abs(g[k] - g[k + 1 :])).min(axis=0), out=crossing)
            nonnegative = np.where(g < 0.0, p / -g, np.inf).min(axis=0)  # x_{i+1} >= 0 stays reachable
            self.x_velocity = ((velocity_limit[:, None] / np.abs(dq)) ** 2).min(axis=0)
            w = np.where(g > 0.0, 1.0 / g, np.inf)
        self.x_acceleration = np.minimum(np.minimum(crossing, nonnegative), state_bound)
        self.p_rows, self.g_rows, self.w_rows = p.T.tolist(), g.T.tolist(), w.T.tolist()

    def at_scale(self, scale: np.ndarray) -> ScaledLimits:
        """The limits with the acceleration scaled by ``scale`` (N,) per interval, and their controllable sets."""
        return ScaledLimits(self, scale)


class ScaledLimits:
    """The limits at one per-interval acceleration scale c_i, with their maximal controllable x = sdot^2.

    ``x_max`` (list, N+1): the largest x at each grid point from which the path can still be
    followed to rest at its end (the backward pass). The rows of interval i are those of
    ``constraints`` with p scaled by c_i, evaluated as c_i * (p + g x / c_i).
    """

    def __init__(self, constraints: PathConstraints, scale: np.ndarray) -> None:
        self.constraints = constraints
        self.scale = scale
        self.scale_list = scale.tolist()
        static = np.minimum(constraints.x_velocity[:-1], scale * constraints.x_acceleration)
        x_max = [0.0] * (len(static) + 1)
        bound = 0.0  # at rest at the end
        rows = zip(static.tolist(), self.scale_list, constraints.p_rows, constraints.w_rows)
        for i, (static_i, c, p_i, w_i) in reversed(list(enumerate(rows))):
            y = bound / c
            lowest = math.inf
            for p, w in zip(p_i, w_i):  # x_i <= (x_{i+1} + c p) / g
                candidate = (y + p) * w
                if candidate < lowest:
                    lowest = candidate
            bound = min(static_i, c * lowest)
            x_max[i] = bound
        self.x_max = x_max

    def step(self, i: int, x: float) -> float:
        """The greedy (time-optimal) x_{i+1} from x_i = x <= x_max[i]."""
        c = self.scale_list[i]
        y = x / c
        lowest = math.inf
        for p, g in zip(self.constraints.p_rows[i], self.constraints.g_rows[i]):  # x_{i+1} <= g x_i + c p
            candidate = p + g * y
            if candidate < lowest:
                lowest = candidate
        return max(0.0, min(self.x_max[i + 1], c * lowest))

    def forward(self, x_start: float, start: int, stop: int) -> list[float]:
        """x at grid points start..stop, greedy from x_start at ``start``."""
        x = x_start
        profile = [x]
        for i in range(start, stop):
            x = self.step(i, x)
            profile.append(x)
        return profile


class Trajectory:
    """A time scaling of ``path`` on (part of) a grid: s_grid (n+1,) rad, x_grid = sdot^2 (n+1,)
    (rad/s)^2 and u_grid = sddot (n,) rad/s^2, constant on each interval; time starts at 0 at s_grid[0].

    s(t) is piecewise quadratic, so sdot, qd = q' sdot and q are continuous; qdd = q' u + q'' sdot^2
    jumps where u does. Any (s, x, u) on a grid from ``path_grid`` (e.g. the oracle's) makes one.
    """

    def __init__(self, path: JointPath, s_grid: np.ndarray, x_grid: np.ndarray, u_grid: np.ndarray) -> None:
        self.path = path
        self.s_grid = np.asarray(s_grid, dtype=float)
        self.x_grid = np.asarray(x_grid, dtype=float)
        self.u_grid = np.asarray(u_grid, dtype=float)
        self.sdot_grid = np.sqrt(np.maximum(self.x_grid, 0.0))
        interval_time = 2.0 * np.diff(self.s_grid) / (self.sdot_grid[:-1] + self.sdot_grid[1:])
        self.t_grid = np.concatenate(([0.0], np.cumsum(interval_time)))

    @property
    def duration(self) -> float:
        """s."""
        return float(self.t_grid[-1])

    def _knots(self) -> tuple[np.ndarray, np.ndarray]:
        """The numbers of the path knots that lie on this grid, and their grid indices."""
        position = np.minimum(np.searchsorted(self.s_grid, self.path.knots), len(self.s_grid) - 1)
        on_grid = self.s_grid[position] == self.path.knots
        return np.flatnonzero(on_grid), position[on_grid]

    @property
    def knot_index(self) -> np.ndarray:
        """Grid indices of the path knots that lie on this grid."""
        return self._knots()[1]

    def piece(self, a: int, b: int) -> "Trajectory":
        """The part between grid indices a < b, its time starting at 0."""
        return Trajectory(self.path, self.s_grid[a : b + 1], self.x_grid[a : b + 1], self.u_grid[a:b])

    def joint_state(self, s: np.ndarray, sdot: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (n, nq) at path states s (rad), sdot (rad/s), u = sddot (rad/s^2), each (n,)."""
        q, dq_ds, d2q_ds2 = self.path.evaluate(s)
        return q, dq_ds * sdot[:, None], dq_ds * u[:, None] + d2q_ds2 * (sdot**2)[:, None]

    def waypoints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The "original" waypoints, at the path knots: t (K,) s, q, qd, qdd (K, nq).

        qdd uses the acceleration of the interval that starts at the knot (the last knot: that ends there).
        """
        knots, index = self._knots()
        u = self.u_grid[np.minimum(index, len(self.u_grid) - 1)]
        _, qd, qdd = self.joint_state(self.s_grid[index], self.sdot_grid[index], u)
        return self.t_grid[index], self.path.waypoints[knots], qd, qdd

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd (n, nq) at ``times`` (n,) s, clipped to [0, duration]; at a grid time qdd is
        that of the interval starting there."""
        return self.joint_state(*self.path_state(times))

    def path_state(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s (rad), sdot (rad/s) and u = sddot (rad/s^2), each (n,), at ``times`` (n,) s as in :meth:`sample`."""
        t = np.minimum(np.maximum(np.atleast_1d(np.asarray(times, dtype=float)), 0.0), self.t_grid[-1])
        i = np.minimum(np.maximum(np.searchsorted(self.t_grid, t, side="right") - 1, 0), len(self.u_grid) - 1)
        tau = t - self.t_grid[i]
        u, sdot_start = self.u_grid[i], self.sdot_grid[i]
        sdot = np.maximum(sdot_start + u * tau, 0.0)
        s = np.minimum(self.s_grid[i] + tau * (sdot_start + 0.5 * u * tau), self.s_grid[i + 1])
        return s, sdot, u


def _limit(name: str, value: np.ndarray, nq: int) -> np.ndarray:
    limit = np.broadcast_to(np.asarray(value, dtype=float), (nq,)).copy()
    if not np.all(np.isfinite(limit) & (limit > 0.0)):
        raise InputError(f"{name}: need {nq} positive finite values, got {value}")
    return limit


def _scaling(name: str, value: float | np.ndarray, n_intervals: int) -> np.ndarray:
    scale = np.asarray(value, dtype=float)
    if scale.ndim > 0 and scale.shape != (n_intervals,):
        raise InputError(f"{name}: need a number or one per grid interval ({n_intervals}), got shape {scale.shape}")
    if not np.all((scale > 0.0) & (scale <= 1.0)):
        raise InputError(f"{name}: need values in (0, 1], got {value}")
    return np.broadcast_to(scale, (n_intervals,)).astype(float)


def box_constraints(
    path: JointPath,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    velocity_scaling: float = 1.0,
    acceleration_scaling: float | np.ndarray = 1.0,
    grid_per_segment: int = GRID_PER_SEGMENT,
) -> tuple[PathConstraints, np.ndarray]:
    """The grid and limit rows of ``path``, and the per-interval acceleration scale (N,)."""
    grid = path_grid(path, grid_per_segment)
    velocity = _limit("velocity_limit", velocity_limit, path.nq) * _scaling("velocity_scaling", velocity_scaling, 1)[0]
    acceleration = _limit("acceleration_limit", acceleration_limit, path.nq)
    scale = _scaling("acceleration_scaling", acceleration_scaling, grid.n_intervals)
    return PathConstraints(grid, velocity, acceleration), scale


def trajectory_from_rest(limits: ScaledLimits, grid: PathGrid) -> Trajectory:
    """The time-optimal trajectory under ``limits``, from rest at the start to rest at the end."""
    x = np.array(limits.forward(0.0, 0, grid.n_intervals))
    return Trajectory(grid.path, grid.s, x, np.diff(x) / (2.0 * grid.delta))


def time_parameterize(
    path: JointPath,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    velocity_scaling: float = 1.0,
    acceleration_scaling: float | np.ndarray = 1.0,
    grid_per_segment: int = GRID_PER_SEGMENT,
) -> Trajectory:
    """Time-optimal trajectory along ``path`` under joint limits (rad/s, rad/s^2), at rest at both ends.

    MoveIt-style ``velocity_scaling`` and ``acceleration_scaling`` in (0, 1] multiply the limits;
    ``acceleration_scaling`` may also be an array with one factor per grid interval (N,).
    """
    constraints, scale = box_constraints(
        path, velocity_limit, acceleration_limit, velocity_scaling, acceleration_scaling, grid_per_segment
    )
    return trajectory_from_rest(constraints.at_scale(scale), constraints.grid)
