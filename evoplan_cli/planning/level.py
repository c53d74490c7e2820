"""The configurations the planner searches: all of joint space, or those that keep the tool level.

``planning.tool_orientation: level`` plans only among configurations whose sensor z axis points
down (world -z), so the payload never tilts and gravity never shears the strut (a suction-held object
is carried level). For the arms here that set is affine in joint space, as the plant YAML's
``level_tool`` gives it (the wrist compensates shoulder and elbow):

    q = offset + B z,   z = q[free]   (the free joints; B has an identity row for each of them).

Straight lines in z are straight lines in q inside the set, and the cubic spline through waypoints
of the set stays in it (the spline is linear in its waypoints and reproduces constants), so the
planner, the spline and its dense re-check need nothing else. The whole joint space is the case
B = I, offset = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoplan_cli.errors import InputError
from evoplan_cli.plant.model import Plant


@dataclass(frozen=True)
class JointSubspace:
    """q = offset + basis z with z = q[free] (rad); revolute joints (nq = nv)."""

    offset: np.ndarray  # (nq,) rad
    basis: np.ndarray  # (nq, m)
    free: np.ndarray  # (m,) indices of the planned joints

    @classmethod
    def full(cls, nq: int) -> "JointSubspace":
        """Every joint planned."""
        return cls(np.zeros(nq), np.eye(nq), np.arange(nq))

    @classmethod
    def level_tool(cls, plant: Plant) -> "JointSubspace":
        """The plant's ``level_tool`` set; :class:`InputError` if its YAML defines none."""
        level = plant.config.level_tool
        if level is None:
            raise InputError(f"{plant.config.source}: level_tool: not defined")
        joints = list(plant.config.joints)
        free = np.array([joints.index(name) for name in level.free])
        offset, basis = np.zeros(len(joints)), np.zeros((len(joints), len(free)))
        basis[free, np.arange(len(free))] = 1.0
        for name, rule in level.dependent.items():
            offset[joints.index(name)] = rule.offset_rad
            for other, coefficient in rule.coefficients.items():
                basis[joints.index(name), list(level.free).index(other)] = coefficient
        return cls(offset, basis, free)

    @property
    def dimension(self) -> int:
        return len(self.free)

    def joints(self, z: np.ndarray) -> np.ndarray:
        """Joint angles (..., nq) of subspace coordinates z (..., m), rad."""
        return self.offset + np.asarray(z) @ self.basis.T

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Subspace coordinates (..., m) of joint angles q (..., nq): the free joints."""
        return np.asarray(q)[..., self.free]

    def bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The box of z inside a joint box (the free joints' bounds; dependent joints are checked per state)."""
        return lower[self.free], upper[self.free]

    def lever_arms(self, arms: np.ndarray) -> np.ndarray:
        """Per-coordinate bound on how far any point moves (m/rad), from the per-joint ``arms``:
        |dp| <= arms . |B dz| <= (|B|^T arms) . |dz|."""
        return np.abs(self.basis).T @ arms
