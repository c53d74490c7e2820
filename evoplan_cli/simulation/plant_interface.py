"""The plant interface of the executor: reset with a payload, then evaluate consecutive ticks.

The executor knows nothing else about a plant. :class:`PinocchioStrutPlant` implements it with the rigid
strut wrench of :mod:`evoplan_cli.plant`; an FMU plant (vendor model) implements the same protocol. A plant
may also offer ``step_on_path`` (:class:`PathStrutPlant`): ticks that follow a fixed joint path exactly
(no servo model) given as path states, which the rigid plant evaluates a segment at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol
from weakref import WeakKeyDictionary

import numpy as np

from evoplan_cli.plant import MountMotion, Payload, Plant, mount_motion, wrench_from_motion
from evoplan_cli.simulation.path_wrench import PathWrench, SplinePath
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


#: What ``step_on_path`` returns: the readings and the joint states q, qd, qdd (n, nq) of the ticks.
PathTicks = tuple[TickReadings, np.ndarray, np.ndarray, np.ndarray]


class PathStrutPlant(StrutPlant, Protocol):
    """A strut plant that can also evaluate ticks on a joint path from their path states."""

    def step_on_path(self, path: SplinePath, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> PathTicks:
        """Evaluate n consecutive ticks at q(s), q'(s) sdot, q'(s) sddot + q''(s) sdot^2 ((n,) arrays:
        rad, rad/s, rad/s^2): the readings of :meth:`step` on those joint states, and the joint states."""


def _one_tick(
    wrench: np.ndarray, measured: np.ndarray, measured_accel: np.ndarray, velocity: np.ndarray
) -> TickReadings:
    """The readings of one tick (attached) from its true (1, 6) wrench, the measured (6,) wrench and (3,)
    acceleration, and the (1, 3) mount velocity."""
    return TickReadings(
        force=wrench[:, :3],
        torque=wrench[:, 3:],
        measured_force=measured[None, :3],
        measured_torque=measured[None, 3:],
        measured_accel=measured_accel[None],
        velocity=velocity,
        attached=np.ones(1, dtype=bool),
    )


class PinocchioStrutPlant:
    """Rigid strut on the Pinocchio arm, with the plant YAML's sensor model.

    ``step`` runs Pinocchio's forward kinematics at every tick (the exact reference); ``step_on_path``
    evaluates the same ticks from the path's fitted wrench, mount motion and joint states
    (:class:`PathWrench`, kept per path) unless ``exact`` is set, in which case it too goes through ``step``.
    """

    def __init__(self, plant: Plant, dt: float = 1e-3, exact: bool = False) -> None:
        self.plant = plant
        self.dt = dt
        self.exact = exact
        self.sensors = SensorChain(plant.config.sensor, dt, seed=0)
        self._path_wrench: WeakKeyDictionary[SplinePath, PathWrench] = WeakKeyDictionary()

    def reset(self, payload: Payload, q0: np.ndarray, seed: int) -> None:
        self.plant.set_payload(payload.mass_kg, payload.com_offset_m)
        zero = np.zeros_like(np.asarray(q0, dtype=float))
        motion = mount_motion(self.plant, q0, zero, zero)
        wrench = wrench_from_motion(self.plant.payload_spatial_inertia(), motion)
        self.sensors.reset(np.hstack([wrench.force[0], wrench.torque[0]]), motion.accel[0], seed)

    def step(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TickReadings:
        q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
        if len(q) > 1 and not qd.any() and not qdd.any() and (q == q[0]).all():  # at rest: one FK call
            one = mount_motion(self.plant, q[:1], qd[:1], qdd[:1])
            motion = MountMotion(
                *(np.repeat(getattr(one, f), len(q), axis=0) for f in MountMotion.__dataclass_fields__)
            )
        else:
            motion = mount_motion(self.plant, q, qd, qdd)
        wrench = wrench_from_motion(self.plant.payload_spatial_inertia(), motion)
        return self._read(np.hstack([wrench.force, wrench.torque]), motion.accel, motion.velocity)

    def step_on_path(self, path: SplinePath, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray) -> PathTicks:
        if self.exact:
            q, dq_ds, d2q_ds2 = path.evaluate(s)
            qd, qdd = dq_ds * sdot[:, None], dq_ds * sddot[:, None] + d2q_ds2 * (sdot**2)[:, None]
            return self.step(q, qd, qdd), q, qd, qdd
        out = self._fitted(path).evaluate(self.plant.payload_spatial_inertia(), s, sdot, sddot)
        return self._read(out[:, :6], out[:, 6:9], out[:, 9:12]), out[:, 12:18], out[:, 18:24], out[:, 24:30]

    def rest_last(self, q: np.ndarray, n: int) -> TickReadings:
        """:meth:`step`'s last row for n ticks at rest at ``q`` (nq,) rad, the sensors advanced as over all n."""
        zero = np.zeros((1, len(q)))
        motion = mount_motion(self.plant, q[None], zero, zero)
        wrench = wrench_from_motion(self.plant.payload_spatial_inertia(), motion)
        true = np.hstack([wrench.force, wrench.torque])
        tail = np.repeat(motion.accel, min(n, self.sensors.accel_delay.ticks + 1), axis=0)
        measured = self.sensors.read_last(true[0] * self.sensors.ft_filter.end_weights(n).sum(), tail, n)
        return _one_tick(true, *measured, motion.velocity)

    def last_on_path(
        self, path: SplinePath, s: np.ndarray, sdot: np.ndarray, sddot: np.ndarray, unless_above_n: float
    ) -> tuple[np.ndarray, PathTicks] | None:
        """:meth:`step_on_path` for a run that keeps no ticks: the (n, 2) physical F_x, F_y of every tick
        (N) and the readings and joint states of the last tick only, the sensors advanced exactly as over
        every tick. None, with nothing advanced, where |F_x| or |F_y| exceeds ``unless_above_n`` at some tick
        (the run then needs :meth:`step_on_path`'s ticks) or for the ``exact`` plant."""
        if self.exact:
            return None
        n, tail = len(s), min(len(s), self.sensors.accel_delay.ticks + 1)
        weights = self.sensors.ft_filter.end_weights(n)
        lateral, weighted, out = self._fitted(path).last_ticks(
            self.plant.payload_spatial_inertia(), s, sdot, sddot, weights, tail
        )
        if np.abs(lateral).max() > unless_above_n:
            return None
        last = out[-1:]
        readings = _one_tick(last[:, :6], *self.sensors.read_last(weighted[:6], out[:, 6:9], n), last[:, 9:12])
        return lateral, (readings, last[:, 12:18], last[:, 18:24], last[:, 24:30])

    def _fitted(self, path: SplinePath) -> PathWrench:
        fitted = self._path_wrench.get(path)
        if fitted is None:
            fitted = self._path_wrench[path] = PathWrench(self.plant, path)
        return fitted

    def _read(self, wrench: np.ndarray, accel: np.ndarray, velocity: np.ndarray) -> TickReadings:
        """Readings from the true (n, 6) wrench, (n, 3) classical acceleration and (n, 3) velocity."""
        measured, measured_accel = self.sensors.read(wrench, accel)
        return TickReadings(
            force=wrench[:, :3],
            torque=wrench[:, 3:],
            measured_force=measured[:, :3],
            measured_torque=measured[:, 3:],
            measured_accel=measured_accel,
            velocity=velocity,
            attached=np.ones(len(wrench), dtype=bool),
        )
