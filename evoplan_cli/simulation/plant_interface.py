"""The plant interface of the executor: reset with a payload, then evaluate consecutive ticks.

The executor knows nothing else about a plant. :class:`PinocchioStrutPlant` implements it with the rigid
strut wrench of :mod:`evoplan_cli.plant`; an FMU plant (vendor model) implements the same protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from evoplan_cli.plant import Payload, Plant, mount_motion, wrench_from_motion
from evoplan_cli.simulation.sensors import SensorChain


@dataclass(frozen=True)
class TickReadings:
    """What the plant returns for n consecutive ticks (sensor frame, SI units).

    ``force``/``torque``: the physical strut wrench on the sensor (what decides violations and drops);
    ``measured_*``: what the F/T sensor and accelerometer report (what the policy observes);
    ``velocity``: linear velocity of the mount (from the joint encoders' kinematics);
    ``attached``: False from the tick at which the plant itself says the object has come off.
    """

    force: np.ndarray
    torque: np.ndarray
    measured_force: np.ndarray
    measured_torque: np.ndarray
    measured_accel: np.ndarray
    velocity: np.ndarray
    attached: np.ndarray


class StrutPlant(Protocol):
    """A plant the executor can drive at a fixed control period ``dt`` (s)."""

    dt: float

    def reset(self, payload: Payload, q0: np.ndarray, seed: int) -> None:
        """Attach ``payload``, put the arm at rest at ``q0``, seed the sensor noise."""

    def step(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TickReadings:
        """Evaluate n consecutive ticks of joint motion ((n, nq) arrays: rad, rad/s, rad/s^2)."""


class PinocchioStrutPlant:
    """Rigid strut on the Pinocchio arm, with the plant YAML's sensor model."""

    def __init__(self, plant: Plant, dt: float = 1e-3) -> None:
        self.plant = plant
        self.dt = dt
        self.sensors = SensorChain(plant.config.sensor, dt, seed=0)

    def reset(self, payload: Payload, q0: np.ndarray, seed: int) -> None:
        self.plant.set_payload(payload.mass_kg, payload.com_offset_m)
        zero = np.zeros_like(np.asarray(q0, dtype=float))
        motion = mount_motion(self.plant, q0, zero, zero)
        wrench = wrench_from_motion(self.plant.payload_spatial_inertia(), motion)
        self.sensors.reset(np.hstack([wrench.force[0], wrench.torque[0]]), motion.accel[0], seed)

    def step(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TickReadings:
        motion = mount_motion(self.plant, q, qd, qdd)
        wrench = wrench_from_motion(self.plant.payload_spatial_inertia(), motion)
        measured, accel = self.sensors.read(np.hstack([wrench.force, wrench.torque]), motion.accel)
        return TickReadings(
            force=wrench.force,
            torque=wrench.torque,
            measured_force=measured[:, :3],
            measured_torque=measured[:, 3:],
            measured_accel=accel,
            velocity=motion.velocity,
            attached=np.ones(len(q), dtype=bool),
        )
