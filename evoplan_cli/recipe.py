"""Recipes: one YAML file per experiment, validated with pydantic (one model per section).

A recipe fixes everything a run needs: the robot, the seed, the scene, the planner, the timing and
the evaluation path. SI units throughout (m, rad, s, N). ``load_recipe`` reads the YAML, applies
``--set key.sub=value`` overrides (values parsed as YAML) and validates; every problem becomes one
:class:`~evoplan_cli.errors.InputError` line naming the file and the key path, e.g.
``recipes/x.yaml: scene.obstacle_height_m: ...``.

Later stages add their own section: a new ``BaseModel`` subclass of :class:`Section` and one field
on :class:`Recipe`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, NonNegativeFloat, ValidationError, field_validator, model_validator

from evoplan_cli.errors import InputError, validation_error
from evoplan_cli.paths import RECIPES_DIR
from evoplan_cli.plant.config import read_yaml
from evoplan_cli.timing.parameterize import GRID_PER_SEGMENT

Vector3 = tuple[float, float, float]
HalfWidths = tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat]  # +- bounds per axis, >= 0
Planner = Literal["RRTConnect", "RRT", "RRTstar", "InformedRRTstar", "PRM", "PRMstar"]


class Section(BaseModel):
    """Base of every recipe section: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Box(Section):
    """An axis-aligned box in the world frame: centre and full edge lengths, m."""

    center_m: Vector3
    size_m: Vector3

    @field_validator("size_m")
    @classmethod
    def _positive(cls, v: Vector3) -> Vector3:
        if min(v) <= 0:
            raise ValueError("all edge lengths must be > 0 m")
        return v


class ToolPose(Section):
    """A tool-down target: sensor origin at ``position_m`` (world), sensor z = world -z, turned by
    ``yaw_rad``. Each planning query draws the point uniformly within +-``spread_m`` (per world axis)
    of ``position_m``: a pick anywhere on the pallet, a place anywhere along the belt."""

    position_m: Vector3
    yaw_rad: float = 0.0
    spread_m: HalfWidths = (0.0, 0.0, 0.0)


class SceneSection(Section):
    """The work cell (paper Fig. 5): floor at z = 0, a pallet (start side), a conveyor (goal side) and
    one box obstacle between them standing on the floor, its height drawn per query from
    ``obstacle_height_m`` (paper: 0 to 1000 mm)."""

    pallet: Box = Box(center_m=(0.40, 0.45, 0.075), size_m=(0.40, 0.30, 0.15))
    conveyor: Box = Box(center_m=(0.40, -0.45, 0.10), size_m=(0.80, 0.25, 0.20))
    obstacle_center_xy_m: tuple[float, float] = (0.45, 0.0)
    obstacle_size_xy_m: tuple[float, float] = (0.30, 0.10)
    obstacle_height_m: tuple[float, float] = (0.0, 1.0)
    start: ToolPose = ToolPose(position_m=(0.40, 0.45, 0.30))
    goal: ToolPose = ToolPose(position_m=(0.40, -0.45, 0.35))

    @field_validator("obstacle_height_m")
    @classmethod
    def _height_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] <= v[1]:
            raise ValueError("must satisfy 0 <= low <= high (m)")
        return v

    @field_validator("obstacle_size_xy_m")
    @classmethod
    def _footprint(cls, v: tuple[float, float]) -> tuple[float, float]:
        if min(v) <= 0:
            raise ValueError("both edge lengths must be > 0 m")
        return v


class PlanningSection(Section):
    """OMPL geometric planning in joint space (paper III-C: RRT from start to goal).

    ``tool_orientation``: ``free`` searches all of joint space (the tool may tilt on the way);
    ``level`` only the configurations that keep the tool pointing down (the plant's ``level_tool``),
    so a suction-held object is carried level.
    """

    planner: Planner = "RRTConnect"
    tool_orientation: Literal["free", "level"] = "free"
    time_limit_s: float = Field(1.0, gt=0)
    queries: int = Field(100, ge=1)  # planning queries (obstacle heights) in the pool
    n_waypoints: int = Field(40, ge=2)  # waypoints of the interpolated path
    max_motion_step_m: float = Field(0.005, gt=0)  # no point of robot or payload moves more between checks
    verify_step_m: float = Field(0.001, gt=0)  # step of the dense re-check of the final spline
    joint_lower_rad: list[float] | None = None  # planning box; default the plant's position limits
    joint_upper_rad: list[float] | None = None
    ik_restarts: int = Field(20, ge=1)

    @model_validator(mode="after")
    def _box(self) -> "PlanningSection":
        if (self.joint_lower_rad is None) != (self.joint_upper_rad is None):
            raise ValueError("give both joint_lower_rad and joint_upper_rad, or neither")
        if self.joint_lower_rad is not None:
            if len(self.joint_lower_rad) != len(self.joint_upper_rad):  # type: ignore[arg-type]
                raise ValueError("joint_lower_rad and joint_upper_rad need the same length")
            if any(lo >= hi for lo, hi in zip(self.joint_lower_rad, self.joint_upper_rad)):  # type: ignore[arg-type]
                raise ValueError("joint_lower_rad must be below joint_upper_rad for every joint")
        return self


class TimingSection(Section):
    """Time parameterization of the planned path: fractions of the plant's joint limits, and the joint
    jerk limit of the ``jerk-limited`` baseline (rad/s^3, the same for every joint and every transfer,
    meander included: absolute, not scaled; 100 rad/s^3 ramps the meander's 8 rad/s^2 in 80 ms, about
    one period of the FMU cup's 14-28 Hz mode)."""

    velocity_scaling: float = Field(1.0, gt=0, le=1)
    acceleration_scaling: float = Field(1.0, gt=0, le=1)
    grid_per_segment: int = Field(GRID_PER_SEGMENT, ge=2)  # joint limits within 1 % between grid points
    jerk_limit_rad_s3: float = Field(100.0, gt=0, allow_inf_nan=False)


class EvaluationPathSection(Section):
    """The evaluation meander (paper Fig. 6): tool-down points in the plane z = ``height_m``, no
    obstacles, never used in training. Its own joint limits (rad/s, rad/s^2, same for every joint)
    set how hard it drives the payload; default the plant's."""

    points_xy_m: list[tuple[float, float]] = Field(min_length=2)
    height_m: float
    yaw_rad: float = 0.0
    velocity_limit_rad_s: float | None = Field(None, gt=0)
    acceleration_limit_rad_s2: float | None = Field(None, gt=0)


class LimitsSection(Section):
    """Force limits on the strut shear |F_x|, |F_y| (DESIGN.md): violation and drop, N."""

    violation_n: float = Field(15.0, gt=0)
    drop_n: float = Field(25.0, gt=0)

    @model_validator(mode="after")
    def _order(self) -> "LimitsSection":
        if self.drop_n < self.violation_n:
            raise ValueError("drop_n must be >= violation_n")
        return self


FeatureGroup = Literal["force", "torque", "velocity", "accel", "q", "qd"]


class ServoSection(Section):
    """Joint servo model (PD position loop with lag); absent = ideal tracking."""

    bandwidth_hz: float = Field(8.0, gt=0)
    damping: float = Field(1.0, gt=0)
    feedforward: float = Field(0.0, ge=0, le=1)


class ExecutionSection(Section):
    """How trajectories are executed: control rate, rest before the motion, observation masking, servo."""

    rate_hz: float = Field(1000.0, ge=50, le=10000)
    settle_s: float = Field(0.1, gt=0, le=5)  # rest at the start: static F/T readings (observation 0, identification)
    feature_mask: list[FeatureGroup] = []  # feature groups zeroed in the observation (the RV-7FL study drops "accel")
    servo: ServoSection | None = None


class TrainSection(Section):
    """Learning (paper III-B, III-D): a recurrent DQN trained on waypoint-level episodes.

    Each episode draws a payload (mass uniform in ``mass_range_kg``, centre-of-mass offset uniform in
    +-``com_offset_max_m`` per axis) and a transfer of the RRT pool (planned from ``scene`` and
    ``planning``, each path timed once per factor of ``velocity_scalings`` on the joint velocity
    limits; re-planned every ``replan_every_episodes``, 0 = never) on which that payload stays below
    ``feasible_shear_fraction`` x ``limits.violation_n`` when the whole transfer runs at the largest
    reduction (the shear of a tilted tool's gravity or of joint velocity is beyond any acceleration
    reduction). Reward (eq. 1): -``violation_penalty`` per
    violating waypoint, ``T_original / T_executed - 1`` at the end (``time_reward: per_waypoint``:
    the same slowdown charged per segment), -``drop_penalty`` on a drop. ``plan_preview`` appends the
    plan preview to the paper's 24 features (per action: the shear the plan predicts for the next
    segment and for the one after it, the time cost, and both shears' excess over the limit; see
    :mod:`~evoplan_cli.learning.preview`). ``checkpoint_every`` and
    the epsilon schedule count episodes; ``updates_per_episode`` gradient steps per collected episode.
    """

    episodes: int = Field(2000, ge=1)
    seed: int | None = Field(None, ge=0)  # default: the recipe's seed
    n_envs: int = Field(16, ge=1)  # environments stepped in lock-step, one batched forward pass
    workers: int = Field(0, ge=0)  # simulation processes (0: in-process)
    threads: int = Field(1, ge=1)  # torch CPU threads
    mass_range_kg: tuple[float, float] = (0.0, 5.0)
    com_offset_max_m: HalfWidths = (0.0, 0.0, 0.0)
    feasible_shear_fraction: float = Field(1.0, gt=0, le=1)
    velocity_scalings: list[float] = Field([1.0], min_length=1)
    replan_every_episodes: int = Field(0, ge=0)
    plan_preview: bool = False
    violation_penalty: float = Field(1.0, ge=0)
    drop_penalty: float = Field(10.0, ge=0)
    time_reward: Literal["final", "per_waypoint"] = "final"
    gamma: float = Field(0.99, gt=0, le=1)
    n_step: int = Field(1, ge=1)
    lr: float = Field(1e-3, gt=0)
    hidden_size: int = Field(64, ge=1)
    batch_size: int = Field(32, ge=1)  # episodes per gradient step
    replay_episodes: int = Field(5000, ge=1)
    learning_starts: int = Field(200, ge=1)  # episodes collected before the first gradient step
    updates_per_episode: float = Field(0.5, gt=0)
    target_update_every: int = Field(100, ge=1)  # gradient steps between target-network copies
    grad_clip: float = Field(10.0, gt=0)
    epsilon_start: float = Field(1.0, ge=0, le=1)
    epsilon_end: float = Field(0.05, ge=0, le=1)
    epsilon_decay_episodes: int = Field(1000, ge=1)
    normalizer_episodes: int = Field(32, ge=1)  # random-policy episodes that fix the observation normaliser
    checkpoint_every: int = Field(500, ge=1)

    @field_validator("mass_range_kg")
    @classmethod
    def _masses(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] <= v[1]:
            raise ValueError("must satisfy 0 <= low <= high (kg)")
        return v

    @field_validator("velocity_scalings")
    @classmethod
    def _scalings(cls, v: list[float]) -> list[float]:
        if not all(0.0 < s <= 1.0 for s in v):
            raise ValueError("every factor must be in (0, 1]")
        return v

    @model_validator(mode="after")
    def _schedule(self) -> "TrainSection":
        if self.epsilon_end > self.epsilon_start:
            raise ValueError("epsilon_end must be <= epsilon_start")
        return self


class DepalletizeSection(Section):
    """A depalletizing shift (paper Fig. 3, Phase 2): ``picks`` objects from a mixed pallet, each a
    registered object with probability 1 - ``unknown_share`` (registry) or else an unknown one with a
    mass uniform in ``unknown_mass_range_kg``; transfers cycle through ``transfers`` RRT paths of the
    planning pool. A pick costs the loaded transfer, the empty return (original timing) and
    ``handling_time_s`` (suction grip and release)."""

    picks: int = Field(20, ge=1)
    unknown_share: float = Field(0.5, ge=0, le=1)
    unknown_mass_range_kg: tuple[float, float] = (0.0, 5.0)
    transfers: int = Field(4, ge=1)
    handling_time_s: float = Field(1.0, ge=0)
    seed: int | None = Field(None, ge=0)

    @field_validator("unknown_mass_range_kg")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] <= v[1]:
            raise ValueError("must satisfy 0 <= low <= high (kg)")
        return v


Names3 = tuple[str, str, str]  # FMU variable names of a vector's x, y, z (sensor frame)


class FmuMapping(Section):
    """FMU variable names for each role of the FMU plant; the defaults are ``fmus/suction_gripper``'s.

    Inputs are set every tick (sensor frame: mount linear acceleration without gravity, gravity,
    angular velocity and acceleration); outputs are read every tick; the payload parameters are set at
    every reset from the episode's payload and the plant's payload definition. A role set to null is
    not used: no ``strut_force``/``strut_torque`` -> the sensor reading is taken as the physical wrench;
    no ``attached`` -> the FMU never drops the object; no ``inertia``/strut roles/``seed`` -> left at the
    FMU's values.
    """

    linear_acceleration: Names3 = ("acceleration_x", "acceleration_y", "acceleration_z")
    gravity: Names3 = ("gravity_x", "gravity_y", "gravity_z")
    angular_velocity: Names3 = ("angular_velocity_x", "angular_velocity_y", "angular_velocity_z")
    angular_acceleration: Names3 = ("angular_acceleration_x", "angular_acceleration_y", "angular_acceleration_z")
    sensor_force: Names3 = ("sensor_force_x", "sensor_force_y", "sensor_force_z")
    sensor_torque: Names3 = ("sensor_torque_x", "sensor_torque_y", "sensor_torque_z")
    accelerometer: Names3 = ("accelerometer_x", "accelerometer_y", "accelerometer_z")
    strut_force: Names3 | None = ("strut_force_x", "strut_force_y", "strut_force_z")
    strut_torque: Names3 | None = ("strut_torque_x", "strut_torque_y", "strut_torque_z")
    attached: str | None = "attached"
    mass: str = "mass"
    center_of_mass: Names3 = ("com_x", "com_y", "com_z")
    inertia: Names3 | None = ("inertia_xx", "inertia_yy", "inertia_zz")
    strut_mass: str | None = "strut_mass"
    strut_length: str | None = "strut_length"
    strut_diameter: str | None = "strut_diameter"
    seed: str | None = "seed"


class PlantSection(Section):
    """What carries the payload: the rigid Pinocchio strut (``pinocchio``), or an FMI 2.0
    Co-Simulation FMU (``fmu``: path relative to the current directory) driven with the arm's
    Pinocchio kinematics through ``mapping``; ``parameters`` sets further FMU parameters by name."""

    kind: Literal["pinocchio", "fmu"] = "pinocchio"
    fmu: Path | None = None
    mapping: FmuMapping = FmuMapping()
    parameters: dict[str, float] = {}

    @model_validator(mode="after")
    def _fmu_file(self) -> "PlantSection":
        if self.kind == "fmu" and self.fmu is None:
            raise ValueError("kind fmu needs fmu: the path of the .fmu file")
        return self


EvalMethod = Literal[
    "original",
    "proposed",
    "speed-adjust",
    "speed-adjust-worst-case",
    "oracle",
    "identify-oracle",
    "oracle-compliant",
    "jerk-limited",
]


class WeightsSection(Section):
    """Paper V-A: weights added to the tool by hand. The meander runs ``repeats`` times (different
    sensor-noise seeds) at each mass of ``masses_kg`` with each of ``methods``; the number of weights
    of a mass is (mass - lightest mass) / ``weight_kg`` (paper Fig. 11: 1.25 kg is 0, 5.0 kg is 7.5)."""

    masses_kg: list[float] = Field(min_length=1)
    repeats: int = Field(5, ge=1)
    weight_kg: float = Field(0.5, gt=0)
    methods: list[EvalMethod] = ["original", "proposed", "oracle"]

    @field_validator("masses_kg")
    @classmethod
    def _masses(cls, v: list[float]) -> list[float]:
        if min(v) < 0 or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError("masses must be >= 0 kg and strictly increasing")
        return v

    @field_validator("methods")
    @classmethod
    def _compared(cls, v: list[str]) -> list[str]:
        if not {"original", "proposed"} <= set(v) or len(set(v)) != len(v):
            raise ValueError("must list 'original' and 'proposed' (the compared pair), each method once")
        return v


class EvalSection(Section):
    """The evaluation on the evaluation path, on ``plant`` (default: the recipe's ``plant``, the one
    training uses). Paper IV-A: ``trials`` masses drawn uniformly from ``mass_range_kg`` with
    ``seed`` (default the recipe's), plus the paper's ``case_mass_kg`` (Fig. 9); tables per
    ``bin_width_kg`` of mass. With ``weights`` instead the paper's V-A study (Fig. 11), run on this
    plant and on the training plant (the sim-to-real gap). ``workers`` processes (0: one per CPU core)."""

    trials: int = Field(50, ge=1)
    seed: int | None = Field(None, ge=0)
    mass_range_kg: tuple[float, float] = (0.0, 5.0)
    case_mass_kg: float = Field(4.89, ge=0)
    bin_width_kg: float = Field(0.5, gt=0)
    workers: int = Field(0, ge=0)
    plant: PlantSection | None = None
    weights: WeightsSection | None = None

    @field_validator("mass_range_kg")
    @classmethod
    def _mass_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 <= v[0] < v[1]:
            raise ValueError("must satisfy 0 <= low < high (kg)")
        return v


class Recipe(Section):
    """A whole experiment. ``source`` is the file it came from (not part of the recipe)."""

    robot: str = "ur5"  # a plant name in plants/ or a path to a plant YAML
    seed: int = Field(0, ge=0)
    scene: SceneSection = SceneSection()
    planning: PlanningSection = PlanningSection()
    timing: TimingSection = TimingSection()
    evaluation_path: EvaluationPathSection | None = None
    limits: LimitsSection = LimitsSection()
    execution: ExecutionSection = ExecutionSection()
    depalletize: DepalletizeSection = DepalletizeSection()
    eval: EvalSection = EvalSection()
    train: TrainSection = TrainSection()
    plant: PlantSection = PlantSection()
    source: Path = Field(default=Path("."), exclude=True)


def resolve_recipe_path(recipe: str | Path) -> Path:
    """A bare name (``quickstart``) names a file in ``recipes/``; anything else is a path."""
    text = str(recipe)
    if "/" not in text and not text.endswith((".yaml", ".yml")):
        return RECIPES_DIR / f"{text}.yaml"
    return Path(text)


def apply_override(data: dict, override: str, source: Path) -> None:
    """Apply one ``key.sub=value`` override in place; ``value`` is parsed as YAML."""
    key, sep, text = override.partition("=")
    if not sep or not key:
        raise InputError(f"--set {override}: expected key.sub=value")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise InputError(f"--set {key}: value '{text}' is not valid YAML") from None
    *parents, leaf = key.split(".")
    node = data
    for depth, part in enumerate(parents):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise InputError(f"{source}: {'.'.join(parents[: depth + 1])}: is not a section, cannot set {key}")
        node = child
    node[leaf] = value


def load_recipe(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Recipe:
    """Read, override and validate a recipe; any problem is an :class:`InputError` naming file and key."""
    source = resolve_recipe_path(path)
    data = read_yaml(source)
    for override in overrides:
        apply_override(data, override, source)
    if "source" in data:
        raise InputError(f"{source}: source: unknown key")
    try:
        return Recipe.model_validate({**data, "source": source})
    except ValidationError as e:
        raise validation_error(e, source) from None
