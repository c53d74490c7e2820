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

The rows (joint accelerations and the two shear components at both ends of every grid interval,
:func:`~evoplan_cli.timing.shear.force_limited_rows`) and both passes are those of the ``oracle``'s
TOPP-RA (:mod:`~evoplan_cli.timing.reachability`, :class:`~evoplan_cli.timing.reachability.Bands`): the
backward pass gives the controllable curve X^f of a budget, the forward step from x_i is
x_{i+1} = min(X^f_{i+1}, min_m (g_m x_i + p_up_m)).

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
from dataclasses import dataclass

import numpy as np

from evoplan_cli.timing.parameterize import Trajectory, path_grid
from evoplan_cli.timing.reachability import Bands, velocity_bound
from evoplan_cli.timing.retime import STATE_TOLERANCE, Segment, SegmentRetimer
from evoplan_cli.timing.shaping import SAMPLE_S, Shaper, TimeLaw, shaped_law, shaped_piece
from evoplan_cli.timing.shear import PLANNING_MARGIN, ShearConstraint, ShearProfile, force_limited_rows
from evoplan_cli.timing.transfer import Transfer

GRAVITY_CLEARANCE_N = 0.1  # bound above the static shear where gravity alone exceeds the budget
WEIGHT_ITERATIONS = 8  # passes of :func:`shaped_weights`


class BudgetRetimer(SegmentRetimer):
    """Per-waypoint shear budgets along one transfer for the payload whose ``shear`` is given (on the
    transfer's grid); budgets are fractions of ``limit_n`` (N), planned ``margin`` tight."""

    values = "fractions"

    def __init__(
        self,
        transfer: Transfer,
        shear: ShearConstraint,
        limit_n: float,
        margin: float = PLANNING_MARGIN,
    ) -> None:
        self.transfer, self.path = transfer, transfer.path
        self.grid = path_grid(transfer.path, transfer.grid_per_segment)
        if shear.a.shape != (len(self.grid.s), 2):
            raise ValueError(f"shear: given on {len(shear.a)} points, the grid has {len(self.grid.s)}")
        self.shear, self.limit_n, self.margin = shear, float(limit_n), float(margin)
        self.weights: dict[float, np.ndarray] = {}  # per budget fraction: factors on its bound per grid point
        self._x_velocity = velocity_bound(self.grid.dq_ds, transfer.velocity_limit)
        self._knot_index = self.grid.knot_index.tolist()
        self._limits: dict[float, Bands] = {}
        self._full = self.limits(1.0)

    def set_weights(self, fraction: float, weights: np.ndarray) -> None:
        """Scale the bound of budget ``fraction`` by ``weights`` (N+1,) in (0, 1] per grid point (default 1)."""
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (len(self.grid.s),) or not np.all((weights > 0) & (weights <= 1)):
            raise ValueError(f"weights: need one in (0, 1] per grid point ({len(self.grid.s)})")
        self.weights[fraction] = weights
        self._limits.pop(fraction, None)
        if fraction == 1.0:
            self._full = self.limits(1.0)

    def budget_n(self, fraction: float) -> float:
        """The shear bound a budget fraction plans for, N."""
        return (1.0 - self.margin) * fraction * self.limit_n

    def limits(self, fraction: float) -> Bands:
        """The rows and controllable curve at budget ``fraction`` (cached per value)."""
        if fraction not in self._limits:
            budget = self.budget_n(fraction) * self.weights.get(fraction, np.ones(len(self.grid.s)))[:, None]
            bound = np.maximum(budget, np.abs(self.shear.c) + GRAVITY_CLEARANCE_N)
            grid, tr = self.grid, self.transfer
            rows = force_limited_rows(grid.s, grid.dq_ds, grid.d2q_ds2, tr.acceleration_limit, self.shear, bound)
            self._limits[fraction] = Bands(rows, self._x_velocity)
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


@dataclass(frozen=True)
class ShapedState:
    """Where a shaped budget motion stands at knot ``k``: the raw (unshaped) profile planned so far on the
    retimer's grid, ``raw_x`` (x = sdot^2 up to raw knot ``raw_k``), and the time ``t`` (s) at which
    the shaped motion reaches knot k with x = ``x``."""

    k: int
    raw_k: int
    raw_x: tuple[float, ...]
    t: float
    x: float


@dataclass(frozen=True)
class ShapedStep:
    """Segment ``piece`` (knot k -> k+1 of the shaped motion) under one budget fraction, the state at
    knot k+1 after it, and the predicted peak rigid shear (N) of the piece (on the fine profile)."""

    piece: Trajectory
    after: ShapedState
    planned_peak_n: float


def shaped_weights(
    retimer: BudgetRetimer, shaper: Shaper, fine: ShearProfile, fraction: float, iterations: int = WEIGHT_ITERATIONS
) -> None:
    """Set the weights of budget ``fraction`` of ``retimer`` (:meth:`BudgetRetimer.set_weights`) under which
    its motion at that constant budget, passed through ``shaper``, keeps its rigid shear (on ``fine``)
    within the budget; below the full budget's weighted bound at every grid point (set the full budget's
    first).

    The shaped motion's rigid shear is not the raw one's (the path coefficients and sdot change over the
    shaper's duration: 17 % over the raw budget at 4.89 kg on the meander). Iteration: time the whole
    path at the budget under the current weights, shape it, sample it every
    :data:`~evoplan_cli.timing.shaping.SAMPLE_S` and evaluate its rigid shear at both ends of every
    sample interval; an interval ending at time t over the budget by the ratio r mixes the raw motion
    between t - (shaper's duration) and t, so every grid point the raw motion passes in that window has
    its weight divided by the largest such r; until no interval is over (or ``iterations`` passes).
    """
    full = retimer.weights.get(1.0, np.ones(len(retimer.grid.s)))
    weights, target, grid_s = np.minimum(1.0, full / fraction), retimer.budget_n(fraction), retimer.grid.s
    for _ in range(iterations):
        retimer.set_weights(fraction, weights)
        raw = retimer.run(np.full(retimer.n_segments, fraction))
        law = TimeLaw(raw.s_grid, raw.x_grid)
        t = np.arange(0.0, law.duration + shaper.duration + SAMPLE_S, SAMPLE_S)
        s, sdot = shaped_law(law, shaper, t)
        ratio = fine.interval_peaks(s, sdot**2) / target
        if ratio.max(initial=0.0) <= 1.0:
            return
        lo, hi = law.at(t[1:] - shaper.duration)[0], law.at(t[1:])[0]  # raw positions mixed into interval j
        inside = (grid_s[None, :] >= lo[:, None] - 1e-9) & (grid_s[None, :] <= hi[:, None] + 1e-9)
        over = np.where(inside, ratio[:, None], 0.0).max(axis=0)
        weights = weights / np.maximum(over, 1.0)
    retimer.set_weights(fraction, weights)


class ShapedBudget:
    """The budget retimer's motion passed through an input shaper (:mod:`~evoplan_cli.timing.shaping`),
    one shaped segment at a time.

    The raw motion is the budget retimer's (each raw segment under the fraction chosen when it is
    planned); the shaped motion lags it by at most the shaper's duration. Segment k of the shaped motion
    needs the raw one up to the time the shaped one reaches knot k+1: the raw segments not yet planned
    are planned under segment k's fraction (so a budget acts on the raw motion a fraction of a segment
    ahead of the shaped knot where it was chosen). Each budget's bound is re-weighted along the path
    (:func:`shaped_weights`, on the first use of the budget) so that the shaped motion at that constant
    budget keeps its rigid shear within it. ``fine``: the identified load's shear, for the weights and
    the pieces' predicted peaks. ``retimer`` is re-weighted in place.
    """

    def __init__(self, retimer: BudgetRetimer, shaper: Shaper, fine: ShearProfile) -> None:
        self.retimer, self.shaper, self.fine = retimer, shaper, fine
        shaped_weights(retimer, shaper, fine, 1.0)
        self.n_segments = retimer.n_segments
        self._knot_s = retimer.grid.s[retimer.grid.knot_index]

    def start(self) -> ShapedState:
        return ShapedState(0, 0, (0.0,), 0.0, 0.0)

    def step(self, state: ShapedState, fraction: float) -> ShapedStep:
        """Shaped segment ``state.k`` under budget ``fraction`` (raw segments planned as needed)."""
        retimer, k = self.retimer, state.k
        if fraction not in retimer.weights:
            shaped_weights(retimer, self.shaper, self.fine, fraction)
        raw_x, raw_k = list(state.raw_x), state.raw_k
        s_to = float(self._knot_s[k + 1])
        grid = retimer.grid
        while raw_k < self.n_segments:
            if raw_k > 0:
                law = TimeLaw(grid.s[: len(raw_x)], np.array(raw_x))
                s_now, _ = shaped_law(law, self.shaper, np.array([law.duration]))
                if s_now[0] >= s_to:
                    break
            segment = retimer.segment(raw_k, math.sqrt(raw_x[-1]), fraction)
            raw_x.extend(segment.x_grid[1:].tolist())
            raw_k += 1
        law = TimeLaw(grid.s[: len(raw_x)], np.array(raw_x))
        piece, t_end = shaped_piece(retimer.path, law, self.shaper, state.t, float(self._knot_s[k]), s_to, state.x)
        after = ShapedState(k + 1, raw_k, tuple(raw_x), t_end, float(piece.x_grid[-1]))
        return ShapedStep(piece, after, float(self.fine.interval_peaks(piece.s_grid, piece.x_grid).max(initial=0.0)))
