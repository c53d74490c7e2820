"""The transported payload: strut plus cylinder, as one rigid body in the sensor frame.

Sensor frame = strut mounting at the flange origin, flange axes, z out of the flange (DESIGN.md).
The strut occupies z in [0, L_strut], the cylinder z in [L_strut, L_strut + h]; with the paper's
dimensions the object's centre is 75 mm along +z. A centre-of-mass offset (biased packing) moves the
object's mass centre; its rotational inertia about that centre is kept as the uniform cylinder's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from evoplan_cli.errors import InputError
from evoplan_cli.plant.config import PayloadConfig


def solid_cylinder_inertia(mass: float, radius: float, height: float) -> np.ndarray:
    """Rotational inertia (kg m^2) of a solid cylinder about its centre, axis along z."""
    ixx = mass * (3.0 * radius**2 + height**2) / 12.0
    return np.diag([ixx, ixx, 0.5 * mass * radius**2])


@dataclass(frozen=True)
class Payload:
    """One episode's payload: object mass (kg) and centre-of-mass offset (m, sensor frame)."""

    mass_kg: float
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


def payload_inertia(config: PayloadConfig, payload: Payload) -> pin.Inertia:
    """Spatial inertia of strut + object about the sensor origin, in the sensor frame."""
    if payload.mass_kg < 0:
        raise InputError(f"payload mass must be >= 0 kg, got {payload.mass_kg}")
    if len(payload.com_offset_m) != 3:
        raise InputError(f"payload com offset needs 3 values (x,y,z in m), got {len(payload.com_offset_m)}")
    strut = config.strut
    strut_body = pin.Inertia(
        strut.mass_kg,
        np.array([0.0, 0.0, 0.5 * strut.length_m]),
        solid_cylinder_inertia(strut.mass_kg, 0.5 * strut.diameter_m, strut.length_m),
    )
    obj = config.object
    centre = np.array([0.0, 0.0, config.object_centre_m]) + np.asarray(payload.com_offset_m, dtype=float)
    object_body = pin.Inertia(
        payload.mass_kg, centre, solid_cylinder_inertia(payload.mass_kg, 0.5 * obj.diameter_m, obj.height_m)
    )
    return strut_body + object_body
