"""The windowed retimer (paper III-C, Fig. 4): at each waypoint, re-time the rest of the path with a
reduced acceleration and stream the next segment to the controller.

At knot k the controller picks a scale c of the acceleration limits for the segment k -> k+1 (the
paper's reduction of 0..50 %: c in [0.5, 1]); position and path velocity sdot_k at the knot carry
over. Like re-running the time parameterization of the remaining waypoints with
``acceleration_scaling = c`` from the current state (what the paper does with MoveIt before it sends
the next waypoints), the segment follows the greedy profile under the c-limits, clipped by the
scale-c controllable curve X^c (the backward pass over the whole path at scale c, computed once per
scale value and cached; everything else is computed once per path). A segment then costs
O(its grid intervals), and a constant scale c reproduces ``time_parameterize(...,
acceleration_scaling=c)`` exactly.

Feasibility first: after a higher scale the state can lie above X^c (too fast to stop in time
under the c-limits). The segment then brakes back toward X^c, using on each interval the smallest
scale sigma in [c, 1] that keeps the step feasible and inside the full-scale controllable set X^1:

    sigma     = min(1, max(c, x_i / xa_i, max_m (g_m x_i - X^1_{i+1}) / p_m)),
    x_{i+1}   = clip(X^c_{i+1},  max_m (g_m x_i - sigma p_m),  min(X^1_{i+1}, min_m (g_m x_i + sigma p_m)))

(rows p, g at full scale; xa_i: the acceleration bound of x_i, see ``parameterize``). Whenever
x_i <= X^c_i this is the ordinary step with sigma = c. The motion thus always respects the full joint
limits and stops at the end; ``Segment.applied_scale`` records sigma per interval.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from evoplan_cli.timing.parameterize import (
    GRID_PER_SEGMENT,
    PathGrid,
    ScaledLimits,
    Trajectory,
    box_constraints,
    trajectory_from_rest,
)
from evoplan_cli.timing.path import JointPath

MAX_CACHED_SCALE_ROWS = (
    64  # per retimer: (segment, scales) whose profile rows are kept (the preview asks two per segment)
)
STATE_TOLERANCE = 1e-9  # relative: a knot state this far above the controllable curve is rounding


class Segment(Trajectory):
    """Segment ``knot`` -> ``knot + 1`` of a retimed trajectory; its time starts at 0 at the knot.

    ``scale``: the requested acceleration scale; ``applied_scale`` (n,): the scale each grid interval
    was held to (above ``scale`` only where braking back into the controllable set needed it).
    """

    def __init__(
        self,
        path: JointPath,
        s_grid: np.ndarray,
        x_grid: np.ndarray,
        u_grid: np.ndarray,
        knot: int,
        scale: float,
        applied_scale: np.ndarray,
    ) -> None:
        super().__init__(path, s_grid, x_grid, u_grid)
        self.knot = knot
        self.scale = scale
        self.applied_scale = applied_scale

    @property
    def sdot_end(self) -> float:
        """Path velocity at knot ``knot + 1``, rad/s: the next segment starts from it."""
        return float(self.sdot_grid[-1])

    @property
    def fallback(self) -> bool:
        """Whether some interval needed more than the requested scale."""
        return bool(np.any(self.applied_scale > self.scale))


class SegmentRetimer(ABC):
    """What both retimers share: a path re-timed one segment k -> k+1 at a time from the path velocity at
    knot k, under one value per segment (an acceleration scale here, a shear budget in
    :class:`~evoplan_cli.timing.budget.BudgetRetimer`). A subclass sets ``path``, ``grid`` and
    ``_knot_index`` and implements ``_segment(k, x_k, value)`` with x_k = sdot_k^2; ``values`` names the
    values in messages."""

    values: str = "values"
    path: JointPath
    grid: PathGrid
    _knot_index: list[int]

    @property
    def n_segments(self) -> int:
        return len(self._knot_index) - 1

    @abstractmethod
    def _segment(self, k: int, x: float, value: float) -> Segment:
        """Segment k -> k+1 from x_k = sdot_k^2 (rad^2/s^2) at knot k under ``value``."""

    def segment(self, k: int, sdot_k: float, value: float) -> Segment:
        """Re-time segment k -> k+1 from path velocity ``sdot_k`` (rad/s) at knot k under ``value``."""
        return self._segment(k, float(sdot_k) ** 2, float(value))

    def run(self, values: np.ndarray) -> Trajectory:
        """The whole path from rest, segment k under ``values[k]`` (one per segment), as one trajectory."""
        values = np.asarray(values, dtype=float)
        if values.shape != (self.n_segments,):
            raise ValueError(f"{self.values}: need one per segment ({self.n_segments}), got shape {values.shape}")
        x_grid, x = [0.0], 0.0
        for k, value in enumerate(values.tolist()):
            x_grid.extend(self._segment(k, x, value).x_grid[1:].tolist())
            x = x_grid[-1]
        x_grid = np.array(x_grid)
        return Trajectory(self.path, self.grid.s, x_grid, np.diff(x_grid) / (2.0 * self.grid.delta))


class Retimer(SegmentRetimer):
    """Per-waypoint acceleration scaling along one path; same arguments as ``time_parameterize``.

    Scales are relative to the limits given here (after ``acceleration_scaling``). ``original`` is the
    trajectory at scale 1, as planned.
    """

    values = "scales"

    def __init__(
        self,
        path: JointPath,
        velocity_limit: np.ndarray,
        acceleration_limit: np.ndarray,
        velocity_scaling: float = 1.0,
        acceleration_scaling: float | np.ndarray = 1.0,
        grid_per_segment: int = GRID_PER_SEGMENT,
    ) -> None:
        self.constraints, self._base_scale = box_constraints(
            path, velocity_limit, acceleration_limit, velocity_scaling, acceleration_scaling, grid_per_segment
        )
        self.grid = self.constraints.grid
        self.path = path
        self._knot_index = self.grid.knot_index.tolist()
        self._delta = self.grid.delta
        self._limits: dict[float, ScaledLimits] = {}
        self._row_arrays: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._scale_rows: dict[tuple[int, bytes], dict[str, np.ndarray]] = {}  # (k, scales) -> their rows
        self._last_segment: tuple[tuple[int, float, float], Segment] | None = None  # (k, x, scale), segment
        self._full = self.limits(1.0)
        self._full_x_acceleration = (self._base_scale * self.constraints.x_acceleration).tolist()
        self.original = trajectory_from_rest(self._full, self.grid)

    def limits(self, scale: float) -> ScaledLimits:
        """The limits at ``scale`` with their controllable curve (cached per scale value)."""
        if scale not in self._limits:
            self._limits[scale] = self.constraints.at_scale(scale * self._base_scale)
        return self._limits[scale]

    def controllable(self, scale: float = 1.0) -> np.ndarray:
        """(N+1,) the largest x = sdot^2 at each grid point from which scale ``scale`` still stops at the end."""
        return np.array(self.limits(scale).x_max)

    def _brake(self, i: int, x: float, scale: float, target: float) -> tuple[float, float]:
        """One step from x above the scale curve: toward ``target`` with the least scale that stays controllable."""
        rows = list(zip(self.constraints.p_rows[i], self.constraints.g_rows[i]))
        base = self._base_scale[i]
        x_next_max = self._full.x_max[i + 1]
        needed = max((g * x - x_next_max) / p for p, g in rows) / base
        sigma = min(1.0, max(scale, x / self._full_x_acceleration[i], needed))
        c = sigma * base
        lowest = max(g * x - c * p for p, g in rows)
        highest = min(x_next_max, min(g * x + c * p for p, g in rows))
        return min(max(lowest, target), highest), sigma

    def _segment(self, k: int, x: float, scale: float) -> Segment:
        if not 0 <= k < self.n_segments:
            raise ValueError(f"segment {k}: the path has segments 0..{self.n_segments - 1}")
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"scale {scale}: need a value in (0, 1]")
        start, stop = self._knot_index[k], self._knot_index[k + 1]
        x_max = self._full.x_max[start]
        if x > x_max:
            if x > x_max * (1.0 + STATE_TOLERANCE) + STATE_TOLERANCE:
                sdot, sdot_max = math.sqrt(x), math.sqrt(x_max)
                raise ValueError(f"sdot {sdot:.6g} rad/s at knot {k} is above the controllable {sdot_max:.6g}")
            x = x_max
        reduced = self.limits(scale)
        profile, applied = [x], [scale] * (stop - start)
        for i in range(start, stop):
            if x <= reduced.x_max[i]:
                x = reduced.step(i, x)
            else:
                x, applied[i - start] = self._brake(i, x, scale, reduced.x_max[i + 1])
            profile.append(x)
        x_grid = np.array(profile)
        u_grid = np.diff(x_grid) / (2.0 * self._delta[start:stop])
        return Segment(self.path, self.grid.s[start : stop + 1], x_grid, u_grid, k, scale, np.array(applied))

    def profiles(self, k: int, x_start: np.ndarray, scales: np.ndarray) -> np.ndarray:
        """(m, n+1) x = sdot^2 of segment k (n grid intervals) for m (start x, scale) pairs at once: row j is
        exactly ``segment(k, sqrt(x_start[j]), scales[j]).x_grid``, the same operations elementwise."""
        return batched_profiles([(self, k, x_start, scales)])[0]

    def _profile_rows(self, k: int, x_start: np.ndarray, scales: np.ndarray) -> dict[str, np.ndarray]:
        """The per-row inputs of :func:`batched_profiles` for m (start x, scale) pairs of segment k (checked)."""
        if not 0 <= k < self.n_segments:
            raise ValueError(f"segment {k}: the path has segments 0..{self.n_segments - 1}")
        scales = np.asarray(scales, dtype=float)
        start = self._knot_index[k]
        x = np.asarray(x_start, dtype=float)
        x_max = self._full.x_max[start]
        if np.any(x > x_max * (1.0 + STATE_TOLERANCE) + STATE_TOLERANCE):
            sdot, sdot_max = math.sqrt(float(x.max())), math.sqrt(x_max)
            raise ValueError(f"sdot {sdot:.6g} rad/s at knot {k} is above the controllable {sdot_max:.6g}")
        key = (k, scales.tobytes())
        rows = self._scale_rows.get(key)
        if rows is None:
            rows = self._rows_at_scales(k, scales)
            if len(self._scale_rows) < MAX_CACHED_SCALE_ROWS:
                self._scale_rows[key] = rows
        return {"x": np.minimum(x, x_max), **rows}

    def _rows_at_scales(self, k: int, scales: np.ndarray) -> dict[str, np.ndarray]:
        """What :meth:`_profile_rows` gives besides the start states: per row, the arrays of its scale."""
        if np.any((scales <= 0.0) | (scales > 1.0)):
            raise ValueError(f"scales {scales}: need values in (0, 1]")
        start, stop = self._knot_index[k], self._knot_index[k + 1]
        m, base = len(scales), self._base_scale[start:stop]
        p_rows, g_rows = self._rows(start, stop)  # (n, M)
        return {
            "scales": scales,
            "reduced": np.array([self._x_max_row(float(c), start, stop) for c in scales]),  # (m, n+1) X^c
            "scaled": scales[:, None] * base,  # (m, n) the c of each interval, as ScaledLimits holds it
            "base": np.broadcast_to(base, (m, len(base))),
            "p": np.broadcast_to(p_rows, (m, *p_rows.shape)),
            "g": np.broadcast_to(g_rows, (m, *g_rows.shape)),
            "full_next": np.broadcast_to(self._full.x_max[start + 1 : stop + 1], (m, stop - start)),
            "x_acceleration": np.broadcast_to(self._full_x_acceleration[start:stop], (m, stop - start)),
        }

    def _x_max_row(self, scale: float, start: int, stop: int) -> np.ndarray:
        return np.array(self.limits(scale).x_max[start : stop + 1])

    def _rows(self, start: int, stop: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, M) the rows p, g of the intervals start..stop-1 as arrays (cached per segment)."""
        rows = self._row_arrays.get(start)
        if rows is None:
            constraints = self.constraints
            rows = self._row_arrays[start] = (
                np.array(constraints.p_rows[start:stop]),
                np.array(constraints.g_rows[start:stop]),
            )
        return rows

    def segment(self, k: int, sdot_k: float, scale: float) -> Segment:
        """Re-time segment k -> k+1 from path velocity ``sdot_k`` (rad/s) at knot k with acceleration ``scale``.

        The last segment is kept: the plan preview follows the path velocity with the same call that the
        executor then makes (one re-timing per decision, not two)."""
        key = (int(k), float(sdot_k) ** 2, float(scale))
        if self._last_segment is None or self._last_segment[0] != key:
            self._last_segment = (key, self._segment(*key))
        return self._last_segment[1]


def batched_profiles(requests: list[tuple[Retimer, int, np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """:meth:`Retimer.profiles` of several (retimer, segment k, start x, scales) at once, e.g. one per
    lock-step environment: the requests whose segments have as many grid intervals and constraint rows
    are stacked and stepped together, each row with its own retimer's arrays, so every row gets exactly
    the operations (hence the values) of its own ``profiles`` call."""
    inputs = [retimer._profile_rows(k, x, scales) for retimer, k, x, scales in requests]
    groups: dict[tuple[int, ...], list[int]] = {}
    for i, part in enumerate(inputs):
        groups.setdefault(part["p"].shape[1:], []).append(i)
    out: list[np.ndarray] = [np.empty(0)] * len(requests)
    for members in groups.values():
        stacked = {key: np.concatenate([inputs[i][key] for i in members]) for key in inputs[members[0]]}
        profile = _step_profiles(**stacked)
        bounds = np.cumsum([0] + [len(inputs[i]["x"]) for i in members])
        for i, a, b in zip(members, bounds[:-1], bounds[1:]):
            out[i] = profile[a:b]
    return out


def _step_profiles(
    x: np.ndarray,
    scales: np.ndarray,
    reduced: np.ndarray,
    scaled: np.ndarray,
    base: np.ndarray,
    p: np.ndarray,
    g: np.ndarray,
    full_next: np.ndarray,
    x_acceleration: np.ndarray,
) -> np.ndarray:
    """(m, n+1) the greedy profiles (module docstring) of m rows over n intervals: x (m,) start states,
    scales (m,), reduced (m, n+1) X^c, scaled and base (m, n), rows p, g (m, n, M), full_next (m, n) X^1
    at each interval's end, x_acceleration (m, n)."""
    profile = np.empty((len(x), reduced.shape[1]))
    profile[:, 0] = x
    for j in range(reduced.shape[1] - 1):
        p_j, g_j = p[:, j], g[:, j]
        c = scaled[:, j]
        lowest = (p_j + g_j * (x / c)[:, None]).min(axis=1)
        greedy = np.maximum(0.0, np.minimum(reduced[:, j + 1], c * lowest))
        braking = x > reduced[:, j]
        if braking.any():
            gx = g_j * x[:, None]
            needed = ((gx - full_next[:, j, None]) / p_j).max(axis=1) / base[:, j]
            sigma = np.minimum(1.0, np.maximum(np.maximum(scales, x / x_acceleration[:, j]), needed))
            c_brake = (sigma * base[:, j])[:, None]
            low = (gx - c_brake * p_j).max(axis=1)
            high = np.minimum(full_next[:, j], (gx + c_brake * p_j).min(axis=1))
            greedy = np.where(braking, np.minimum(np.maximum(low, reduced[:, j + 1]), high), greedy)
        x = profile[:, j + 1] = greedy
    return profile
