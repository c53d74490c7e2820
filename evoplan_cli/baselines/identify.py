"""Payload identification from the F/T reading while the arm is at rest (for `identify-oracle`).

At rest the sensor reads the weight of strut + object: F = m R^T g and T = c x F (sensor frame, c the
body's centre of mass). Over n readings, least squares gives

    m = sum_k F_k . g_k / sum_k |g_k|^2,            g_k = R_k^T g,
    c = argmin sum_k |T_k + F_k x c|^2   with c . f = c_prior . f,

f the mean force direction. From one pose the component of c along the force is unobservable (a force
has no moment about its own line of action), so it is taken from the payload's nominal geometry and
the two lateral components are fitted (lateral offsets are what biased packing produces). The strut's known mass and centre are then removed to give the object's mass and offset.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.plant import GRAVITY, Payload, Plant, mount_motion
from evoplan_cli.plant.payload import payload_inertia


def _skew(v: np.ndarray) -> np.ndarray:
    """(n,3) -> (n,3,3) cross-product matrices: skew(a) b = a x b."""
    zero = np.zeros(len(v))
    return np.stack(
        [
            np.stack([zero, -v[:, 2], v[:, 1]], -1),
            np.stack([v[:, 2], zero, -v[:, 0]], -1),
            np.stack([-v[:, 1], v[:, 0], zero], -1),
        ],
        axis=1,
    )


def identify_payload(plant: Plant, rotation: np.ndarray, force: np.ndarray, torque: np.ndarray) -> Payload:
    """Object mass (kg, clipped at 0) and centre-of-mass offset (m) from static readings.

    ``rotation`` (n,3,3) sensor-to-world at each reading, ``force``/``torque`` (n,3) measured wrench.
    """
    g_local = np.einsum("nji,j->ni", rotation, GRAVITY)
    m_total = float(np.sum(force * g_local) / np.sum(g_local * g_local))
    config = plant.payload_config
    strut = payload_inertia(config, Payload(0.0))  # strut alone
    prior = payload_inertia(config, Payload(max(m_total - strut.mass, 0.0)))
    along = np.mean(force, axis=0) / np.linalg.norm(np.mean(force, axis=0))
    lateral = np.linalg.svd(np.eye(3) - np.outer(along, along))[0][:, :2]  # (3,2) basis orthogonal to f
    # T + F x c = 0  ->  skew(F) c = -T, with c = (c_prior . f) f + lateral w
    a = _skew(force)
    c_along = float(prior.lever @ along) * along
    lhs = np.einsum("nij,jk->nik", a, lateral).reshape(-1, 2)
    rhs = (-torque - np.einsum("nij,j->ni", a, c_along)).reshape(-1)
    w = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    c_total = c_along + lateral @ w
    m_object = max(m_total - strut.mass, 0.0)
    if m_object < 1e-6:
        return Payload(0.0)
    c_object = (m_total * c_total - strut.mass * strut.lever) / m_object
    offset = c_object - np.array([0.0, 0.0, config.object_centre_m])
    return Payload(m_object, tuple(float(o) for o in offset))  # type: ignore[arg-type]


def identify_at_rest(kinematics: Plant, q_rest: np.ndarray, force: np.ndarray, torque: np.ndarray) -> Payload:
    """The payload from F/T readings ``force``/``torque`` (n,3) (sensor frame, N and N m) taken while the
    arm rests at ``q_rest`` (rad); ``kinematics``: the arm model (forward kinematics only)."""
    zero = np.zeros(kinematics.nq)
    rotation = mount_motion(kinematics, np.asarray(q_rest, dtype=float), zero, zero).rotation
    return identify_payload(kinematics, np.repeat(rotation, len(force), axis=0), force, torque)
