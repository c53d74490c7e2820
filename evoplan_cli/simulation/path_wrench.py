"""The strut wrench and mount motion along a fixed joint path, evaluated a segment of ticks at a time.

Along q(s), with path velocity sdot and acceleration sddot, the sensor frame's spatial velocity is
v = V(s) sdot and its spatial acceleration a = V(s) sddot + A(s) sdot^2, with V = J q' and
A = J q'' + dJ/dt(q, q') q' depending on s only (FK(q, q', q'') gives both). The wrench that strut and
payload exert, f = Y (a - g) + v x* (Y v), is linear in the body's ten inertial parameters pi
(Pinocchio's ``bodyRegressor``), so the sensor reading is

    F(s, sdot, sddot) = Phi_0(s) pi + Phi_1(s) pi sddot + Phi_2(s) pi sdot^2,
    Phi_0 = -reg(0, -g(s)),   Phi_1 = -reg(0, V),   Phi_2 = -reg(V, A),

the same structure as :class:`~evoplan_cli.timing.shear.ShearConstraint`, and the mount's classical
acceleration is V_lin sddot + (A_lin + V_ang x V_lin) sdot^2 and its velocity V_lin sdot; the joint states
q, q' sdot and q' sddot + q'' sdot^2 ride along as further outputs of the same form. On each spline
segment of the path these coefficient functions are analytic in s; each is held as a Chebyshev series
fitted at Chebyshev points with Pinocchio, its degree raised until the series matches Pinocchio at the
midpoints between the nodes to ``FIT_TOLERANCE`` (relative to the largest coefficient). A segment of n
ticks then costs one product of an (n, 4 (degree + 1)) basis with the series contracted with the payload.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import pinocchio as pin

from evoplan_cli.plant import GRAVITY, Plant

FIT_TOLERANCE = 1e-12  # relative to the largest coefficient of the spline segment
DEGREES = (15, 23, 31, 47, 63)  # tried in turn on each spline segment
TERMS = 4  # multipliers 1, sddot, sdot^2, sdot
OUTPUTS = 30  # force (3) N, torque (3) N m, acceleration (3) m/s^2, velocity (3) m/s, q, qd, qdd (6 each)
PARAMETERS = 11  # the body's ten inertial parameters, then 1 (the payload-independent part)


class SplinePath(Protocol):
    """What the fit reads from a path (:class:`~evoplan_cli.timing.path.JointPath`)."""

    knots: np.ndarray

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def coefficient_functions(plant: Plant, path: SplinePath, s: np.ndarray) -> np.ndarray:
    """(n, TERMS, OUTPUTS, PARAMETERS) the exact coefficient functions at path coordinates ``s`` (n,), by
    Pinocchio: reading[o] = sum over terms t and parameters p of value[t, o, p] * multiplier_t * pi_p."""
    model, data, fid = plant.model, plant.data, plant.sensor_frame_id
    q, dq, ddq = path.evaluate(s)
    out = np.zeros((len(s), TERMS, OUTPUTS, PARAMETERS))
    zero = pin.Motion.Zero()
    for i in range(len(s)):
        pin.forwardKinematics(model, data, q[i], dq[i], ddq[i])
        gravity = pin.updateFramePlacement(model, data, fid).rotation.T @ GRAVITY
        v = pin.getFrameVelocity(model, data, fid, pin.LOCAL)
        a = pin.getFrameAcceleration(model, data, fid, pin.LOCAL)
        out[i, 0, :6, :10] = pin.bodyRegressor(zero, pin.Motion(gravity, np.zeros(3)))
        out[i, 1, :6, :10] = -pin.bodyRegressor(zero, v)
        out[i, 2, :6, :10] = -pin.bodyRegressor(v, a)
        out[i, 1, 6:9, 10] = v.linear
        out[i, 2, 6:9, 10] = a.linear + np.cross(v.angular, v.linear)
        out[i, 3, 9:12, 10] = v.linear
    out[:, 0, 12:18, 10] = q
    out[:, 3, 18:24, 10] = dq
    out[:, 1, 24:30, 10] = dq
    out[:, 2, 24:30, 10] = ddq
    return out


def _basis(x: np.ndarray, degree: int) -> np.ndarray:
    """(n, degree+1) Chebyshev polynomials T_0..T_degree at x in [-1, 1]."""
    basis = np.empty((degree + 1, len(x)))
    basis[0] = 1.0
    basis[1] = x
    for j in range(2, degree + 1):
        np.multiply(2.0 * x, basis[j - 1], out=basis[j])
        basis[j] -= basis[j - 2]
    return basis.T


class PathWrench:
    """Sensor wrench and mount motion of ``plant``'s sensor frame along ``path``, fitted lazily per
    spline segment; the payload enters through :meth:`evaluate`'s ``body``."""

    def __init__(self, plant: Plant, path: SplinePath) -> None:
        self.plant, self.path = plant, path
        self._series: dict[int, np.ndarray] = {}  # spline segment -> (degree+1, TERMS, OUTPUTS, PARAMETERS)
        self._contracted: dict[int, np.ndarray] = {}  # spline segment -> (TERMS (degree+1), OUTPUTS)
        self._parameters = np.full(PARAMETERS, np.nan)

    def _fit(self, k: int) -> np.ndarray:
        a, b = float(self.path.knots[k]), float(self.path.knots[k + 1])
        for degree in DEGREES:
            theta = np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)
            values = coefficient_functions(self.plant, self.path, 0.5 * (a + b) + 0.5 * (b - a) * np.cos(theta))
            flat = values.reshape(degree + 1, -1)
            series = (2.0 / (degree + 1)) * np.cos(np.outer(np.arange(degree + 1), theta)) @ flat
            series[0] *= 0.5
            check = np.cos(0.5 * (theta[:-1] + theta[1:]))  # between the nodes, where the error peaks
            exact = coefficient_functions(self.plant, self.path, 0.5 * (a + b) + 0.5 * (b - a) * check)
            error = np.abs(_basis(check, degree) @ series - exact.reshape(degree, -1)).max()
            if error <= FIT_TOLERANCE * max(1.0, np.abs(flat).max()):
                break
        return series.reshape(values.shape)

    def _segment_series(self, k: int) -> np.ndarray:
        """(degree+1, TERMS OUTPUTS) the series of segment k contracted with the current parameters."""
        contracted = self._contracted.get(k)
        if contracted is None:
            if k not in self._series:
                self._series[k] = self._fit(k)
            series = self._series[k]
            contracted = self._contracted[k] = (series @ self._parameters).reshape(len(series), -1)
        return contracted

    def evaluate(self, body: pin.Inertia, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> np.ndarray:
        """(n, OUTPUTS) force, torque (on the sensor, sensor frame), classical acceleration (gravity excluded)
        and velocity of the mount, sensor frame, then the joint states q, qd, qdd, at path states s (rad), sdot (rad/s), sddot (rad/s^2), each
        (n,), for strut + payload ``body`` (about the sensor origin, sensor frame)."""
        parameters = np.append(body.toDynamicParameters(), 1.0)
        if not np.array_equal(parameters, self._parameters):
            self._parameters, self._contracted = parameters, {}
        knots = self.path.knots
        s = np.asarray(s, dtype=float)
        multipliers = np.stack([np.ones_like(s), sddot, sdot * sdot, sdot], axis=1)
        segment = np.searchsorted(knots, s, side="right") - 1
        first, last = max(int(segment.min()), 0), min(int(segment.max()), len(knots) - 2)
        values = np.empty((len(s), TERMS, OUTPUTS))
        for k in range(first, last + 1):
            rows = slice(None) if first == last else (segment == k) | ((k == first) & (segment < k))
            if first != last and k == last:
                rows |= segment > k
            series = self._segment_series(k)
            a, b = knots[k], knots[k + 1]
            x = np.clip((2.0 * s[rows] - (a + b)) / (b - a), -1.0, 1.0)
            values[rows] = (_basis(x, len(series) - 1) @ series).reshape(-1, TERMS, OUTPUTS)
        return np.einsum("nt,nto->no", multipliers, values)
