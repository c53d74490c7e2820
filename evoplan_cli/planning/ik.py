"""Inverse kinematics for tool-down targets: damped least squares on the sensor frame's Jacobian.

The target pose is the sensor frame (strut mounting) at a world position with its z axis pointing
down (world -z) and a yaw about the vertical. The solver is the textbook Pinocchio one (CLIK): the
error is the SE(3) log of the sensor's pose relative to the target, in the sensor (LOCAL) frame,

    e = log6(oMs^-1 oMt),   J_e = -Jlog6(e^-1) J_LOCAL,   dq = -J_e^T (J_e J_e^T + lambda^2 I)^-1 e,

restarted from several seeds and kept inside the joint limits; optionally on the coordinates of a
joint subspace (the level-tool set, :mod:`~evoplan_cli.planning.level`). Every answer is verified by forward
kinematics; when no seed converges the solver raises :class:`IKError` with the reason, never returns
a wrong configuration.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
import pinocchio as pin

from evoplan_cli.planning.level import JointSubspace
from evoplan_cli.plant.model import Plant

#: Tool down: sensor x = world x, sensor z = world -z (a half turn about world x).
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


class IKError(RuntimeError):
    """No verified solution: the message says why (unreachable, limits, or every solution rejected)."""


def tool_down_pose(position_m: np.ndarray, yaw_rad: float = 0.0) -> pin.SE3:
    """World pose of the sensor frame at ``position_m`` with z down, turned by ``yaw_rad`` about world z."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return pin.SE3(yaw @ TOOL_DOWN, np.asarray(position_m, dtype=float))


def pose_error(plant: Plant, data: pin.Data, q: np.ndarray, target: pin.SE3) -> tuple[float, float]:
    """Position error (m) and rotation error (rad) of the sensor frame at q against ``target``, by FK."""
    pin.framesForwardKinematics(plant.model, data, q)
    placement = data.oMf[plant.sensor_frame_id]
    position = float(np.linalg.norm(placement.translation - target.translation))
    rotation = float(np.linalg.norm(pin.log3(placement.rotation.T @ target.rotation)))
    return position, rotation


def _clik(
    plant: Plant,
    data: pin.Data,
    target: pin.SE3,
    z: np.ndarray,
    space: JointSubspace,
    lower: np.ndarray,
    upper: np.ndarray,
    iterations: int,
    damping: float,
    tolerance: float,
    max_step_rad: float = 0.5,
) -> np.ndarray:
    """One damped-least-squares descent in the coordinates z of ``space`` (Jacobian J_e B), from z,
    steps capped at ``max_step_rad``, z kept in [lower, upper]; the last q, unverified."""
    model, fid = plant.model, plant.sensor_frame_id
    for _ in range(iterations):
        q = space.joints(z)
        pin.framesForwardKinematics(model, data, q)
        error_placement = data.oMf[fid].actInv(target)
        error = pin.log6(error_placement).vector
        if np.linalg.norm(error) < tolerance:
            break
        jacobian = -pin.Jlog6(error_placement.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        jacobian = jacobian @ space.basis
        step = -jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping**2 * np.eye(6), error)
        step *= min(1.0, max_step_rad / np.linalg.norm(step))
        z = np.clip(z + step, lower, upper)
    return space.joints(z)


def solve_ik(
    plant: Plant,
    target: pin.SE3,
    seeds: Iterable[np.ndarray] = (),
    restarts: int = 20,
    rng: np.random.Generator | None = None,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    accept: Callable[[np.ndarray], bool] | None = None,
    space: JointSubspace | None = None,
    position_tolerance_m: float = 1e-5,
    rotation_tolerance_rad: float = 1e-4,
    iterations: int = 200,
    damping: float = 1e-2,
) -> np.ndarray:
    """Joint angles (rad) that put the sensor frame at ``target`` (world), within [lower, upper].

    Tries the given ``seeds`` first (e.g. home, or the previous point of a path, for a continuous
    branch), then ``restarts`` uniform random seeds from ``rng``. A solution counts only if forward
    kinematics confirms it within the tolerances and ``accept`` (e.g. collision-free) agrees.
    With a ``space`` (:class:`~evoplan_cli.planning.level.JointSubspace`) the solution lies in it
    (the search runs on its coordinates). Raises :class:`IKError` otherwise.
    """
    lower = plant.lower if lower is None else np.asarray(lower, float)
    upper = plant.upper if upper is None else np.asarray(upper, float)
    space = space if space is not None else JointSubspace.full(plant.nq)
    z_lower, z_upper = space.bounds(lower, upper)
    rng = rng if rng is not None else np.random.default_rng(0)
    data = plant.model.createData()
    seeds = [np.clip(space.coordinates(np.asarray(s, float)), z_lower, z_upper) for s in seeds]
    candidates = seeds + [rng.uniform(z_lower, z_upper) for _ in range(restarts)]
    best_position, rejected = np.inf, 0
    for seed in candidates:
        q = _clik(plant, data, target, seed, space, z_lower, z_upper, iterations, damping, 0.1 * position_tolerance_m)
        position, rotation = pose_error(plant, data, q, target)
        best_position = min(best_position, position)
        if position > position_tolerance_m or rotation > rotation_tolerance_rad or np.any((q < lower) | (q > upper)):
            continue
        if accept is not None and not accept(q):
            rejected += 1
            continue
        return q
    where = np.array2string(target.translation, precision=3)
    if rejected:
        raise IKError(f"target {where} m: all {rejected} solutions found were rejected (in collision)")
    raise IKError(
        f"target {where} m: no solution within the joint limits from {len(candidates)} seeds"
        f" (best position residual {best_position:.3g} m)"
    )
