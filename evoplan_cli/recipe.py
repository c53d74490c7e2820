"""Recipes: one YAML file per experiment, validated with pydantic (one model per section).

A recipe fixes everything a run needs: the robot, the seed, the scene, the planner, the timing and
the evaluation path. SI units throughout (m, rad, s, N). ``load_recipe`` reads the YAML, applies
``--set key.sub=value`` overrides (values parsed as YAML) and validates; every problem becomes one
:class:`~evoplan_cli.errors.InputError` line naming the file and the key path, e.g.
``recipes/x.yaml: scene.obstacle_height_m: ...``.

Every field carries its own docstring, with its unit (the SI unit is also the suffix of its name:
``_m``, ``_kg``, ``_s``, ``_n``, ``_hz``, ``_rad``); ``evoplan recipe keys`` prints them all
(:mod:`evoplan_cli.recipe_keys`). Numbers are finite and booleans are not numbers
(:mod:`evoplan_cli.inputs`). Later stages add their own section: a subclass of :class:`Section` and
one field on :class:`Recipe`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, get_args

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from evoplan_cli.errors import InputError, validation_error
from evoplan_cli.inputs import InputModel, Integer, Interval, NonNegative, Ordered, Real, Seed, read_yaml
from evoplan_cli.paths import RECIPES_DIR, find_data
from evoplan_cli.plant.config import MassRange
from evoplan_cli.timing.parameterize import GRID_PER_SEGMENT

Vector3 = tuple[Real, Real, Real]
HalfWidths = tuple[NonNegative, NonNegative, NonNegative]  # +- bounds per axis, >= 0
Positive = Annotated[Real, Field(gt=0)]
Fraction = Annotated[Real, Field(gt=0, le=1)]  # a factor in (0, 1]
Planner = Literal["RRTConnect", "RRT", "RRTstar", "InformedRRTstar", "PRM", "PRMstar"]
#: The largest hidden state of the LSTM: what a recipe may ask for and a model.pt may hold.
MAX_HIDDEN_SIZE = 4096
#: The learned methods: the paper's (``proposed``) and the shear budget (``train.method``).
LearnedMethod = Literal["proposed", "shear-budget"]
LEARNED_METHODS: tuple[str, ...] = get_args(LearnedMethod)
#: ``proposed``'s model behind the viability shield (:mod:`~evoplan_cli.learning.shield`), an evaluation method.
SHIELDED = "proposed-shielded"
#: The evaluation methods that run a trained model.
MODEL_METHODS: tuple[str, ...] = (*LEARNED_METHODS, SHIELDED)


class Section(InputModel):
    """Base of every recipe section: unknown keys are errors, values are immutable and finite."""


class Box(Section):
    """An axis-aligned box in the world frame."""

    center_m: Vector3
    """Centre, m (world frame)."""
    size_m: tuple[Positive, Positive, Positive]
    """Full edge lengths along x, y, z, m."""


class ToolPose(Section):
    """A tool-down target: sensor z = world -z. Each planning query draws the point uniformly within
    +-``spread_m`` (per world axis) of ``position_m``: a pick anywhere on the pallet, a place anywhere
    along the belt."""

    position_m: Vector3
    """Nominal position of the sensor origin, m (world frame)."""
    yaw_rad: Real = 0.0
    """Rotation of the tool about the world z axis, rad."""
    spread_m: HalfWidths = (0.0, 0.0, 0.0)
    """Half-widths of the box the point is drawn from, per world axis, m."""


class SceneSection(Section):
    """The work cell (paper Fig. 5): floor at z = 0, a pallet (start side), a conveyor (goal side) and
    one box obstacle between them standing on the floor, its height drawn per query."""

    pallet: Box = Box(center_m=(0.40, 0.45, 0.075), size_m=(0.40, 0.30, 0.15))
    """The pallet (start side)."""
    conveyor: Box = Box(center_m=(0.40, -0.45, 0.10), size_m=(0.80, 0.25, 0.20))
    """The conveyor (goal side)."""
    obstacle_center_xy_m: tuple[Real, Real] = (0.45, 0.0)
    """Centre of the obstacle's footprint, m (world x, y)."""
    obstacle_size_xy_m: tuple[Positive, Positive] = (0.30, 0.10)
    """Edge lengths of the obstacle's footprint, m."""
    obstacle_height_m: Annotated[Interval, Ordered("m")] = (0.0, 1.0)
    """Range the obstacle height is drawn from per query, m (paper: 0 to 1000 mm)."""
    start: ToolPose = ToolPose(position_m=(0.40, 0.45, 0.30))
    """Where each transfer starts: over the pallet."""
    goal: ToolPose = ToolPose(position_m=(0.40, -0.45, 0.35))
    """Where each transfer ends: over the conveyor."""


class PlanningSection(Section):
    """OMPL geometric planning in joint space (paper III-C: RRT from start to goal)."""

    planner: Planner = "RRTConnect"
    """The OMPL planner."""
    tool_orientation: Literal["free", "level"] = "free"
    """``free`` searches all of joint space (the tool may tilt on the way); ``level`` only the
    configurations that keep the tool pointing down (the plant's ``level_tool``), so a suction-held
    object is carried level."""
    max_checks: Integer = Field(20_000, ge=1)
    """State-validity checks per query (the planner's collision checks, counted): the query stops at this
    budget, the same on any machine and under any load, so that the same recipe and seed plan the same pool."""
    time_limit_s: Real = Field(60.0, gt=0)
    """Wall-clock safety net per query, s: it stops a query only when the check budget takes far longer than
    it should (a stalled machine); leave it generous, since a query it stops depends on the machine's speed."""
    queries: Integer = Field(100, ge=1)
    """Planning queries (obstacle heights) in the pool."""
    n_waypoints: Integer = Field(40, ge=2, le=1000)
    """Waypoints of the interpolated path."""
    max_motion_step_m: Real = Field(0.005, gt=0)
    """No point of robot or payload moves more between two collision checks, m."""
    verify_step_m: Real = Field(0.001, gt=0)
    """Step of the dense re-check of the final spline, m."""
    joint_lower_rad: list[Real] | None = None
    """Lower corner of the planning box, one value per joint, rad (default: the plant's position limits)."""
    joint_upper_rad: list[Real] | None = None
    """Upper corner of the planning box, one value per joint, rad (default: the plant's position limits)."""
    ik_restarts: Integer = Field(20, ge=1)
    """Random restarts of the inverse kinematics of start and goal."""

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
    """Time parameterization of the planned path under the plant's joint limits, and the jerk bound of the
    ``jerk-limited`` baseline."""

    velocity_scaling: Fraction = 1.0
    """Fraction of the plant's joint velocity limits."""
    acceleration_scaling: Fraction = 1.0
    """Fraction of the plant's joint acceleration limits."""
    grid_per_segment: Integer = Field(GRID_PER_SEGMENT, ge=2, le=1000)
    """Grid intervals per path segment (the joint limits hold within 2 % between grid points)."""
    jerk_limit_rad_s3: Positive = 100.0
    """Joint jerk limit of the ``jerk-limited`` baseline, rad/s^3, the same for every joint and every transfer
    (meander included: absolute, not scaled); 100 rad/s^3 ramps the meander's 8 rad/s^2 in 80 ms, about
    one period of the FMU cup's 14-28 Hz mode."""


class EvaluationPathSection(Section):
    """The evaluation meander (paper Fig. 6): tool-down points in a horizontal plane, no obstacles,
    never used in training. Its own joint limits set how hard it drives the payload."""

    points_xy_m: list[tuple[Real, Real]] = Field(min_length=2)
    """The meander's points, m (world x, y)."""
    height_m: Real
    """Height of the plane of the points, m (world z)."""
    yaw_rad: Real = 0.0
    """Rotation of the tool about the world z axis, rad."""
    velocity_limit_rad_s: Real | None = Field(None, gt=0)
    """Joint velocity limit, the same for every joint, rad/s (default: the plant's)."""
    acceleration_limit_rad_s2: Real | None = Field(None, gt=0)
    """Joint acceleration limit, the same for every joint, rad/s^2 (default: the plant's)."""


class LimitsSection(Section):
    """Force limits on the strut shear |F_x|, |F_y| (DESIGN.md)."""

    violation_n: Real = Field(15.0, gt=0)
    """A segment whose shear exceeds this violates the limit, N (paper: 15 N)."""
    drop_n: Real = Field(25.0, gt=0)
    """The object drops at the first tick whose shear exceeds this, N; >= ``violation_n``."""

    @model_validator(mode="after")
    def _order(self) -> "LimitsSection":
        if self.drop_n < self.violation_n:
            raise ValueError("drop_n must be >= violation_n")
        return self


FeatureGroup = Literal["force", "torque", "velocity", "accel", "q", "qd"]


class ServoSection(Section):
    """Joint servo model (PD position loop with lag); absent = ideal tracking."""

    bandwidth_hz: Real = Field(8.0, gt=0)
    """Closed-loop bandwidth of each joint, Hz."""
    damping: Real = Field(1.0, gt=0)
    """Damping ratio of the closed loop."""
    feedforward: Real = Field(0.0, ge=0, le=1)
    """Fraction of the planned acceleration fed forward, [0, 1]."""


class ExecutionSection(Section):
    """How trajectories are executed: control rate, rest before the motion, observation masking, servo."""

    rate_hz: Real = Field(1000.0, ge=50, le=10000)
    """Control and sampling rate of the executor, Hz."""
    settle_s: Real = Field(0.1, gt=0, le=5)
    """Rest at the start, s: static F/T readings (observation 0, identification)."""
    feature_mask: list[FeatureGroup] = []
    """Feature groups zeroed in the observation (the RV-7FL study drops ``accel``)."""
    servo: ServoSection | None = None
    """The joint servo model; null = ideal tracking."""


class PlantRandomization(Section):
    """Per-episode draws of the training plant's parameters (``train.randomize``; needs ``plant.kind:
    fmu``): each episode draws every factor and value uniformly in its range, seeded by the training
    seed, and ``train_log.parquet`` records the draws. Factors multiply the FMU's nominal values (its
    defaults, or ``plant.parameters``)."""

    stiffness_factor: Annotated[Interval, Ordered("1", strict=True, minimum=1e-3)] = (0.3, 3.0)
    """Range of the factor on the cup's stiffnesses (lateral, axial, tilt); drawn log-uniformly."""
    damping_factor: Annotated[Interval, Ordered("1", minimum=1e-3)] = (0.5, 2.0)
    """Range of the factor on the cup's dampings (lateral, axial, tilt); drawn log-uniformly."""
    friction_coefficient: Annotated[Interval, Ordered("1", minimum=1e-3)] = (0.4, 0.6)
    """Range of the cup's friction coefficient."""
    force_noise_std_n: Annotated[Interval, Ordered("N")] = (0.1, 0.4)
    """Range of the F/T force noise standard deviation, N (the torque noise scales with it)."""
    sensor_cutoff_hz: Annotated[Interval, Ordered("Hz", minimum=1.0)] = (50.0, 200.0)
    """Range of the F/T low-pass cutoff, Hz (the sensor's lag, 1 / (2 pi f_c))."""
    rigid_share: Annotated[Real, Field(ge=0, le=1)] = 0.0
    """Fraction of the episodes on the rigid Pinocchio strut instead (the stiff limit of the cup), [0, 1]."""


class TrainSection(Section):
    """Learning (paper III-B, III-D): a recurrent DQN trained on waypoint-level episodes.

    Each episode draws a payload and a transfer of the RRT pool (planned from ``scene`` and
    ``planning``, each path timed once per factor of ``velocity_scalings``) on which that payload
    stays below ``feasible_shear_fraction`` x ``limits.violation_n`` when the whole transfer runs at
    the largest reduction (the shear of a tilted tool's gravity or of joint velocity is beyond any
    acceleration reduction). Reward (eq. 1): -``violation_penalty`` per violating waypoint,
    ``T_original / T_executed - 1`` at the end, -``drop_penalty`` on a drop.
    """

    algorithm: Literal["lstm-dqn", "sb3-recurrent-ppo", "sb3-dqn", "sb3-qrdqn"] = "lstm-dqn"
    """The learner: ``lstm-dqn`` (the paper's recurrent DQN, every key below), or a Stable-Baselines3
    peer on the same environment (``pip install evoplan[rl]``): ``sb3-recurrent-ppo`` (sb3-contrib's
    RecurrentPPO), ``sb3-dqn`` or ``sb3-qrdqn`` (sb3-contrib's QR-DQN; :mod:`~evoplan_cli.learning.sb3` lists
    the keys they read)."""
    method: LearnedMethod = "proposed"
    """``proposed``: the paper's method (six acceleration reductions per waypoint); ``shear-budget``: a
    shear budget per waypoint, a fraction of ``limits.violation_n`` that a force-constrained retiming
    enforces for the load identified at rest (:mod:`~evoplan_cli.learning.budget`)."""
    budget_fractions: list[Fraction] = [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.45, 0.4, 0.35]
    """The actions of ``shear-budget``: budget fractions of ``limits.violation_n``, largest first, (0, 1]
    (on the nominal compliant cup a 4.89 kg object needs about 0.45 on the meander)."""
    randomize: PlantRandomization | None = None
    """Per-episode randomization of the training plant (null: the recipe's plant as it is)."""
    shaper: Literal["none", "zv", "zvd", "range"] = "none"
    """``shear-budget`` only: the input shaper its motion passes through, tuned at the lateral mode of the
    nominal cup (``plant``'s FMU parameters, what the vendor states) for the mass identified at rest:
    ``zv``, ``zvd``, or ``range`` (ZV shapers at both ends and the geometric middle of
    ``shaper_stiffness_range``, convolved)."""
    shaper_stiffness_range: Annotated[Interval, Ordered("1", strict=False, minimum=1e-3)] = (0.3, 3.0)
    """The cup stiffness factors (on the nominal) the ``range`` shaper covers."""
    stiffness_test: bool = False
    """``shear-budget`` with a ``shaper`` only: after the first segment, compare the F/T reading with the rigid
    prediction for the identified load (:mod:`~evoplan_cli.learning.compliance`); where it shows a stiff strut
    (from 2.5 kg), time the rest unshaped at the full budget whatever the action (the verdict is observed)."""
    episodes: Integer = Field(2000, ge=1)
    """Training episodes."""
    time_budget_s: Positive | None = None
    """Training wall time after which the run ends even before ``episodes`` (the round, or episode, under
    way finishes), s; none: no limit. Learners compared at the same budget."""
    seed: Seed | None = None
    """Seed of the training (default: the recipe's ``seed``)."""
    n_envs: Integer = Field(16, ge=1)
    """Environments stepped in lock-step, one batched forward pass."""
    workers: Integer = Field(0, ge=0)
    """Simulation processes (0: in-process). The ``sb3-*`` learners run one process per environment, so
    they use processes only where ``workers >= n_envs`` and step in-process otherwise."""
    threads: Integer = Field(1, ge=1)
    """Torch CPU threads."""
    actors: bool = False
    """Each round's episodes run whole in the environments on a numpy copy of the network sent at the
    round's start (``lstm-dqn`` only), while the learner takes the last round's gradient steps: with
    ``workers`` >= 1 nothing waits. The policy then acts with weights one round (``n_envs`` episodes)
    old, a different learning curve from the same seed than without."""
    mass_range_kg: MassRange = (0.0, 5.0)
    """Range each episode's object mass is drawn from (uniform), kg; within the plant's payload definition."""
    com_offset_max_m: HalfWidths = (0.0, 0.0, 0.0)
    """Largest centre-of-mass offset per sensor axis (each episode draws it uniformly in +-), m."""
    feasible_shear_fraction: Fraction = 1.0
    """A transfer is drawn only if, at the largest reduction, the payload's shear stays below this
    fraction of ``limits.violation_n``."""
    velocity_scalings: list[Fraction] = Field([1.0], min_length=1)
    """Each planned path is timed once per factor on the joint velocity limits, (0, 1]."""
    replan_every_episodes: Integer = Field(0, ge=0)
    """Episodes between re-plannings of the transfer pool (0: never)."""
    plan_preview: bool = False
    """Append the plan preview to the paper's 24 features: per action, the shear the plan predicts for
    the next segment and for the one after it, the time cost, and both shears' excess over the limit
    (:mod:`~evoplan_cli.learning.preview`)."""
    violation_penalty: Real = Field(1.0, ge=0)
    """Reward per violating waypoint: minus this."""
    drop_penalty: Real = Field(10.0, ge=0)
    """Reward of a drop: minus this."""
    time_reward: Literal["final", "per_waypoint"] = "final"
    """``final``: T_original / T_executed - 1 at the end (eq. 1); ``per_waypoint``: the same slowdown
    charged per segment."""
    gamma: Real = Field(0.99, gt=0, le=1)
    """Discount factor per decision."""
    n_step: Integer = Field(1, ge=1)
    """Decisions per n-step TD target."""
    lr: Real = Field(1e-3, gt=0)
    """Adam learning rate."""
    hidden_size: Integer = Field(64, ge=1, le=MAX_HIDDEN_SIZE)
    """Width of the encoder and of the LSTM state."""
    batch_size: Integer = Field(32, ge=1)
    """Episodes per gradient step."""
    replay_episodes: Integer = Field(5000, ge=1)
    """Episodes the replay buffer holds."""
    learning_starts: Integer = Field(200, ge=1)
    """Episodes collected before the first gradient step."""
    updates_per_episode: Real = Field(0.5, gt=0)
    """Gradient steps per collected episode."""
    target_update_every: Integer = Field(100, ge=1)
    """Gradient steps between target-network copies."""
    grad_clip: Real = Field(10.0, gt=0)
    """Largest gradient norm (clipped)."""
    epsilon_start: Real = Field(1.0, ge=0, le=1)
    """Exploration rate of the first episode, [0, 1]."""
    epsilon_end: Real = Field(0.05, ge=0, le=1)
    """Exploration rate after the decay, [0, 1]; <= ``epsilon_start``."""
    epsilon_decay_episodes: Integer = Field(1000, ge=1)
    """Episodes of the linear decay of the exploration rate."""
    normalizer_episodes: Integer = Field(32, ge=1)
    """Random-policy episodes that fix the observation normaliser."""
    checkpoint_every: Integer = Field(500, ge=1)
    """Episodes between checkpoints."""
    tensorboard: bool = True
    """Log each round's scalars (return, violating and dropped fractions, time ratio, epsilon, loss; step:
    episodes done) to TensorBoard event files in ``<run>/tensorboard`` (``tensorboard --logdir RUN``)."""

    @model_validator(mode="after")
    def _schedule(self) -> "TrainSection":
        if self.epsilon_end > self.epsilon_start:
            raise ValueError("epsilon_end must be <= epsilon_start")
        return self

    @model_validator(mode="after")
    def _actors(self) -> "TrainSection":
        if self.actors and self.algorithm != "lstm-dqn":
            raise ValueError("train.actors: only the lstm-dqn learner acts on a copy of its network")
        return self

    @model_validator(mode="after")
    def _shaper(self) -> "TrainSection":
        if self.shaper != "none" and self.method != "shear-budget":
            raise ValueError("train.shaper: only the shear-budget method shapes its motion")
        if self.stiffness_test and self.shaper == "none":
            raise ValueError("train.stiffness_test: drops the shaper on a stiff strut; needs a train.shaper")
        return self

    @field_validator("budget_fractions")
    @classmethod
    def _decreasing(cls, v: list[float]) -> list[float]:
        if any(b >= a for a, b in zip(v, v[1:])):
            raise ValueError("must be strictly decreasing (largest first)")
        return v


class DepalletizeSection(Section):
    """A depalletizing shift (paper Fig. 3, Phase 2): objects from a mixed pallet, each a registered
    object (registry) or an unknown one. A pick costs the loaded transfer, the empty return (original
    timing) and the handling time."""

    picks: Integer = Field(20, ge=1)
    """Objects picked in the shift."""
    unknown_share: Real = Field(0.5, ge=0, le=1)
    """Probability that a pick is an unknown object, [0, 1] (else a registered one)."""
    unknown_mass_range_kg: MassRange = (0.0, 5.0)
    """Range an unknown object's mass is drawn from (uniform), kg; within the plant's payload definition."""
    transfers: Integer = Field(4, ge=1)
    """RRT paths of the planning pool the picks cycle through."""
    handling_time_s: Real = Field(1.0, ge=0)
    """Suction grip and release per pick, s."""
    seed: Seed | None = None
    """Seed of the shift (default: the recipe's ``seed``)."""
    plant: PlantSection | None = None
    """The plant the shift's picks run on (null: the recipe's ``plant``, the one training uses)."""


Names3 = tuple[str, str, str]  # FMU variable names of a vector's x, y, z (sensor frame)


class FmuMapping(Section):
    """FMU variable names for each role of the FMU plant; the defaults are ``fmus/suction_gripper``'s.

    Inputs are set every tick (sensor frame); outputs are read every tick; the payload parameters are
    set at every reset from the episode's payload and the plant's payload definition. A role set to
    null is not used.
    """

    linear_acceleration: Names3 = ("acceleration_x", "acceleration_y", "acceleration_z")
    """Input: mount linear acceleration without gravity, m/s^2 (sensor frame)."""
    gravity: Names3 = ("gravity_x", "gravity_y", "gravity_z")
    """Input: gravity, m/s^2 (sensor frame)."""
    angular_velocity: Names3 = ("angular_velocity_x", "angular_velocity_y", "angular_velocity_z")
    """Input: mount angular velocity, rad/s (sensor frame)."""
    angular_acceleration: Names3 = ("angular_acceleration_x", "angular_acceleration_y", "angular_acceleration_z")
    """Input: mount angular acceleration, rad/s^2 (sensor frame)."""
    sensor_force: Names3 = ("sensor_force_x", "sensor_force_y", "sensor_force_z")
    """Output: the F/T sensor's force reading, N (sensor frame)."""
    sensor_torque: Names3 = ("sensor_torque_x", "sensor_torque_y", "sensor_torque_z")
    """Output: the F/T sensor's torque reading, N m (sensor frame)."""
    accelerometer: Names3 = ("accelerometer_x", "accelerometer_y", "accelerometer_z")
    """Output: the accelerometer reading, m/s^2 (sensor frame)."""
    strut_force: Names3 | None = ("strut_force_x", "strut_force_y", "strut_force_z")
    """Output: the physical force on the strut, N (null: the sensor reading is taken as the physical wrench)."""
    strut_torque: Names3 | None = ("strut_torque_x", "strut_torque_y", "strut_torque_z")
    """Output: the physical torque on the strut, N m (null: the sensor reading)."""
    attached: str | None = "attached"
    """Output: the seal state (null: the FMU never drops the object)."""
    mass: str = "mass"
    """Parameter: the object's mass, kg."""
    center_of_mass: Names3 = ("com_x", "com_y", "com_z")
    """Parameter: the object's centre of mass, m (sensor frame)."""
    inertia: Names3 | None = ("inertia_xx", "inertia_yy", "inertia_zz")
    """Parameter: the object's principal moments of inertia, kg m^2 (null: the FMU's values)."""
    strut_mass: str | None = "strut_mass"
    """Parameter: the strut's mass, kg (null: the FMU's value)."""
    strut_length: str | None = "strut_length"
    """Parameter: the strut's length, m (null: the FMU's value)."""
    strut_diameter: str | None = "strut_diameter"
    """Parameter: the strut's diameter, m (null: the FMU's value)."""
    seed: str | None = "seed"
    """Parameter: the sensor-noise seed (null: the FMU's value)."""


class PlantSection(Section):
    """What carries the payload: the rigid Pinocchio strut, or an FMI 2.0 Co-Simulation FMU driven
    with the arm's Pinocchio kinematics."""

    kind: Literal["pinocchio", "fmu"] = "pinocchio"
    """``pinocchio``: the rigid strut; ``fmu``: the FMU at ``fmu``."""
    fmu: Path | None = None
    """The ``.fmu`` file, relative to the current directory (needed with ``kind: fmu``)."""
    mapping: FmuMapping = FmuMapping()
    """Which FMU variable plays which role."""
    parameters: dict[str, Real] = {}
    """Further FMU parameters, set by name at every reset (in the FMU's units)."""

    @model_validator(mode="after")
    def _fmu_file(self) -> "PlantSection":
        if self.kind == "fmu" and self.fmu is None:
            raise ValueError("kind fmu needs fmu: the path of the .fmu file")
        return self


EvalMethod = Literal[
    "original",
    "proposed",
    "proposed-shielded",
    "shear-budget",
    "speed-adjust",
    "speed-adjust-worst-case",
    "oracle",
    "identify-oracle",
    "oracle-compliant",
    "jerk-limited",
]


class WeightsSection(Section):
    """Paper V-A: weights added to the tool by hand. The meander runs ``repeats`` times (different
    sensor-noise seeds) at each mass with each method; the number of weights of a mass is
    (mass - lightest mass) / ``weight_kg`` (paper Fig. 11: 1.25 kg is 0, 5.0 kg is 7.5)."""

    masses_kg: list[Real] = Field(min_length=1)
    """The masses, kg: >= 0, strictly increasing, within the plant's payload definition."""
    repeats: Integer = Field(5, ge=1)
    """Runs per mass and method, each with its own sensor-noise seed."""
    weight_kg: Real = Field(0.5, gt=0)
    """Mass of one weight, kg."""
    methods: list[EvalMethod] = ["original", "proposed", "oracle"]
    """The methods compared; must list ``original`` and one learned method (``proposed`` or ``shear-budget``,
    the one the model is), each method once."""

    @field_validator("masses_kg")
    @classmethod
    def _masses(cls, v: list[float]) -> list[float]:
        if min(v) < 0 or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError("masses must be >= 0 kg and strictly increasing")
        return v

    @field_validator("methods")
    @classmethod
    def _compared(cls, v: list[str]) -> list[str]:
        learned = [m for m in v if m in LEARNED_METHODS]
        if "original" not in v or len(learned) != 1 or len(set(v)) != len(v):
            raise ValueError(
                "must list 'original' and one learned method, 'proposed' or 'shear-budget' (the compared pair), "
                "each method once"
            )
        return v


class EvalSection(Section):
    """The evaluation on the evaluation path. Paper IV-A: trials with masses drawn uniformly, plus the
    paper's case mass (Fig. 9), tables per mass bin. With ``weights`` instead the paper's V-A study
    (Fig. 11), run on this plant and on the training plant (the sim-to-real gap)."""

    trials: Integer = Field(50, ge=1)
    """Trials (masses drawn uniformly from ``mass_range_kg``)."""
    seed: Seed | None = None
    """Seed of the trials' masses (default: the recipe's ``seed``)."""
    mass_range_kg: Annotated[Interval, Ordered("kg", strict=True)] = (0.0, 5.0)
    """Range the trials' masses are drawn from, kg; within the plant's payload definition."""
    case_mass_kg: Real = Field(4.89, ge=0)
    """The paper's case (Fig. 9), kg; within the plant's payload definition."""
    bin_width_kg: Real = Field(0.5, gt=0)
    """Width of the mass bins of the tables, kg."""
    transfers: Integer = Field(50, ge=0)
    """Held-out RRT transfers, planned from a seed stream of their own and never in a training pool, each
    run with every trial's mass by every method (0: the meander only)."""
    workers: Integer = Field(0, ge=0)
    """Processes (0: one per CPU core the command may use; in a sweep, the cores of the run's share)."""
    plant: PlantSection | None = None
    """The evaluation plant (null: the recipe's ``plant``, the one training uses)."""
    both_plants: bool = False
    """Also run the meander trials (and the case) on the training plant ``plant``, of the other kind than
    ``eval.plant`` (rigid and FMU): summary.json ``plants`` has both, each against its own limit."""
    methods: list[EvalMethod] | None = None
    """The methods of the trials, each once (null: every method but ``proposed-shielded``, which is asked for by
    name; a learned method runs with its model)."""
    weights: WeightsSection | None = None
    """The weights study (paper V-A) instead of the random trials."""

    @field_validator("methods")
    @classmethod
    def _methods_once(cls, v: list[str] | None) -> list[str] | None:
        if v is not None and (not v or len(set(v)) != len(v)):
            raise ValueError("list each method once, at least one")
        return v


class Recipe(Section):
    """A whole experiment. ``source`` is the file it came from (not part of the recipe)."""

    robot: str = "ur5"
    """A plant name in ``plants/`` (``ur5``, ``rv7fl``) or a path to a plant YAML."""
    seed: Seed = 0
    """Seed of the planning pool, the evaluation trials and every stage without its own seed."""
    scene: SceneSection = SceneSection()
    """The work cell."""
    planning: PlanningSection = PlanningSection()
    """RRT planning of the transfers."""
    timing: TimingSection = TimingSection()
    """Time parameterization of the planned paths."""
    evaluation_path: EvaluationPathSection | None = None
    """The evaluation meander (needed by ``eval``, ``run`` and ``simulate --path meander``)."""
    limits: LimitsSection = LimitsSection()
    """Force limits on the strut shear."""
    execution: ExecutionSection = ExecutionSection()
    """How trajectories are executed."""
    depalletize: DepalletizeSection = DepalletizeSection()
    """The depalletizing shift (``evoplan depalletize``)."""
    eval: EvalSection = EvalSection()
    """The evaluation (``evoplan eval``)."""
    train: TrainSection = TrainSection()
    """The learning (``evoplan train``)."""
    plant: PlantSection = PlantSection()
    """What carries the payload in training and (by default) in evaluation."""
    source: Path = Field(default=Path("."), exclude=True)

    @model_validator(mode="after")
    def _randomized_plant(self) -> "Recipe":
        if self.train.shaper != "none" and self.plant.kind != "fmu":
            raise ValueError("train.shaper: is tuned at the nominal cup of the FMU, needs plant.kind: fmu")
        if self.train.randomize is not None and self.plant.kind != "fmu":
            raise ValueError("train.randomize: draws FMU parameters, needs plant.kind: fmu")
        evaluated = self.eval.plant or self.plant
        if self.eval.both_plants and evaluated.kind == self.plant.kind:
            raise ValueError(f"eval.both_plants: eval.plant and plant are both of kind '{self.plant.kind}'")
        return self


def resolve_recipe_path(recipe: str | Path) -> Path:
    """A bare name (``quickstart``) names a packaged recipe (``recipes/``); anything else is a path, and a
    relative ``recipes/NAME.yaml`` that the working directory lacks is the packaged one."""
    text = str(recipe)
    if "/" not in text and not text.endswith((".yaml", ".yml")):
        return RECIPES_DIR / f"{text}.yaml"
    return find_data(text)


def apply_override(data: dict, override: str, source: Path) -> None:
    """Apply one ``key.sub=value`` override in place; ``value`` is parsed as YAML."""
    key, sep, text = override.partition("=")
    if not sep or not key:
        raise InputError(f"--set {override}: expected key.sub=value")
    try:
        value = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError):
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
