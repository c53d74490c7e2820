"""A robot plant: the Pinocchio model of one arm with the payload attached at the flange.

Pinocchio style: ``plant = load_plant("ur5")`` gives the model and its data; ``plant.set_payload``
changes the payload per episode without reloading the URDF (the payload's spatial inertia is added to
the inertia of the flange's parent joint, so RNEA includes it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from evoplan_cli.errors import InputError
from evoplan_cli.plant.config import PayloadConfig, PlantConfig, load_payload_config, load_plant_config
from evoplan_cli.plant.payload import Payload, payload_inertia

SENSOR_FRAME = "sensor"
ARM_JOINTS = 6  # joints of every supported arm: the observation's q and qd groups hold six values each
GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2, world = robot base frame, z up


@dataclass
class Plant:
    """A Pinocchio arm model plus its payload; joint order = ``config.joints`` = Pinocchio's q order."""

    config: PlantConfig
    payload_config: PayloadConfig
    model: pin.Model
    data: pin.Data
    sensor_frame_id: int
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    velocity_limit: np.ndarray  # rad/s
    acceleration_limit: np.ndarray  # rad/s^2
    effort_limit: np.ndarray  # N*m
    payload: Payload = field(default_factory=lambda: Payload(0.0))
    _arm_inertia: pin.Inertia | None = None  # inertia of the flange's parent body without payload
    _payload_inertia: pin.Inertia | None = None  # strut + object about the sensor origin, sensor frame

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        return list(self.config.joints)

    @property
    def flange_joint_id(self) -> int:
        return self.model.frames[self.sensor_frame_id].parentJoint

    @property
    def home(self) -> np.ndarray:
        return np.array(self.config.home, dtype=float)

    def set_payload(
        self, mass_kg: float, com_offset_m: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
    ) -> None:
        """Attach a payload of ``mass_kg`` with its centre moved by ``com_offset_m`` (sensor frame)."""
        payload = Payload(float(mass_kg), tuple(float(c) for c in com_offset_m))  # type: ignore[arg-type]
        body = self.payload_body(payload)
        sensor_in_joint = self.model.frames[self.sensor_frame_id].placement
        self.model.inertias[self.flange_joint_id] = self._arm_inertia + sensor_in_joint.act(body)
        self.payload = payload
        self._payload_inertia = body

    def payload_body(self, payload: Payload) -> pin.Inertia:
        """Strut + ``payload`` about the sensor origin, sensor frame (the plant's own payload unchanged)."""
        return payload_inertia(self.payload_config, payload)

    def payload_spatial_inertia(self) -> pin.Inertia:
        """Strut + object about the sensor origin, sensor frame."""
        return self._payload_inertia

    def build_collision_model(self) -> pin.GeometryModel:
        """The arm's collision geometry from its URDF (meshes or primitives), for coal via Pinocchio;
        a mesh that is missing or unreadable is an :class:`InputError` naming the plant file."""
        try:
            return pin.buildGeomFromUrdf(
                self.model,
                str(self.config.urdf_path()),
                pin.GeometryType.COLLISION,
                package_dirs=self.config.package_dirs(),
            )
        except (RuntimeError, ValueError) as e:
            raise InputError(f"{self.config.source}: urdf: {(str(e).splitlines() or [type(e).__name__])[0]}") from None

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def reach_m(self, samples: int = 4096) -> float | None:
        """Largest distance between ``reach.from_frame`` and ``reach.to_frame`` over the joint ranges.

        Measured on a seeded sample of configurations inside the limits (plus home), so it is what the
        kinematics give, not a number copied from a catalogue.
        """
        spec = self.config.reach
        if spec is None:
            return None
        a, b = self.model.getFrameId(spec.from_frame), self.model.getFrameId(spec.to_frame)
        rng = np.random.default_rng(0)
        qs = np.vstack([self.home, rng.uniform(self.lower, self.upper, size=(samples, self.nq))])
        data = self.model.createData()
        best = 0.0
        for q in qs:
            pin.framesForwardKinematics(self.model, data, q)
            best = max(best, float(np.linalg.norm(data.oMf[b].translation - data.oMf[a].translation)))
        return best


def _joint_values(config: PlantConfig, model: pin.Model, attr: str, urdf_values: np.ndarray) -> np.ndarray:
    values = getattr(config.limits, attr)
    return np.array(values, dtype=float) if values is not None else np.asarray(urdf_values, dtype=float).copy()


def load_plant(robot: str | Path, payload_file: Path | None = None) -> Plant:
    """Load ``robot`` (``ur5``, ``rv7fl`` or a path to a plant YAML) with an empty payload attached."""
    config = load_plant_config(str(robot))
    if len(config.joints) != ARM_JOINTS:
        raise InputError(
            f"{config.source}: joints: {len(config.joints)} joints, evoplan supports arms of {ARM_JOINTS} "
            "(the observation holds q1..q6 and qd1..qd6, paper III-D)"
        )
    try:
        model = pin.buildModelFromUrdf(str(config.urdf_path()))
    except (RuntimeError, ValueError) as e:
        raise InputError(f"{config.urdf_path()}: cannot be read as a URDF ({str(e).splitlines()[0]})") from None
    names = list(model.names)[1:]
    if names != list(config.joints):
        raise InputError(f"{config.source}: joints: {config.joints} do not match the URDF's joints {names}")
    if model.nq != ARM_JOINTS or model.nv != ARM_JOINTS:
        raise InputError(
            f"{config.source}: urdf: {model.nq} position and {model.nv} velocity coordinates, evoplan supports "
            f"{ARM_JOINTS} of each (revolute or prismatic joints, not continuous, floating or planar ones)"
        )
    if not model.existFrame(config.flange_frame):
        raise InputError(f"{config.source}: flange_frame: no frame '{config.flange_frame}' in the URDF")
    model.gravity.linear = GRAVITY
    flange = model.frames[model.getFrameId(config.flange_frame)]
    sensor_id = model.addFrame(
        pin.Frame(
            SENSOR_FRAME,
            flange.parentJoint,
            model.getFrameId(config.flange_frame),
            flange.placement,
            pin.FrameType.OP_FRAME,
        )
    )
    payload_config = load_payload_config(payload_file or (config.source.parent / config.payload))
    plant = Plant(
        config=config,
        payload_config=payload_config,
        model=model,
        data=model.createData(),
        sensor_frame_id=sensor_id,
        lower=_joint_values(config, model, "position_lower", model.lowerPositionLimit),
        upper=_joint_values(config, model, "position_upper", model.upperPositionLimit),
        velocity_limit=_joint_values(config, model, "velocity", model.velocityLimit),
        acceleration_limit=np.array(config.limits.acceleration, dtype=float),
        effort_limit=_joint_values(config, model, "effort", model.effortLimit),
        _arm_inertia=pin.Inertia(model.inertias[flange.parentJoint]),
    )
    plant.set_payload(0.0)
    if not plant.within_limits(plant.home):
        raise InputError(f"{config.source}: home: outside the joint position limits")
    return plant
