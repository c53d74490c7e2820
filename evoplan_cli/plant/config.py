"""Plant and payload definitions: the YAML files in ``plants/``, validated with pydantic.

Units are SI throughout: metres, kilograms, radians, seconds, newtons.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError, model_validator

from evoplan_cli.errors import InputError, validation_error
from evoplan_cli.inputs import InputModel, Interval, Ordered, Real, read_yaml
from evoplan_cli.paths import PLANTS_DIR, cmeel_share, find_data

#: A range of object masses, kg (at least 0 kg)
MassRange = Annotated[Interval, Ordered("kg")]


class UrdfSource(InputModel):
    """Where the URDF comes from: a file beside the plant YAML, or a path inside an installed data package."""

    file: str | None = None
    package: Literal["example-robot-data"] | None = None
    path: str | None = None

    @model_validator(mode="after")
    def _one_source(self) -> "UrdfSource":
        if (self.file is None) == (self.package is None):
            raise ValueError("give either 'file' or 'package' + 'path'")
        if self.package is not None and self.path is None:
            raise ValueError("'package' needs 'path'")
        return self


class JointLimits(InputModel):
    """Per-joint limits, in the order of ``joints``. Position limits default to the URDF's."""

    position_lower: list[Real] | None = None
    """Lower position limit of each joint, rad (default: the URDF's)."""
    position_upper: list[Real] | None = None
    """Upper position limit of each joint, rad (default: the URDF's)."""
    velocity: list[Real]
    """Velocity limit of each joint, rad/s."""
    acceleration: list[Real]
    """Acceleration limit of each joint, rad/s^2."""
    effort: list[Real] | None = None
    """Torque limit of each joint, N m (default: the URDF's)."""


class SensorModel(InputModel):
    """The F/T sensor and accelerometer at the strut mounting (used by the executor)."""

    force_noise_std_n: Real = Field(0.0, ge=0)
    """Standard deviation of the force reading's white noise, N."""
    torque_noise_std_nm: Real = Field(0.0, ge=0)
    """Standard deviation of the torque reading's white noise, N m."""
    accel_noise_std_mps2: Real = Field(0.0, ge=0)
    """Standard deviation of the accelerometer's white noise, m/s^2."""
    ft_cutoff_hz: Real = Field(200.0, gt=0)
    """Cut-off frequency of the first-order low-pass of the F/T reading, Hz."""
    accel_lag_s: Real = Field(0.0, ge=0)
    """Pure delay of the accelerometer, s."""


class ReachSpec(InputModel):
    """Reach as catalogues quote it: the largest distance between two frames over the joint ranges."""

    from_frame: str
    to_frame: str


class DependentJoint(InputModel):
    """A joint that follows the free ones: q_j = offset_rad + sum of coefficient * q_free (rad)."""

    offset_rad: Real = 0.0
    coefficients: dict[str, Real] = {}


class LevelTool(InputModel):
    """The joint configurations that keep the sensor's z axis pointing down (world -z), an affine set
    for arms whose wrist can compensate the shoulder and elbow: the ``free`` joints are planned, each
    ``dependent`` joint follows them (``planning.tool_orientation: level``)."""

    free: list[str] = Field(min_length=1)
    dependent: dict[str, DependentJoint]


class PlantConfig(InputModel):
    name: str
    urdf: UrdfSource
    joints: list[str] = Field(min_length=1)
    flange_frame: str
    limits: JointLimits
    home: list[Real]
    """The home configuration, rad."""
    sensor: SensorModel = SensorModel()
    payload: str = "payload.yaml"
    """The payload definition, relative to the plant YAML."""
    reach: ReachSpec | None = None
    level_tool: LevelTool | None = None
    source: Path = Field(default=Path("."), exclude=True)

    @model_validator(mode="after")
    def _lengths(self) -> "PlantConfig":
        n = len(self.joints)
        for name in ("home",):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: expected {n} values, got {len(getattr(self, name))}")
        for name in ("position_lower", "position_upper", "velocity", "acceleration", "effort"):
            values = getattr(self.limits, name)
            if values is not None and len(values) != n:
                raise ValueError(f"limits.{name}: expected {n} values, got {len(values)}")
            if values is not None and name in ("velocity", "acceleration", "effort") and min(values) <= 0:
                raise ValueError(f"limits.{name}: values must be > 0")
        lower, upper = self.limits.position_lower, self.limits.position_upper
        if lower is not None and upper is not None and any(lo > hi for lo, hi in zip(lower, upper)):
            raise ValueError("limits.position_lower: must be <= limits.position_upper for every joint")
        if self.level_tool is not None:
            level = self.level_tool
            named = list(level.free) + list(level.dependent)
            if sorted(named) != sorted(self.joints):
                raise ValueError(
                    f"level_tool: free and dependent must name every joint once ({', '.join(self.joints)})"
                )
            for joint, rule in level.dependent.items():
                if not set(rule.coefficients) <= set(level.free):
                    raise ValueError(f"level_tool.dependent.{joint}.coefficients: only free joints may appear")
        return self

    def urdf_path(self) -> Path:
        if self.urdf.file is not None:
            return (self.source.parent / self.urdf.file).resolve()
        return cmeel_share() / self.urdf.package / self.urdf.path  # type: ignore[operator]

    def package_dirs(self) -> list[str]:
        """Folders against which ``package://`` mesh URIs are resolved."""
        dirs = [str(self.urdf_path().parent), str(self.source.parent)]
        if self.urdf.package is not None:
            dirs.insert(0, str(cmeel_share()))
            dirs.insert(1, str(cmeel_share() / self.urdf.package / "robots"))
        return dirs


class Strut(InputModel):
    """The strut between sensor and object: a solid rod along +z of the sensor frame."""

    diameter_m: Real = Field(gt=0)
    length_m: Real = Field(gt=0)
    mass_kg: Real = Field(ge=0)


class PayloadObject(InputModel):
    """The transported object: a solid cylinder on the end of the strut, axis along +z of the sensor."""

    diameter_m: Real = Field(gt=0)
    height_m: Real = Field(gt=0)


class PayloadConfig(InputModel):
    name: str
    strut: Strut
    object: PayloadObject
    mass_range_kg: MassRange = (0.0, 5.0)
    """The object masses this payload is defined for, kg: every mass a recipe, registry or option names lies in it."""
    com_offset_m: tuple[Real, Real, Real] = (0.0, 0.0, 0.0)
    """Biased packing: the object's mass centre relative to its geometric centre, m (sensor frame)."""
    source: Path = Field(default=Path("."), exclude=True)

    @property
    def object_centre_m(self) -> float:
        """Distance along +z of the sensor from the sensor origin to the object's geometric centre."""
        return self.strut.length_m + 0.5 * self.object.height_m


def resolve_plant_path(robot: str) -> Path:
    """``ur5`` / ``rv7fl`` name a packaged plant (``plants/``); anything else is a path to a plant YAML, and a
    relative ``plants/NAME.yaml`` that the working directory lacks is the packaged one."""
    if "/" not in robot and not robot.endswith((".yaml", ".yml")):
        candidate = PLANTS_DIR / f"{robot}.yaml"
        if not candidate.is_file():
            known = sorted(p.stem for p in PLANTS_DIR.glob("*.yaml") if p.stem != "payload")
            raise InputError(f"unknown robot '{robot}' (known: {', '.join(known)}, or a path to a plant YAML)")
        return candidate
    return find_data(robot)


def load_plant_config(robot: str) -> PlantConfig:
    path = resolve_plant_path(robot)
    data = read_yaml(path)
    try:
        config = PlantConfig(**data, source=path)
    except ValidationError as e:
        raise validation_error(e, path) from None
    if not config.urdf_path().is_file():
        raise InputError(f"{path}: urdf: no such file {config.urdf_path()}")
    return config


def load_payload_config(path: Path) -> PayloadConfig:
    data = read_yaml(path)
    try:
        return PayloadConfig(**data, source=path)
    except ValidationError as e:
        raise validation_error(e, path) from None
