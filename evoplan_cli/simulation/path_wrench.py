"""The strut wrench and mount motion along a fixed joint path, evaluated a segment of ticks at a time.

Along q(s), with path velocity sdot and acceleration sddot, the sensor frame's spatial velocity is
v = V(s) sdot and its spatial acceleration a = V(s) sddot + A(s) sdot^2, with V = J q' and
A = J q'' + dJ/dt(q, q') q' depending on s only (FK(q, q', q'') gives both). The wrench that strut and
payload exert, f = Y (a - g) + v x* (Y v), is linear in the body's ten inertial parameters pi
(:func:`body_regressor`, Pinocchio's ``bodyRegressor`` for a batch), so the sensor reading is

    F(s, sdot, sddot) = Phi_0(s) pi + Phi_1(s) pi sddot + Phi_2(s) pi sdot^2,
    Phi_0 = reg(0, g(s)),   Phi_1 = -reg(0, V),   Phi_2 = -reg(V, A),

the same structure as :class:`~evoplan_cli.timing.shear.ShearConstraint`; the mount's classical
acceleration is V_lin sddot + (A_lin + V_ang x V_lin) sdot^2, its velocity V_lin sdot, and the joint
states q, q' sdot, q' sddot + q'' sdot^2 are of the same form. On each spline segment of the path these
coefficient functions are analytic in s; each is held as a Chebyshev series interpolating Pinocchio's
values at Chebyshev points, its degree raised until the last two coefficients are below
``TAIL_TOLERANCE`` of the largest (the truncation error is then of that size; the tests re-check the
wrench against Pinocchio off the nodes). A segment of n ticks then costs one (n, degree+1) basis times the
series contracted with the payload. The series depend on the kinematics only: plants with the same arm
share them (:func:`fitted_series`).
"""

from __future__ import annotations

from typing import Protocol
from weakref import WeakKeyDictionary

import numpy as np
import pinocchio as pin

from evoplan_cli.plant import GRAVITY, Plant
from evoplan_cli.plant.strut_wrench import cross

TAIL_TOLERANCE = 1e-11  # relative to the largest coefficient of the spline segment (forces to ~1e-9 N)
DEGREES = (7, 11, 15, 23, 31, 47, 63)  # tried in turn on each spline segment
TERMS = 4  # multipliers 1, sddot, sdot^2, sdot
OUTPUTS = 30  # force (3) N, torque (3) N m, acceleration (3) m/s^2, velocity (3) m/s, q, qd, qdd (6 each)
# The payload-independent coefficients: (term, first output) of each 3- or 6-wide block, in storage order.
_MOTION_BLOCKS = ((1, 6, 3), (2, 6, 3), (3, 9, 3), (0, 12, 6), (3, 18, 6), (1, 24, 6), (2, 24, 6))
_MOTION_DESTINATION = np.concatenate([t * OUTPUTS + o + np.arange(w) for t, o, w in _MOTION_BLOCKS])
_REGRESSOR_SIZE = 3 * 6 * 10  # terms 0..2, force and torque, ten parameters


class SplinePath(Protocol):
    """What the fit reads from a path (:class:`~evoplan_cli.timing.path.JointPath`)."""

    knots: np.ndarray

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _skew(x: np.ndarray) -> np.ndarray:
    """(N,3,3) [x]_x for (N,3) x."""
    out = np.zeros((*x.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -x[..., 2], x[..., 1], -x[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = x[..., 2], -x[..., 1], x[..., 0]
    return out


def _inertia_regressor(linear: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """(N,6,10) R with Y m = R pi for spatial motions m = (linear, angular) (N,3), pi = (m, m c, I_origin)
    in Pinocchio's order (Ixx, Ixy, Iyy, Ixz, Iyz, Izz): f_lin = m l + w x (m c), f_ang = (m c) x l + I w."""
    out = np.zeros((len(linear), 6, 10))
    out[:, :3, 0] = linear
    out[:, :3, 1:4] = _skew(angular)
    out[:, 3:, 1:4] = -_skew(linear)
    wx, wy, wz = angular[:, 0], angular[:, 1], angular[:, 2]
    out[:, 3, 4], out[:, 3, 5], out[:, 3, 7] = wx, wy, wz
    out[:, 4, 5], out[:, 4, 6], out[:, 4, 8] = wx, wy, wz
    out[:, 5, 7], out[:, 5, 8], out[:, 5, 9] = wx, wy, wz
    return out


def body_regressor(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """(N,6,10) Pinocchio's ``bodyRegressor`` for (N,6) spatial velocities and accelerations (linear first):
    Y a + v x* (Y v) = R pi."""
    regressor = _inertia_regressor(acceleration[:, :3], acceleration[:, 3:])
    momentum = _inertia_regressor(velocity[:, :3], velocity[:, 3:])
    dual = np.zeros((len(velocity), 6, 6))  # v x*: [w]x on both parts, plus [v_lin]x from the linear part
    dual[:, :3, :3] = dual[:, 3:, 3:] = _skew(velocity[:, 3:])
    dual[:, 3:, :3] = _skew(velocity[:, :3])
    return regressor + dual @ momentum


def coefficient_functions(plant: Plant, path: SplinePath, s: np.ndarray) -> np.ndarray:
    """(n, 180 + 33) the coefficient functions at path coordinates ``s`` (n,), by Pinocchio's forward
    kinematics: the regressors Phi_0..2 of force and torque (3, 6, 10), then the payload-independent
    blocks of ``_MOTION_BLOCKS``."""
    model, data, fid = plant.model, plant.data, plant.sensor_frame_id
    q, dq, ddq = path.evaluate(s)
    n = len(s)
    rotation, motion = np.empty((n, 3, 3)), np.empty((n, 2, 6))
    for i in range(n):
        pin.forwardKinematics(model, data, q[i], dq[i], ddq[i])
        rotation[i] = pin.updateFramePlacement(model, data, fid).rotation
        motion[i, 0] = pin.getFrameVelocity(model, data, fid, pin.LOCAL).vector
        motion[i, 1] = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).vector
    v, a = motion[:, 0], motion[:, 1]
    gravity = np.zeros((n, 6))
    gravity[:, :3] = np.einsum("nji,j->ni", rotation, GRAVITY)
    zero = np.zeros_like(v)
    regressors = np.stack([body_regressor(zero, gravity), -body_regressor(zero, v), -body_regressor(v, a)], axis=1)
    accel = a[:, :3] + cross(v[:, 3:], v[:, :3])
    blocks = (v[:, :3], accel, v[:, :3], q, dq, dq, ddq)
    return np.hstack([regressors.reshape(n, -1), *blocks])


def _fit(plant: Plant, path: SplinePath, k: int) -> np.ndarray:
    """(degree+1, 213) the Chebyshev series of spline segment k's coefficient functions."""
    a, b = float(path.knots[k]), float(path.knots[k + 1])
    for degree in DEGREES:
        theta = np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)
        values = coefficient_functions(plant, path, 0.5 * (a + b) + 0.5 * (b - a) * np.cos(theta))
        series = (2.0 / (degree + 1)) * np.cos(np.outer(np.arange(degree + 1), theta)) @ values
        series[0] *= 0.5
        if np.abs(series[-2:]).max() <= TAIL_TOLERANCE * max(1.0, np.abs(series).max()):
            break
    return series


_SHARED: WeakKeyDictionary = WeakKeyDictionary()  # path -> {kinematics fingerprint: {segment: series}}


def kinematics_fingerprint(plant: Plant) -> bytes:
    """What the sensor frame's motion depends on: joint types, joint placements, the sensor frame."""
    model = plant.model
    placements = [m.homogeneous.ravel() for m in model.jointPlacements]
    sensor = model.frames[plant.sensor_frame_id]
    types = ",".join(joint.shortname() for joint in model.joints).encode()
    return types + np.concatenate([*placements, sensor.placement.homogeneous.ravel(), [sensor.parentJoint]]).tobytes()


def fitted_series(plant: Plant, path: SplinePath) -> dict[int, np.ndarray]:
    """The series of ``path`` per spline segment (filled lazily), shared by every plant with the same kinematics."""
    return _SHARED.setdefault(path, {}).setdefault(kinematics_fingerprint(plant), {})


def _basis(x: np.ndarray, degree: int) -> np.ndarray:
    """(n, degree+1) Chebyshev polynomials T_0..T_degree at x in [-1, 1]."""
    basis = np.empty((degree + 1, len(x)))
    basis[0] = 1.0
    basis[1] = x
    twice = 2.0 * x
    for j in range(2, degree + 1):
        np.multiply(twice, basis[j - 1], out=basis[j])
        basis[j] -= basis[j - 2]
    return basis.T


class PathWrench:
    """Sensor wrench, mount motion and joint states of ``plant``'s arm along ``path``, fitted lazily per
    spline segment; the payload enters through :meth:`evaluate`'s ``body``."""

    def __init__(self, plant: Plant, path: SplinePath) -> None:
        self.plant, self.path = plant, path
        self._series = fitted_series(plant, path)
        self._contracted: dict[int, np.ndarray] = {}  # spline segment -> (degree+1, TERMS OUTPUTS)
        self._parameters = np.full(10, np.nan)

    def _segment_series(self, k: int) -> np.ndarray:
        """(degree+1, TERMS OUTPUTS) the series of segment k contracted with the current parameters."""
        contracted = self._contracted.get(k)
        if contracted is None:
            series = self._series.get(k)
            if series is None:
                series = self._series[k] = _fit(self.plant, self.path, k)
            contracted = np.zeros((len(series), TERMS, OUTPUTS))
            contracted[:, :3, :6] = series[:, :_REGRESSOR_SIZE].reshape(-1, 3, 6, 10) @ self._parameters
            contracted = contracted.reshape(len(series), -1)
            contracted[:, _MOTION_DESTINATION] = series[:, _REGRESSOR_SIZE:]
            self._contracted[k] = contracted
        return contracted

    def evaluate(self, body: pin.Inertia, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> np.ndarray:
        """(n, OUTPUTS) force, torque (on the sensor, sensor frame), classical acceleration (gravity excluded)
        and velocity of the mount, sensor frame, then the joint states q, qd, qdd, at path states s (rad),
        sdot (rad/s), sddot (rad/s^2), each (n,), for strut + payload ``body`` (about the sensor origin,
        sensor frame)."""
        multipliers = self._multipliers(body, sdot, sddot)
        values = np.empty((len(multipliers), TERMS * OUTPUTS))
        for k, rows, basis in self._bases(s):
            values[rows] = basis @ self._segment_series(k)
        return np.einsum("nt,nto->no", multipliers, values.reshape(-1, TERMS, OUTPUTS))

    def last_ticks(
        self, body: pin.Inertia, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray, weights: np.ndarray, last: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What a run needs of n ticks without keeping them: (n, 2) the lateral force F_x, F_y (N, sensor
        frame) at every tick, (OUTPUTS,) the sum over the ticks of :meth:`evaluate`'s rows weighted by
        ``weights`` (n,) (e.g. a low-pass filter's impulse response), and (last, OUTPUTS) :meth:`evaluate`'s
        last ``last`` rows. Same arguments as :meth:`evaluate`; the products contract the basis first, so a
        segment costs O(n degree) rather than O(n degree OUTPUTS)."""
        multipliers = self._multipliers(body, sdot, sddot)
        n = len(multipliers)
        lateral, total, tail = np.empty((n, 2)), np.zeros(OUTPUTS), np.empty((last, TERMS * OUTPUTS))
        index = np.arange(n)
        for k, rows, basis in self._bases(s):
            series = self._segment_series(k)
            terms = series.reshape(-1, TERMS, OUTPUTS)
            on_rows = multipliers[rows]
            force = (basis @ terms[:, :3, :2].reshape(len(series), -1)).reshape(-1, 3, 2)
            lateral[rows] = np.einsum("nt,nto->no", on_rows[:, :3], force)
            total += np.einsum("td,dto->o", (weights[rows, None] * on_rows).T @ basis, terms)
            ticks = index[rows]
            in_tail = ticks >= n - last
            tail[ticks[in_tail] - (n - last)] = basis[in_tail] @ series
        return lateral, total, np.einsum("nt,nto->no", multipliers[n - last :], tail.reshape(-1, TERMS, OUTPUTS))

    def _multipliers(self, body: pin.Inertia, sdot: np.ndarray, sddot: np.ndarray) -> np.ndarray:
        """(n, TERMS) the multipliers 1, sddot, sdot^2, sdot of the ticks; contracts the series with ``body``'s
        inertial parameters when they changed."""
        parameters = body.toDynamicParameters()
        if not np.array_equal(parameters, self._parameters):
            self._parameters, self._contracted = parameters, {}
        multipliers = np.empty((len(sdot), TERMS))
        multipliers[:, 0], multipliers[:, 1], multipliers[:, 3] = 1.0, sddot, sdot
        np.multiply(sdot, sdot, out=multipliers[:, 2])
        return multipliers

    def _bases(self, s: np.ndarray) -> list[tuple[int, slice | np.ndarray, np.ndarray]]:
        """Per spline segment k that path states ``s`` (n,) visit: (k, the rows of s on it, their (rows,
        degree+1) Chebyshev basis)."""
        knots, top = self.path.knots, len(self.path.knots) - 2
        s = np.asarray(s, dtype=float)
        low = min(max(int(np.searchsorted(knots, s.min(), side="right")) - 1, 0), top)
        high = min(max(int(np.searchsorted(knots, s.max(), side="left")) - 1, 0), top)
        if high <= low:  # every tick on spline segment ``low`` (its end knots included)
            return [(low, slice(None), self._basis(low, s))]
        segment = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, top)
        return [(k, segment == k, self._basis(k, s[segment == k])) for k in np.unique(segment).tolist()]

    def _basis(self, k: int, s: np.ndarray) -> np.ndarray:
        """(n, degree+1) the Chebyshev basis of spline segment k's series at ``s`` (n,) inside it."""
        a, b = self.path.knots[k], self.path.knots[k + 1]
        x = np.clip((2.0 * s - (a + b)) / (b - a), -1.0, 1.0)
        return _basis(x, len(self._segment_series(k)) - 1)
