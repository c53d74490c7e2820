"""The FMU plant: a vendor's model of strut, suction cup and F/T sensor (FMI 2.0 Co-Simulation),
driven by the Pinocchio arm's kinematics through the executor's plant interface.

Each tick the arm's sensor-frame motion (Pinocchio forward kinematics, :func:`mount_motion`) goes
into the FMU: mount linear acceleration without gravity, gravity, angular velocity and angular
acceleration, all in the sensor frame. The FMU returns the sensor wrench (what strut and payload exert
ON the sensor, DESIGN.md sign), the accelerometer and the seal state. Which FMU variable plays which
role is the recipe's ``plant.mapping`` (:class:`~evoplan_cli.recipe.FmuMapping`), so a third-party
FMI 2.0 FMU with other names plugs in. At every reset the payload (mass, centre of mass, the object's
cylinder inertia, the strut) is written into the FMU's parameters and the FMU initializes at rest at
the start configuration. :meth:`evoplan_cli.cell.Cell.strut_plant` picks this plant or the rigid
strut from the recipe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from fmpy.model_description import ScalarVariable

from evoplan_cli.errors import InputError
from evoplan_cli.fmu.archive import Fmu
from evoplan_cli.fmu.cosim import CoSimulation
from evoplan_cli.plant import GRAVITY, MountMotion, Payload, Plant, mount_motion
from evoplan_cli.plant.payload import solid_cylinder_inertia
from evoplan_cli.recipe import FmuMapping
from evoplan_cli.simulation.plant_interface import TickReadings

INPUT_ROLES = ("linear_acceleration", "gravity", "angular_velocity", "angular_acceleration")  # set every tick
OUTPUT_ROLES = ("sensor_force", "sensor_torque", "accelerometer", "strut_force", "strut_torque")  # read every tick
RESET_ROLES = ("mass", "center_of_mass", "inertia", "strut_mass", "strut_length", "strut_diameter", "seed")
#: causality and accepted types of each role's variables
ROLE_KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    **{role: ("input", ("Real",)) for role in INPUT_ROLES},
    **{role: ("output", ("Real",)) for role in OUTPUT_ROLES},
    "attached": ("output", ("Boolean", "Integer", "Real")),
    **{role: ("parameter", ("Real",)) for role in RESET_ROLES if role != "seed"},
    "seed": ("parameter", ("Integer", "Real")),
}


def _names(value: str | tuple[str, ...] | None) -> tuple[str, ...]:
    return () if value is None else (value,) if isinstance(value, str) else tuple(value)


@dataclass(frozen=True)
class FmuChannels:
    """The mapping resolved against one FMU: variables per role, and the fixed parameters to set."""

    fmu: Fmu
    roles: dict[str, tuple[ScalarVariable, ...]]  # mapped roles only
    parameters: tuple[tuple[ScalarVariable, float], ...]  # the recipe's plant.parameters

    @property
    def inputs(self) -> list[ScalarVariable]:
        return [v for role in INPUT_ROLES for v in self.roles[role]]

    @property
    def outputs(self) -> list[ScalarVariable]:
        return [v for role in OUTPUT_ROLES for v in self.roles.get(role, ())]

    @property
    def output_columns(self) -> dict[str, slice]:
        """Columns of :attr:`outputs` per mapped output role."""
        columns, start = {}, 0
        for role in OUTPUT_ROLES:
            if role in self.roles:
                columns[role] = slice(start, start + 3)
                start += 3
        return columns

    @property
    def attached(self) -> ScalarVariable | None:
        return self.roles["attached"][0] if "attached" in self.roles else None

    def payload_parameters(self, plant: Plant, payload: Payload, seed: int) -> list[tuple[ScalarVariable, float]]:
        """The recipe's parameters, then the episode's payload on the plant's strut, and the noise seed."""
        config = plant.payload_config
        centre = np.array([0.0, 0.0, config.object_centre_m]) + np.asarray(payload.com_offset_m, dtype=float)
        inertia = np.diag(
            solid_cylinder_inertia(payload.mass_kg, 0.5 * config.object.diameter_m, config.object.height_m)
        )
        values = {
            "mass": [payload.mass_kg],
            "center_of_mass": centre,
            "inertia": inertia,
            "strut_mass": [config.strut.mass_kg],
            "strut_length": [config.strut.length_m],
            "strut_diameter": [config.strut.diameter_m],
            "seed": [seed],
        }
        mapped = [pair for role in RESET_ROLES if role in self.roles for pair in zip(self.roles[role], values[role])]
        return [*self.parameters, *mapped]


def _variable(fmu: Fmu, where: str, name: str, causality: str, types: tuple[str, ...]) -> ScalarVariable:
    variable = fmu.variables.get(name)
    if variable is None:
        raise InputError(f"{fmu.path}: {where}: no variable '{name}' in the FMU")
    if variable.causality != causality:
        raise InputError(f"{fmu.path}: {where}: '{name}' has causality {variable.causality}, expected {causality}")
    if variable.type not in types:
        raise InputError(f"{fmu.path}: {where}: '{name}' is {variable.type}, expected {' or '.join(types)}")
    return variable


def resolve_channels(
    fmu: Fmu, mapping: FmuMapping = FmuMapping(), parameters: dict[str, float] | None = None
) -> FmuChannels:
    """Check every mapped name against the FMU (exists, causality, type); :class:`InputError` names the role."""
    roles = {}
    for role, (causality, types) in ROLE_KINDS.items():
        names = _names(getattr(mapping, role))
        if names:
            roles[role] = tuple(_variable(fmu, f"plant.mapping.{role}", n, causality, types) for n in names)
    reset_names = {v.name for role in RESET_ROLES for v in roles.get(role, ())}
    fixed = []
    for name, value in (parameters or {}).items():
        if name in reset_names:
            raise InputError(
                f"{fmu.path}: plant.parameters.{name}: set by evoplan at every reset from the payload and seed (plant.mapping)"
            )
        fixed.append(
            (_variable(fmu, f"plant.parameters.{name}", name, "parameter", ("Real", "Integer", "Boolean")), value)
        )
    return FmuChannels(fmu, roles, tuple(fixed))


def fmu_inputs(motion: MountMotion) -> np.ndarray:
    """(N, 12) FMU inputs in the sensor frame: linear acceleration (gravity excluded), gravity R^T g,
    angular velocity, angular acceleration."""
    gravity = np.einsum("nji,j->ni", motion.rotation, GRAVITY)
    return np.hstack([motion.accel, gravity, motion.omega, motion.alpha])


class FmuStrutPlant:
    """The executor's plant with strut, payload and sensor computed by an FMU (see the module docstring).

    ``TickReadings.force``/``torque`` are the FMU's physical wrench (``strut_force``/``strut_torque``;
    the sensor reading when those roles are not mapped), ``measured_*`` its sensor and accelerometer
    outputs, ``attached`` its seal state; ``velocity`` comes from the arm's kinematics.
    """

    def __init__(
        self,
        plant: Plant,
        fmu: Fmu,
        mapping: FmuMapping = FmuMapping(),
        parameters: dict[str, float] | None = None,
        dt: float = 1e-3,
    ) -> None:
        self.plant, self.dt = plant, dt
        self.channels = resolve_channels(fmu, mapping, parameters)
        self.cosim = CoSimulation(fmu, dt, self.channels.inputs, self.channels.outputs, self.channels.attached)
        self._columns = self.channels.output_columns

        self._episode: list[tuple[ScalarVariable, float]] = []

    def nominal(self, name: str) -> float:
        """The value parameter ``name`` has without episode draws: the recipe's, else the FMU's default."""
        given = dict((v.name, value) for v, value in self.channels.parameters)
        if name in given:
            return float(given[name])
        variable = _variable(self.channels.fmu, "train.randomize", name, "parameter", ("Real",))
        return float(variable.start)

    def set_episode_parameters(self, values: dict[str, float]) -> None:
        """Parameters set at every following reset after the recipe's (a randomized episode's draws)."""
        fmu = self.channels.fmu
        self._episode = [(_variable(fmu, "train.randomize", n, "parameter", ("Real",)), v) for n, v in values.items()]

    def reset(self, payload: Payload, q0: np.ndarray, seed: int) -> None:
        self.plant.set_payload(payload.mass_kg, payload.com_offset_m)  # the arm's own dynamics carry it too
        zero = np.zeros_like(np.asarray(q0, dtype=float))
        rest = fmu_inputs(mount_motion(self.plant, q0, zero, zero))[0]
        self.cosim.start([*self.channels.payload_parameters(self.plant, payload, seed), *self._episode], rest)

    def step(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> TickReadings:
        motion = mount_motion(self.plant, q, qd, qdd)
        outputs, attached = self.cosim.advance(fmu_inputs(motion))
        column = self._columns
        measured_force, measured_torque = outputs[:, column["sensor_force"]], outputs[:, column["sensor_torque"]]
        return TickReadings(
            force=outputs[:, column["strut_force"]] if "strut_force" in column else measured_force,
            torque=outputs[:, column["strut_torque"]] if "strut_torque" in column else measured_torque,
            measured_force=measured_force,
            measured_torque=measured_torque,
            measured_accel=outputs[:, column["accelerometer"]],
            velocity=motion.velocity,
            attached=attached,
        )
