"""A smooth geometric joint path: a C2 cubic spline through the planner's waypoints.

The path is parameterised by the path coordinate s, the cumulative chord length of the waypoints in
joint space (rad, Euclidean norm over the joints), with one knot per waypoint:

    s_0 = 0,   s_k = s_{k-1} + ||q_k - q_{k-1}||,   length = s_{K-1}.

Natural end conditions (d2q/ds2 = 0 at both ends): the path starts and ends at rest, so only the
direction at the ends matters, and waypoints on a straight line give exactly that straight line with
|dq/ds| = 1. On segment k, with t = s - s_k and the knot curvatures M_k = d2q/ds2(s_k):

    q(s) = q_k + b_k t + M_k t^2 / 2 + (M_{k+1} - M_k) t^3 / (6 h_k),   h_k = s_{k+1} - s_k.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.errors import InputError

MIN_CHORD = 1e-9  # rad: shorter steps between consecutive waypoints are duplicates


def _natural_spline_curvatures(h: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Knot curvatures M (K, nq) of the natural cubic spline, by the Thomas algorithm.

    Interior rows: h_{k-1} M_{k-1} + 2 (h_{k-1} + h_k) M_k + h_k M_{k+1} = 6 (slope_k - slope_{k-1}),
    with M_0 = M_{K-1} = 0. The tridiagonal matrix is the same for every joint, so each sweep step
    updates all joints at once (plain Python floats: the sweeps are sequential and short).
    """
    curvature = np.zeros_like(waypoints)
    if len(waypoints) == 2:
        return curvature
    slope = np.diff(waypoints, axis=0) / h[:, None]
    rhs = (6.0 * np.diff(slope, axis=0)).tolist()  # (K-2) rows of nq
    h = h.tolist()
    upper = [0.0] * len(rhs)  # the eliminated matrix: unit diagonal, these above it
    pivot = 2.0 * (h[0] + h[1])
    upper[0] = h[1] / pivot
    rhs[0] = [r / pivot for r in rhs[0]]
    for i in range(1, len(rhs)):  # forward elimination of the lower diagonal h[i]
        pivot = 2.0 * (h[i] + h[i + 1]) - h[i] * upper[i - 1]
        upper[i] = h[i + 1] / pivot
        rhs[i] = [(r - h[i] * r_before) / pivot for r, r_before in zip(rhs[i], rhs[i - 1])]
    for i in range(len(rhs) - 2, -1, -1):  # back substitution
        rhs[i] = [r - upper[i] * m_after for r, m_after in zip(rhs[i], rhs[i + 1])]
    curvature[1:-1] = rhs
    return curvature


class JointPath:
    """C2 cubic spline q(s) through K waypoints (K, nq), s = chord length in joint space (rad)."""

    def __init__(self, waypoints: np.ndarray) -> None:
        waypoints = np.array(waypoints, dtype=float)
        if waypoints.ndim != 2 or len(waypoints) < 2 or not np.all(np.isfinite(waypoints)):
            raise InputError(f"waypoints: need a finite (K >= 2, nq) array, got shape {waypoints.shape}")
        h = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
        if np.any(h < MIN_CHORD):
            k = int(np.argmax(h < MIN_CHORD))
            raise InputError(f"waypoints: waypoints {k} and {k + 1} coincide (step {h[k]:.3g} rad)")
        self.waypoints = waypoints
        self.knots = np.concatenate(([0.0], np.cumsum(h)))  # (K,) rad
        self._h = h
        curvature = _natural_spline_curvatures(h, waypoints)
        # polynomial coefficients of segment k in t = s - s_k: q = c0 + c1 t + c2 t^2 + c3 t^3
        self._c0 = waypoints[:-1]
        self._c1 = np.diff(waypoints, axis=0) / h[:, None] - h[:, None] * (2.0 * curvature[:-1] + curvature[1:]) / 6.0
        self._c2 = curvature[:-1] / 2.0
        self._c3 = np.diff(curvature, axis=0) / (6.0 * h[:, None])

    @property
    def nq(self) -> int:
        return self.waypoints.shape[1]

    @property
    def length(self) -> float:
        """Path length s_{K-1}, rad."""
        return float(self.knots[-1])

    def evaluate(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q(s) (rad), dq/ds (rad/rad) and d2q/ds2 (1/rad) for s of any shape; s is clipped to [0, length].

        Returns arrays of shape ``s.shape + (nq,)``.
        """
        s = np.minimum(np.maximum(np.asarray(s, dtype=float), 0.0), self.knots[-1])  # np.clip, without its overhead
        segment = np.minimum(np.maximum(np.searchsorted(self.knots, s, side="right") - 1, 0), len(self._h) - 1)
        t = (s - self.knots[segment])[..., None]
        c1, c2, c3 = self._c1[segment], self._c2[segment], self._c3[segment]
        q = self._c0[segment] + t * (c1 + t * (c2 + t * c3))
        dq_ds = c1 + t * (2.0 * c2 + 3.0 * t * c3)
        d2q_ds2 = 2.0 * c2 + 6.0 * t * c3
        return q, dq_ds, d2q_ds2

    def third_derivative(self, s: np.ndarray | float) -> np.ndarray:
        """d3q/ds3 (1/rad^2), constant on each segment (the segment that starts at or before s)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.knots[-1])
        segment = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self._h) - 1)
        return 6.0 * self._c3[segment]
