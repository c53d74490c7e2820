"""Plant and payload definitions: the YAML files in ``plants/``, validated with pydantic.

Units are SI throughout: metres, kilograms, radians, seconds, newtons.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from evoplan_cli.errors import InputError, validation_error
from evoplan_cli.paths import PLANTS_DIR, cmeel_share, find_data


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class UrdfSource(_Strict):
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


class JointLimits(_Strict):
    """Per-joint limits, in the order of ``joints``. Position limits default to the URDF's."""

    position_lower: list[float] | None = None  # rad
    position_upper: list[float] | None = None  # rad
    velocity: list[float]  # rad/s
    acceleration: list[float]  # rad/s^2
    effort: list[float] | None = None  # N*m, defaults to the URDF's


class SensorModel(_Strict):
    """The F/T sensor and accelerometer at the strut mounting (used by the executor)."""

    force_noise_std_n: float = Field(0.0, ge=0)
    torque_noise_std_nm: float = Field(0.0, ge=0)
    accel_noise_std_mps2: float = Field(0.0, ge=0)
    ft_cutoff_hz: float = Field(200.0, gt=0)  # first-order low-pass of the F/T reading
    accel_lag_s: float = Field(0.0, ge=0)  # pure delay of the accelerometer


class ReachSpec(_Strict):
    """Reach as catalogues quote it: the largest distance between two frames over the joint ranges."""

    from_frame: str
    to_frame: str


class DependentJoint(_Strict):
    """A joint that follows the free ones: q_j = offset_rad + sum of coefficient * q_free (rad)."""

    offset_rad: float = 0.0
    coefficients: dict[str, float] = {}


class LevelTool(_Strict):
    """The joint configurations that keep the sensor's z axis pointing down (world -z), an affine set
    for arms whose wrist can compensate the shoulder and elbow: the ``free`` joints are planned, each
    ``dependent`` joint follows them (``planning.tool_orientation: level``)."""

    free: list[str] = Field(min_length=1)
    dependent: dict[str, DependentJoint]


class PlantConfig(_Strict):
    name: str
    urdf: UrdfSource
    joints: list[str] = Field(min_length=1)
    flange_frame: str
    limits: JointLimits
    home: list[float]  # rad
    sensor: SensorModel = SensorModel()
    payload: str = "payload.yaml"  # relative to the plant YAML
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


class Strut(_Strict):
    """The strut between sensor and object: a solid rod along +z of the sensor frame."""

    diameter_m: float = Field(gt=0)
    length_m: float = Field(gt=0)
    mass_kg: float = Field(ge=0)


class PayloadObject(_Strict):
    """The transported object: a solid cylinder on the end of the strut, axis along +z of the sensor."""

    diameter_m: float = Field(gt=0)
    height_m: float = Field(gt=0)


class PayloadConfig(_Strict):
    name: str
    strut: Strut
    object: PayloadObject
    mass_range_kg: tuple[float, float] = (0.0, 5.0)
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # biased packing, from the object's centre
    source: Path = Field(default=Path("."), exclude=True)

    @field_validator("mass_range_kg")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= v[0] <= v[1]:
            raise ValueError("mass_range_kg must satisfy 0 <= low <= high")
        return v

    @property
    def object_centre_m(self) -> float:
        """Distance along +z of the sensor from the sensor origin to the object's geometric centre."""
        return self.strut.length_m + 0.5 * self.object.height_m


def read_yaml(path: Path) -> dict:
    """Read a YAML mapping; any problem becomes an :class:`InputError` naming the file."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise InputError(f"{path}:{where} malformed YAML ({getattr(e, 'problem', None) or e})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a YAML mapping at the top level")
    return data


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
