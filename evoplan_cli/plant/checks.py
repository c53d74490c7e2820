"""Physical bounds of the inputs that describe a payload and an arm state, one line each (exit 2).

A mass within the payload definition's range, a centre of mass inside the object, and a joint state
within the plant's limits: what ``plant wrench``, ``simulate --mass``, ``fmu check`` and the recipe's
mass ranges are checked against before any work.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from evoplan_cli.errors import InputError
from evoplan_cli.plant.config import PayloadConfig
from evoplan_cli.plant.model import Plant


def check_mass(where: str, mass_kg: float, payload: PayloadConfig) -> None:
    """A mass (kg) within the payload definition's ``mass_range_kg``."""
    low, high = payload.mass_range_kg
    if not math.isfinite(mass_kg) or not low <= mass_kg <= high:
        raise InputError(
            f"{where}: must be within the payload's mass range {low:g}-{high:g} kg ({payload.source}), got {mass_kg:g}"
        )


def check_com_offset(where: str, offset_m: Sequence[float], payload: PayloadConfig) -> None:
    """A centre-of-mass offset (m, sensor frame, from the object's centre) inside the object: a mass
    centre lies within its body, here the payload's cylinder (radius in x-y, half the height in z)."""
    x, y, z = offset_m
    radius, half_height = 0.5 * payload.object.diameter_m, 0.5 * payload.object.height_m
    if not all(math.isfinite(c) for c in offset_m) or math.hypot(x, y) > radius + 1e-12 or abs(z) > half_height + 1e-12:
        raise InputError(
            f"{where}: must lie inside the object (|(x, y)| <= {radius:g} m, |z| <= {half_height:g} m, "
            f"{payload.source}), got [{x:g}, {y:g}, {z:g}]"
        )


def check_wrench_state(
    plant: Plant,
    mass_kg: float,
    com_offset_m: Sequence[float],
    q: Sequence[float],
    v: Sequence[float],
    a: Sequence[float],
) -> None:
    """The state ``plant wrench`` evaluates: a payload the plant's payload definition allows (``--mass``,
    ``--com``), joint angles (rad) within the position limits, velocities (rad/s) and accelerations
    (rad/s^2) within the plant's limits (``--q``, ``--v``, ``--a``)."""
    check_mass("--mass", mass_kg, plant.payload_config)
    check_com_offset("--com", com_offset_m, plant.payload_config)
    rows = (
        ("--q", q, plant.lower, plant.upper, "rad"),
        ("--v", v, -plant.velocity_limit, plant.velocity_limit, "rad/s"),
        ("--a", a, -plant.acceleration_limit, plant.acceleration_limit, "rad/s^2"),
    )
    for option, values, lower, upper, unit in rows:
        for name, value, lo, hi in zip(plant.joint_names, values, lower, upper):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise InputError(
                    f"{option}: {name} must be within [{lo:g}, {hi:g}] {unit} ({plant.config.source}), got {value:g}"
                )
