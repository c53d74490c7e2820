"""The force on the strut: what strut and payload exert on the sensor, and the sensor features.

All quantities are in the sensor frame (strut mounting, flange axes), about its origin (DESIGN.md):

    F = R^T m (g - a_com),        tool down at rest:  F = (0, 0, +m g)

computed as the payload's Newton-Euler equation in spatial form, f = Y (a - g) + v x* (Y v), with the
mount's spatial velocity v and acceleration a from Pinocchio's forward kinematics; the sensor reads -f.
Every function takes one sample (q, v, a of shape (nq,)) or a batch (shape (N, nq)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from evoplan_cli.plant.model import ARM_JOINTS, GRAVITY, Plant

FEATURE_NAMES: tuple[str, ...] = (
    "F_x",
    "F_y",
    "F_z",
    "T_x",
    "T_y",
    "T_z",
    "V_x",
    "V_y",
    "V_z",
    "A_x",
    "A_y",
    "A_z",
    *(f"q{i}" for i in range(1, ARM_JOINTS + 1)),
    *(f"qd{i}" for i in range(1, ARM_JOINTS + 1)),
)
FEATURE_GROUPS: dict[str, tuple[int, ...]] = {
    "force": (0, 1, 2),
    "torque": (3, 4, 5),
    "velocity": (6, 7, 8),
    "accel": (9, 10, 11),
    "q": tuple(range(12, 18)),
    "qd": tuple(range(18, 24)),
}


@dataclass(frozen=True)
class MountMotion:
    """Motion of the sensor frame for a batch of N samples.

    ``rotation`` (N,3,3) maps sensor to world; ``position`` (N,3) world, m; ``velocity``/``omega``
    (N,3) sensor frame, m/s and rad/s; ``spatial_accel``/``alpha`` (N,3) the spatial (not classical)
    linear acceleration and angular acceleration in the sensor frame; ``accel`` (N,3) the classical
    linear acceleration of the mount origin in the sensor frame, gravity excluded, m/s^2.
    """

    rotation: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    spatial_accel: np.ndarray
    alpha: np.ndarray

    @property
    def accel(self) -> np.ndarray:
        return self.spatial_accel + cross(self.omega, self.velocity)


@dataclass(frozen=True)
class Wrench:
    force: np.ndarray  # (N,3) N, sensor frame, on the sensor
    torque: np.ndarray  # (N,3) N*m, about the sensor origin

    @property
    def shear(self) -> np.ndarray:
        """(N,2): F_x, F_y, the force across the strut."""
        return self.force[:, :2]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N,3) arrays (or a (3,) with an (N,3)); several times faster than np.cross."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _batch(x: np.ndarray, n: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return x.reshape(-1, n)


def mount_motion(plant: Plant, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> MountMotion:
    """Forward kinematics of the sensor frame (Pinocchio, one call per sample)."""
    model, data, fid = plant.model, plant.data, plant.sensor_frame_id
    q, v, a = (_batch(x, plant.nq) for x in (q, v, a))
    n = len(q)
    out = np.empty((n, 24))
    for i in range(n):
        pin.forwardKinematics(model, data, q[i], v[i], a[i])
        placement = pin.updateFramePlacement(model, data, fid)
        out[i, :9] = placement.rotation.reshape(9)
        out[i, 9:12] = placement.translation
        out[i, 12:18] = pin.getFrameVelocity(model, data, fid, pin.LOCAL).vector
        out[i, 18:24] = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).vector
    return MountMotion(
        rotation=out[:, :9].reshape(n, 3, 3),
        position=out[:, 9:12],
        velocity=out[:, 12:15],
        omega=out[:, 15:18],
        spatial_accel=out[:, 18:21],
        alpha=out[:, 21:24],
    )


def wrench_from_motion(body: pin.Inertia, motion: MountMotion) -> Wrench:
    """Wrench that a rigid body fixed at the sensor exerts on it, vectorised over the batch.

    Spatial Newton-Euler about the sensor origin: f = Y (a - g) + v x* (Y v), with Y the body's spatial
    inertia (mass m, centre c, rotational inertia I_c) and (v, a) the mount's spatial velocity and
    acceleration; the products are written out for (N,3) arrays. The sensor reads -f.
    """
    m, c, inertia_c = body.mass, body.lever, body.inertia
    g_local = np.einsum("nji,j->ni", motion.rotation, GRAVITY)  # R^T g
    w, vel, alpha = motion.omega, motion.velocity, motion.alpha
    a_lin = motion.spatial_accel - g_local
    # Y * a  (pinocchio's Inertia * Motion, linear part first)
    ya_lin = m * (a_lin - cross(c, alpha))
    ya_ang = alpha @ inertia_c.T + cross(c, ya_lin)
    # h = Y * v, then v x* h
    h_lin = m * (vel - cross(c, w))
    h_ang = w @ inertia_c.T + cross(c, h_lin)
    f_lin = ya_lin + cross(w, h_lin)
    f_ang = ya_ang + cross(w, h_ang) + cross(vel, h_lin)
    return Wrench(force=-f_lin, torque=-f_ang)


def strut_wrench(plant: Plant, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> Wrench:
    """Strut wrench for the plant's current payload at joint states (q, v, a): rad, rad/s, rad/s^2."""
    return wrench_from_motion(plant.payload_spatial_inertia(), mount_motion(plant, q, v, a))


def sensor_features(
    wrench: Wrench, motion: MountMotion, q: np.ndarray, v: np.ndarray, mask: tuple[str, ...] = ()
) -> np.ndarray:
    """The 24 observation values in DESIGN.md order (N,24); groups named in ``mask`` are set to 0.

    Masking keeps the vector's length, so a policy trained with a mask reads the same layout
    (groups: force, torque, velocity, accel, q, qd).
    """
    n = len(wrench.force)
    q, v = _batch(q, q.shape[-1]), _batch(v, v.shape[-1])
    features = np.hstack([wrench.force, wrench.torque, motion.velocity, motion.accel, q, v]).reshape(n, 24)
    for group in mask:
        features[:, FEATURE_GROUPS[group]] = 0.0
    return features


def joint_torques(plant: Plant, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Joint torques (N, nq), N*m, by Pinocchio's RNEA with the payload attached."""
    q, v, a = (_batch(x, plant.nq) for x in (q, v, a))
    return np.array([pin.rnea(plant.model, plant.data, qi, vi, ai) for qi, vi, ai in zip(q, v, a)])


def torque_limit_exceeded(plant: Plant, tau: np.ndarray) -> np.ndarray:
    """(N,) bool: any joint beyond its effort limit."""
    return np.any(np.abs(np.atleast_2d(tau)) > plant.effort_limit, axis=1)
