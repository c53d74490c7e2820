"""The shear-budget retimer: at each waypoint, re-time the rest of the path time-optimally under the
joint limits AND a shear budget |F_x|, |F_y| <= b for a known (identified) rigid payload.

The windowed retimer of :mod:`~evoplan_cli.timing.retime` with a force budget instead of an
acceleration scale. At knot k the controller picks the budget b_k = f_k * F_limit (a fraction f_k in
(0, 1]) for segment k -> k+1; position and path velocity carry over at the knot. The segment follows
the greedy (time-optimal) profile under the joint limits and |a u + b x + c| <= b_k at both ends of
each grid interval (:class:`~evoplan_cli.timing.shear.ShearConstraint`), clipped by the controllable
curve X^f of the whole path at that budget (the backward pass, once per budget value, cached), i.e.
as if the rest of the path were timed at budget b_k: the motion stays stoppable. A constant fraction
f reproduces the force-limited time-optimal profile on the grid (the ``oracle``'s problem, solved by
reachability instead of IPOPT).

Every row of interval i (joint accelerations at s_i and s_{i+1}: 2 nq rows; the two shear components
at s_i and s_{i+1}: 4 rows) reads ``lower_m <= alpha_m u_i + beta_m x_i <= upper_m``; with
x_{i+1} = x_i + 2 Delta_i u_i it bounds x_{i+1} between two parallel lines,

    g_m x_i + p_low_m <= x_{i+1} <= g_m x_i + p_up_m,   g_m = 1 - 2 Delta_i beta_m / alpha_m,

(p_low, p_up = 2 Delta_i (lower, upper) / alpha_m, swapped for alpha_m < 0), so both passes are
closed form, as in :mod:`~evoplan_cli.timing.parameterize` (TOPP-RA, Pham & Pham 2018):

- backward: X_N = 0, X_i = min(S_i, min_{g_m > 0} (X_{i+1} - p_low_m) / g_m), S_i the static bound
  (velocity limit, pure state rows, where a lower line crosses an upper one, where x_{i+1} >= 0
  stops being reachable);
- forward: x_{i+1} = min(X^f_{i+1}, min_m (g_m x_i + p_up_m)).

After a larger budget the state can lie above X^f (too fast to stop under the smaller budget). The
segment then brakes toward X^f under the rows of the largest budget (f = 1), inside its controllable
curve X^1: x_{i+1} = clip(X^f_{i+1}, max_m (g x_i + p_low), min(X^1_{i+1}, min_m (g x_i + p_up))),
so the motion always respects the joint limits, the full limit on the identified load, and stops at
the end; ``Segment.applied_scale`` is 1 on the braking intervals.

Gravity: where the static shear |c| of the identified load alone exceeds a budget, that point's
bound is |c| + GRAVITY_CLEARANCE_N (rest stays feasible; the oracle would be infeasible there).
"""

from __future__ import annotations

import math

import numpy as np

from evoplan_cli.timing.parameterize import ALPHA_MIN, Trajectory, path_grid
from evoplan_cli.timing.retime import STATE_TOLERANCE, Segment
from evoplan_cli.timing.shear import ShearConstraint
from evoplan_cli.timing.transfer import Transfer

PLANNING_MARGIN = 0.01  # budgets are planned 1 % tight, as the oracle's limit (grid-point rows, 1 kHz re-check)
GRAVITY_CLEARANCE_N = 0.1  # bound above the static shear where gravity alone exceeds the budget


class BandLimits:
    """The rows of every interval as bands of lines in (x_i, x_{i+1}) and their controllable curve.

    ``alpha``, ``beta``, ``lower``, ``upper`` (N, M): rows ``lower <= alpha u_i + beta x_i <= upper``
    (u rad/s^2, x (rad/s)^2); ``delta`` (N,) rad; ``x_velocity`` (N+1,) the velocity bound of x.
    ``x_max`` (list, N+1): the largest x at each grid point from which the path still stops at its end.
    """

    def __init__(
        self,
        delta: np.ndarray,
        alpha: np.ndarray,
        beta: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        x_velocity: np.ndarray,
    ) -> None:
        d = delta[:, None]
        moving = np.abs(alpha) >= ALPHA_MIN
        with np.errstate(divide="ignore", invalid="ignore"):
            safe = np.where(moving, alpha, 1.0)
            g = np.where(moving, 1.0 - 2.0 * d * beta / safe, 0.0)
            first, second = 2.0 * d * lower / safe, 2.0 * d * upper / safe
            p_low = np.where(moving, np.minimum(first, second), -np.inf)
            p_up = np.where(moving, np.maximum(first, second), np.inf)
            state_beta = np.where(moving, 0.0, beta)
            state = np.where(
                state_beta > 0.0, upper / state_beta, np.where(state_beta < 0.0, lower / state_beta, np.inf)
            ).min(axis=1)
            slope = g[:, :, None] - g[:, None, :]  # lower line k above upper line j beyond their crossing
            gap = p_up[:, None, :] - p_low[:, :, None]
            crossing = np.where(slope > 0.0, gap / slope, np.inf).min(axis=(1, 2))
            nonnegative = np.where(g < 0.0, p_up / -g, np.inf).min(axis=1)
        static = np.minimum.reduce([x_velocity[:-1], state, crossing, nonnegative]).tolist()
        self.g, self.p_low, self.p_up = g, p_low, p_up
        # backward rows: only rising lower lines bound x_i through X_{i+1}, as x_i <= X_{i+1} w + q
        rising = g > 0.0
        w = np.where(rising, 1.0 / np.where(rising, g, 1.0), 0.0)
        q = np.where(rising, -np.where(rising, p_low, 0.0) * w, np.inf)
        x_max = [0.0] * (len(delta) + 1)
        bound = 0.0  # at rest at the end
        for i in range(len(delta) - 1, -1, -1):
            bound = max(min(static[i], float((bound * w[i] + q[i]).min())), 0.0)
            x_max[i] = bound
        self.x_max = x_max

    def highest(self, i: int, x: float) -> float:
        """The largest x_{i+1} the rows of interval i allow from x_i = x (unclipped)."""
        return float((self.g[i] * x + self.p_up[i]).min())

    def lowest(self, i: int, x: float) -> float:
        """The smallest x_{i+1} the rows of interval i allow from x_i = x."""
        return float((self.g[i] * x + self.p_low[i]).max())

    def step(self, i: int, x: float) -> float:
        """The greedy (time-optimal) x_{i+1} from x_i = x <= x_max[i]."""
        return max(0.0, min(self.x_max[i + 1], self.highest(i, x)))


class BudgetRetimer:
    """Per-waypoint shear budgets along one transfer for the payload whose ``shear`` is given (on the
    transfer's grid); budgets are fractions of ``limit_n`` (N), planned ``margin`` tight."""

    def __init__(
        self, transfer: Transfer, shear: ShearConstraint, limit_n: float, margin: float = PLANNING_MARGIN
    ) -> None:
        self.transfer, self.path = transfer, transfer.path
        self.grid = path_grid(transfer.path, transfer.grid_per_segment)
        if shear.a.shape != (len(self.grid.s), 2):
            raise ValueError(f"shear: given on {len(shear.a)} points, the grid has {len(self.grid.s)}")
        self.shear, self.limit_n, self.margin = shear, float(limit_n), float(margin)
        delta, dq, d2q = self.grid.delta, self.grid.dq_ds, self.grid.d2q_ds2
        d = delta[:, None]
        acc = np.asarray(transfer.acceleration_limit, dtype=float)
        self._joint = (
            np.hstack([dq[:-1], dq[1:] + 2.0 * d * d2q[1:]]),
            np.hstack([d2q[:-1], d2q[1:]]),
            np.tile(acc, 2) * np.ones((len(delta), 1)),
        )
        self._shear = (
            np.hstack([shear.a[:-1], shear.a[1:] + 2.0 * d * shear.b[1:]]),
            np.hstack([shear.b[:-1], shear.b[1:]]),
            np.hstack([shear.c[:-1], shear.c[1:]]),
        )
        with np.errstate(divide="ignore"):
            self._x_velocity = ((transfer.velocity_limit / np.abs(dq)) ** 2).min(axis=1)
        self._knot_index = self.grid.knot_index.tolist()
        self._limits: dict[float, BandLimits] = {}
        self._full = self.limits(1.0)

    @property
    def n_segments(self) -> int:
        return len(self._knot_index) - 1

    def budget_n(self, fraction: float) -> float:
        """The shear bound a budget fraction plans for, N."""
        return (1.0 - self.margin) * fraction * self.limit_n

    def limits(self, fraction: float) -> BandLimits:
        """The rows and controllable curve at budget ``fraction`` (cached per value)."""
        if fraction not in self._limits:
            alpha_j, beta_j, acc = self._joint
            alpha_s, beta_s, c = self._shear
            bound = np.maximum(self.budget_n(fraction), np.abs(c) + GRAVITY_CLEARANCE_N)
            self._limits[fraction] = BandLimits(
                self.grid.delta,
                np.hstack([alpha_j, alpha_s]),
                np.hstack([beta_j, beta_s]),
                np.hstack([-acc, -bound - c]),
                np.hstack([acc, bound - c]),
                self._x_velocity,
            )
        return self._limits[fraction]

    def controllable(self, fraction: float = 1.0) -> np.ndarray:
        """(N+1,) the largest x = sdot^2 at each grid point from which budget ``fraction`` still stops at the end."""
        return np.array(self.limits(fraction).x_max)

    def _segment(self, k: int, x: float, fraction: float) -> Segment:
        if not 0 <= k < self.n_segments:
            raise ValueError(f"segment {k}: the path has segments 0..{self.n_segments - 1}")
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"budget fraction {fraction}: need a value in (0, 1]")
        start, stop = self._knot_index[k], self._knot_index[k + 1]
        full, reduced = self._full, self.limits(fraction)
        if x > full.x_max[start]:
            if x > full.x_max[start] * (1.0 + STATE_TOLERANCE) + STATE_TOLERANCE:
                sdot, sdot_max = math.sqrt(x), math.sqrt(full.x_max[start])
                raise ValueError(f"sdot {sdot:.6g} rad/s at knot {k} is above the controllable {sdot_max:.6g}")
            x = full.x_max[start]
        profile, applied = [x], [fraction] * (stop - start)
        for i in range(start, stop):
            if x <= reduced.x_max[i]:
                x = reduced.step(i, x)
            else:  # brake back toward the budget's curve under the full budget
                highest = min(full.x_max[i + 1], full.highest(i, x))
                x = max(0.0, min(max(full.lowest(i, x), reduced.x_max[i + 1]), highest))
                applied[i - start] = 1.0
            profile.append(x)
        x_grid = np.array(profile)
        u_grid = np.diff(x_grid) / (2.0 * self.grid.delta[start:stop])
        return Segment(self.path, self.grid.s[start : stop + 1], x_grid, u_grid, k, fraction, np.array(applied))

    def segment(self, k: int, sdot_k: float, fraction: float) -> Segment:
        """Re-time segment k -> k+1 from path velocity ``sdot_k`` (rad/s) at knot k under budget ``fraction``."""
        return self._segment(k, float(sdot_k) ** 2, float(fraction))

    def run(self, fractions: np.ndarray) -> Trajectory:
        """The whole path from rest, segment k under ``fractions[k]`` (one per segment), as one trajectory."""
        fractions = np.asarray(fractions, dtype=float)
        if fractions.shape != (self.n_segments,):
            raise ValueError(f"fractions: need one per segment ({self.n_segments}), got shape {fractions.shape}")
        x_grid, x = [0.0], 0.0
        for k, fraction in enumerate(fractions.tolist()):
            x_grid.extend(self._segment(k, x, fraction).x_grid[1:].tolist())
            x = x_grid[-1]
        x = np.array(x_grid)
        return Trajectory(self.path, self.grid.s, x, np.diff(x) / (2.0 * self.grid.delta))
