"""The strut shear along a path as a constraint in canonical form, linear in the path timing.

Along a path q(s) with the path velocity sdot and acceleration sddot, qd = q' sdot and
qdd = q' sddot + q'' sdot^2. The strut wrench is affine in qdd and quadratic in qd, so at every grid
point s_i the shear (F_x, F_y) of a rigid payload is

    F_xy(s_i) = a_i sddot + b_i sdot^2 + c_i,

with c = F(q, 0, 0) (gravity), a = F(q, 0, q') - c and b = F(q, q', q'') - c: three batched
strut-wrench evaluations give the exact coefficients (no linearisation). Every consumer reduces to
this one form, as TOPP-RA's constraints do: the oracle imposes |F_xy| <= F_limit as linear rows in
(sddot, sdot^2), the plan preview and the training pool's feasibility filter evaluate it on retimed
segments. The payload's spatial inertia is an argument (the plant's kinematics only move the mount).

Like the joint acceleration rows of :mod:`~evoplan_cli.timing.parameterize`, an interval's shear is
checked at both of its ends (its sddot with sdot^2 at s_i and at s_{i+1}), where the joint
accelerations, hence the forces, peak.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from evoplan_cli.plant import Plant, mount_motion, wrench_from_motion
from evoplan_cli.timing.parameterize import PathGrid, Trajectory, path_grid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.reachability import IntervalRows
from evoplan_cli.timing.retime import Segment


def path_force(kinematics: Plant, grid: PathGrid, body: pin.Inertia) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a, b, c (N+1, 3) of the whole force F = a sddot + b sdot^2 + c (sensor frame, N) that the rigid
    ``body`` (spatial inertia about the sensor origin) exerts on the sensor at the points of ``grid``."""
    q, dq, ddq = grid.path.evaluate(grid.s)
    zero = np.zeros_like(q)

    def force(v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return wrench_from_motion(body, mount_motion(kinematics, q, v, a)).force

    c = force(zero, zero)
    return force(zero, dq) - c, force(dq, ddq) - c, c


PLANNING_MARGIN = 0.01  # force limits are planned 1 % tight: the grid-point rows then hold at 1 kHz


@dataclass(frozen=True)
class ShearConstraint:
    """F_xy = a sddot + b sdot^2 + c at the N+1 points of a path grid: a, b, c (N+1, 2) in N per
    (rad/s^2), N per (rad/s)^2 and N; ``knot_index`` (K,) the grid index of each path knot."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    knot_index: np.ndarray

    @classmethod
    def on_grid(cls, kinematics: Plant, grid: PathGrid, body: pin.Inertia) -> "ShearConstraint":
        """The shear of ``body`` (strut + payload about the sensor origin, sensor frame) on ``grid``;
        ``kinematics``: the arm model whose sensor frame carries it."""
        a, b, c = path_force(kinematics, grid, body)
        return cls(a=a[:, :2], b=b[:, :2], c=c[:, :2], knot_index=grid.knot_index)

    def interval_peaks(self, start: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(..., n) peak max(|F_x|, |F_y|) (N) on the n intervals from grid index ``start``, with path
        states x = sdot^2 (..., n+1) (rad/s)^2 and controls u = sddot (..., n) rad/s^2 (leading axes: a batch)."""
        i = start + np.arange(u.shape[-1])
        begin = self.c[i] + self.a[i] * u[..., None] + self.b[i] * x[..., :-1, None]
        end = self.c[i + 1] + self.a[i + 1] * u[..., None] + self.b[i + 1] * x[..., 1:, None]
        return np.maximum(np.abs(begin).max(axis=-1), np.abs(end).max(axis=-1))

    def segment_peak(self, segment: Segment) -> float:
        """Peak shear of one retimed segment, N."""
        return float(self.interval_peaks(int(self.knot_index[segment.knot]), segment.x_grid, segment.u_grid).max())

    def profile(self, trajectory: Trajectory) -> np.ndarray:
        """(K-1,) peak shear in each path segment of a whole-path trajectory on the grid, N."""
        peaks = self.interval_peaks(0, trajectory.x_grid, trajectory.u_grid)
        return np.maximum.reduceat(peaks, self.knot_index[:-1])


def force_limited_rows(
    s: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    acceleration_limit: np.ndarray,
    shear: ShearConstraint,
    force_limit_n: float | np.ndarray,
) -> IntervalRows:
    """The rows of the force-limited problem on grid ``s`` (N+1,): |q' u + q'' x| <= a_max (rad/s^2) and
    |a u + b x + c| <= F_limit (N; a number, or (N+1, 2) per grid point and axis) at both ends of every
    interval, (N, 2 (nq + 2))."""
    acceleration = np.broadcast_to(acceleration_limit, dq.shape)
    return IntervalRows.at_both_ends(
        np.diff(s),
        np.hstack([dq, shear.a]),
        np.hstack([ddq, shear.b]),
        np.hstack([-acceleration, -force_limit_n - shear.c]),
        np.hstack([acceleration, force_limit_n - shear.c]),
    )


@dataclass(frozen=True)
class ShearProfile:
    """The shear coefficients of one payload on a fine grid ``s`` (N+1,) rad of a path, anywhere on the path
    by linear interpolation between its points (for motions off the retimer's grid, e.g. a shaped one)."""

    s: np.ndarray
    shear: ShearConstraint

    @classmethod
    def on_path(cls, kinematics: Plant, path: JointPath, body: pin.Inertia, per_segment: int) -> "ShearProfile":
        """The shear of ``body`` on ``path`` with ``per_segment`` grid intervals between knots."""
        grid = path_grid(path, per_segment)
        return cls(grid.s, ShearConstraint.on_grid(kinematics, grid, body))

    def coefficients(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """a, b, c (n, 2) at the path positions ``s`` (n,) rad."""

        def at(values: np.ndarray) -> np.ndarray:
            return np.stack([np.interp(s, self.s, values[:, j]) for j in range(values.shape[1])], axis=1)

        return at(self.shear.a), at(self.shear.b), at(self.shear.c)

    def interval_peaks(self, s: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(n,) peak max(|F_x|, |F_y|) (N) on each interval of a motion through the points ``s`` (n+1,) rad
        with x = sdot^2 ``x`` (n+1,) there, followed with constant sddot between them: at both ends of
        the interval (one at rest, ds = 0: its static shear)."""
        s, x = np.asarray(s, dtype=float), np.asarray(x, dtype=float)
        a, b, c = self.coefficients(s)
        ds = np.diff(s)
        moving = ds > 1e-12
        u = (np.where(moving, np.diff(x) / (2.0 * np.where(moving, ds, 1.0)), 0.0))[:, None]
        begin = a[:-1] * u + b[:-1] * x[:-1, None] + c[:-1]
        end = a[1:] * u + b[1:] * x[1:, None] + c[1:]
        return np.maximum(np.abs(begin).max(axis=1), np.abs(end).max(axis=1))
