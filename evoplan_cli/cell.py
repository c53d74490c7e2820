"""The composition root: what every stage of a run shares, built once from a recipe.

    cell = Cell.from_recipe(recipe)

- ``cell.plant``: the arm's Pinocchio model (kinematics; nobody attaches a payload to it);
- ``cell.settings``: the executor's settings (``execution`` and ``limits``);
- ``cell.actions``: the action space of the per-waypoint policy (``train.method``: the paper's six
  reductions, or the ``shear-budget`` fractions of the violation limit);
- ``cell.worst_case``: the heaviest payload of the plant's payload definition (``speed-adjust-worst-case``);
- ``cell.strut_plant(section)``: a fresh executor plant (the rigid Pinocchio strut or the FMU, each with
  its own Pinocchio model, so that no two share a payload) of ``plant`` or ``eval.plant``;
- ``cell.meander`` and ``cell.rrt_transfer(...)``: the evaluation meander and the RRT transfers as
  :class:`~evoplan_cli.timing.transfer.Transfer`, timed under the limits below;
- ``cell.planner``: the pallet -> conveyor planner (collision models loaded once);
- ``cell.heldout_transfers(...)``: RRT transfers no training pool holds, for the evaluation's held-out
  set and the depalletizing shift.

Held-out transfers are planned from a seed stream of their own: :func:`heldout_seed` derives it from
the recipe's seed in the namespace :data:`HELDOUT_STREAM` (three words of entropy, where the pools'
derivations use two: ``planning.pool.query_seed``, ``learning.transfers.pool_seed``), query ``i`` named
``heldout-<i>``. A planned path whose waypoint hash (``planning.pool.waypoint_hash``) is in the given
set of a run's pool hashes is refused and the next query planned instead. RRT queries stop at a
budget of collision checks (``planning.max_checks``), so they plan the same on any machine; the queries
are kept all the same (:data:`Query`, in a run folder by ``learning.transfers.load_heldout_queries``), so
that every command on the same run sees the same held-out paths, even after the planner's code changes.

Transfer limits (``timing``): ``velocity_scaling`` and ``acceleration_scaling`` are fractions of the
plant's joint limits and apply to every RRT transfer (the planned pool, the training transfers,
``simulate --path rrt``, the depalletizing shift). The meander is timed under ``evaluation_path``'s
own limits: ``velocity_limit_rad_s`` and ``acceleration_limit_rad_s2`` are absolute (not scaled);
where they are left out, the plant's limits times the scaling.

A cell pickles as its recipe and is rebuilt on the other side, so worker processes build their own.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from evoplan_cli.baselines.compliant_oracle import CupModel
from evoplan_cli.errors import InputError
from evoplan_cli.fmu.archive import open_fmu
from evoplan_cli.fmu.plant import FmuStrutPlant, resolve_channels
from evoplan_cli.planning.meander import meander_waypoints
from evoplan_cli.planning.pool import PlannedTransfer, TransferPlanner, waypoint_hash
from evoplan_cli.plant import Payload, Plant, load_plant
from evoplan_cli.recipe import PlantSection, Recipe
from evoplan_cli.simulation.executor import ExecutionSettings
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant, StrutPlant
from evoplan_cli.timing.actions import PAPER_ACTIONS, ActionSpace
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.transfer import Transfer

HELDOUT_STREAM = 0x68656C64  # "held": the seed-derivation namespace of the held-out transfers
HELDOUT_ATTEMPTS = 8  # planning queries tried per held-out transfer asked for, at most


def heldout_seed(seed: int, stream: int = HELDOUT_STREAM) -> int:
    """The planning seed (31 bits) of the held-out transfers of a recipe with ``seed`` (module docstring);
    ``stream``: another namespace of three words' entropy (the benchmark suite's)."""
    return int(np.random.SeedSequence([seed, stream, 0]).generate_state(1)[0] % (2**31 - 1))


Query = tuple[float, JointPath | None]  # a held-out planning query: obstacle height (m), its path (None: failed)


@dataclass(frozen=True)
class HeldOut:
    """Held-out transfers: the transfers, their waypoint hashes, and how many planned paths were refused
    because a training pool holds them."""

    transfers: list[Transfer]
    hashes: list[str]
    refused: int


def recipe_plant(recipe: Recipe) -> Plant:
    """The recipe's robot, or an :class:`InputError` naming ``robot``."""
    try:
        return load_plant(recipe.robot)
    except InputError as e:
        raise InputError(f"{recipe.source}: robot: {e}") from None


class Cell:
    """The shared objects of one recipe (module docstring)."""

    def __init__(
        self, recipe: Recipe, plant: Plant, settings: ExecutionSettings, actions: ActionSpace, worst_case: Payload
    ) -> None:
        self.recipe = recipe
        self.plant = plant
        self.settings = settings
        self.actions = actions
        self.worst_case = worst_case

    @classmethod
    def from_recipe(cls, recipe: Recipe) -> "Cell":
        """The cell of ``recipe``: every shared object is built here (or, the costly ones, on first use)."""
        plant = recipe_plant(recipe)
        return cls(
            recipe,
            plant,
            ExecutionSettings.from_sections(recipe.execution, recipe.limits),
            PAPER_ACTIONS if recipe.train.method == "proposed" else ActionSpace(recipe.train.budget_fractions),
            Payload(plant.payload_config.mass_range_kg[1]),
        )

    def __reduce__(self) -> tuple:
        """Pickled as its recipe (a cell built otherwise than by :meth:`from_recipe` does not travel)."""
        return Cell.from_recipe, (self.recipe,)

    # --- the plant that carries the payload --------------------------------------------------------

    @property
    def evaluation_plant(self) -> PlantSection:
        """The plant the evaluation runs on: ``eval.plant``, default the recipe's (training) ``plant``."""
        return self.recipe.eval.plant or self.recipe.plant

    @property
    def shift_plant(self) -> PlantSection:
        """The plant a depalletizing shift runs on: ``depalletize.plant``, default the recipe's ``plant``."""
        return self.recipe.depalletize.plant or self.recipe.plant

    def strut_plant(self, section: PlantSection | None = None) -> StrutPlant:
        """A fresh executor plant of ``section`` (default the recipe's ``plant``) on its own arm model."""
        section = section if section is not None else self.recipe.plant
        plant = recipe_plant(self.recipe)
        if section.kind == "pinocchio":
            return PinocchioStrutPlant(plant, self.settings.dt)
        try:
            fmu = open_fmu(section.fmu)
        except InputError as e:
            raise InputError(f"{self.recipe.source}: plant.fmu: {e}") from None
        return FmuStrutPlant(plant, fmu, section.mapping, section.parameters, self.settings.dt)

    def cup_model(self, section: PlantSection | None = None) -> CupModel | None:
        """The compliant cup of ``section`` (default the recipe's ``plant``) for ``oracle-compliant``: the
        FMU's start values of its cup parameters, overridden by ``parameters``; None for the rigid strut."""
        section = section if section is not None else self.recipe.plant
        if section.kind == "pinocchio":
            return None
        try:
            variables = open_fmu(section.fmu).variables
        except InputError as e:
            raise InputError(f"{self.recipe.source}: plant.fmu: {e}") from None
        values = {name: float(v.start) for name, v in variables.items() if v.start is not None}
        return CupModel.from_parameters(values | section.parameters, f"{self.recipe.source}: plant.fmu")

    def check_evaluation_plant(self) -> None:
        """An FMU ``eval.plant`` must open and map before any work starts (:class:`InputError` naming it)."""
        section = self.recipe.eval.plant
        if section is None or section.kind != "fmu":
            return
        try:
            resolve_channels(open_fmu(section.fmu), section.mapping, section.parameters)
        except InputError as e:
            raise InputError(f"{self.recipe.source}: eval.plant: {e}") from None

    # --- transfers -------------------------------------------------------------------------------

    @cached_property
    def planner(self) -> TransferPlanner:
        """The planner of the recipe's pallet -> conveyor transfers."""
        return TransferPlanner(self.recipe, self.plant)

    def rrt_transfer(
        self, name: str, path: JointPath, obstacle_height_m: float, velocity_factor: float = 1.0
    ) -> Transfer:
        """An RRT path timed under the plant's limits times ``timing.*_scaling`` (and ``velocity_factor``
        on the velocity: ``train.velocity_scalings``)."""
        timing = self.recipe.timing
        return Transfer(
            name,
            path,
            self.plant.velocity_limit * timing.velocity_scaling * velocity_factor,
            self.plant.acceleration_limit * timing.acceleration_scaling,
            timing.grid_per_segment,
            obstacle_height_m,
            timing.jerk_limit_rad_s3,
        )

    def planned_transfer(self, planned: PlannedTransfer, name: str | None = None) -> Transfer:
        """The transfer of a successful planning query (default name ``rrt-<plan_id>``)."""
        assert planned.plan.path is not None, "a failed query has no path"
        return self.rrt_transfer(name or f"rrt-{planned.plan_id}", planned.plan.path, planned.obstacle_height_m)

    def heldout_transfers(
        self,
        count: int,
        key: str,
        exclude: Collection[str] = (),
        keep: Callable[[Transfer], bool] | None = None,
        strict: bool = True,
        queries: dict[int, Query] | None = None,
        stream: int = HELDOUT_STREAM,
        prefix: str = "heldout",
    ) -> HeldOut:
        """``count`` RRT transfers of the held-out stream (module docstring), in query order: failed
        queries, paths in ``exclude`` (waypoint hashes of the run's pools) and transfers ``keep`` rejects
        are skipped. Obstacle heights are drawn uniformly in ``scene.obstacle_height_m`` from the same
        stream. Fewer than ``count`` in ``HELDOUT_ATTEMPTS * count`` queries: :class:`InputError` naming
        ``key`` if ``strict``, else the ones found. ``queries``: the queries planned before, by plan id,
        used instead of planning again; the new ones are added to it. ``stream`` and ``prefix``: another
        seed namespace and name (``<prefix>-<i>``): the benchmark suite's transfers."""
        seed = heldout_seed(self.recipe.seed, stream)
        low, high = self.recipe.scene.obstacle_height_m
        heights = np.random.default_rng(seed)
        queries = {} if queries is None else queries
        transfers, hashes, refused = [], [], 0
        for plan_id in range(HELDOUT_ATTEMPTS * count):
            if len(transfers) == count:
                break
            height = float(heights.uniform(low, high))
            if plan_id not in queries:
                planned = self.planner.plan(plan_id, height, seed=seed)
                queries[plan_id] = (height, planned.plan.path if planned.ok else None)
            height, path = queries[plan_id]
            if path is None:
                continue
            transfer = self.rrt_transfer(f"{prefix}-{plan_id}", path, height)
            fingerprint = waypoint_hash(transfer.path.waypoints)
            if fingerprint in exclude:
                refused += 1
                continue
            if keep is None or keep(transfer):
                transfers.append(transfer)
                hashes.append(fingerprint)
        if strict and len(transfers) < count:
            raise InputError(
                f"{self.recipe.source}: {key}: only {len(transfers)} of {count} held-out RRT transfers could be "
                f"planned and kept in {HELDOUT_ATTEMPTS * count} queries"
            )
        return HeldOut(transfers, hashes, refused)

    def meander_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The meander's joint velocity (rad/s) and acceleration (rad/s^2) limits (module docstring)."""
        path, timing, plant = self.recipe.evaluation_path, self.recipe.timing, self.plant
        assert path is not None
        velocity = (
            plant.velocity_limit * timing.velocity_scaling
            if path.velocity_limit_rad_s is None
            else np.full(plant.nq, path.velocity_limit_rad_s)
        )
        acceleration = (
            plant.acceleration_limit * timing.acceleration_scaling
            if path.acceleration_limit_rad_s2 is None
            else np.full(plant.nq, path.acceleration_limit_rad_s2)
        )
        return velocity, acceleration

    @cached_property
    def meander(self) -> Transfer:
        """The evaluation meander (paper Fig. 6); :class:`InputError` if the recipe defines none."""
        if self.recipe.evaluation_path is None:
            raise InputError(f"{self.recipe.source}: evaluation_path: the recipe defines no evaluation path")
        velocity, acceleration = self.meander_limits()
        path = JointPath(meander_waypoints(self.plant, self.recipe.evaluation_path))
        timing = self.recipe.timing
        return Transfer(
            "meander", path, velocity, acceleration, timing.grid_per_segment, jerk_limit=timing.jerk_limit_rad_s3
        )
