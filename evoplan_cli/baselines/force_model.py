"""The strut's shear force along a geometric path, as a linear function of the path timing.

Along a path q(s) with x = sdot^2 and u = sddot, the joint motion is qd = q' sqrt(x) and
qdd = q' u + q'' x. The strut wrench is affine in qdd and quadratic in qd, so at every grid point

    F(u, x) = F0 + F_u u + F_x x,

with F0 = F(q, 0, 0) (gravity), F_u = F(q, 0, q') - F0 and F_x = F(q, q', q'') - F0. Three batched
strut-wrench evaluations give the exact coefficients (no linearisation): this is why the force limit is
a linear constraint in (u, x) and the force-limited time-optimal problem is convex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoplan_cli.plant import Plant, strut_wrench
from evoplan_cli.timing.path import JointPath


@dataclass(frozen=True)
class ShearCoefficients:
    """Per grid point (n, 2) coefficients of (F_x, F_y) in newtons: F = f0 + fu u + fx x."""

    f0: np.ndarray
    fu: np.ndarray
    fx: np.ndarray

    def shear(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        return self.f0 + self.fu * np.asarray(u)[:, None] + self.fx * np.asarray(x)[:, None]


def shear_coefficients(plant: Plant, path: JointPath, s: np.ndarray) -> ShearCoefficients:
    """Coefficients at path coordinates ``s`` for the plant's current payload."""
    q, dq, ddq = path.evaluate(s)
    zero = np.zeros_like(q)
    f0 = strut_wrench(plant, q, zero, zero).shear
    fu = strut_wrench(plant, q, zero, dq).shear - f0
    fx = strut_wrench(plant, q, dq, ddq).shear - f0
    return ShearCoefficients(f0=f0, fu=fu, fx=fx)
