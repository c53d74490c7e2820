"""The planning stage: a pool of transfers from the pallet to the conveyor, one per obstacle height.

Each query (paper III-C, III-D): draw the obstacle height and the start and goal points (within the
recipe's ``spread_m`` of each), solve IK for the tool-down start (over the
pallet) and goal (over the conveyor), plan with OMPL (in all of joint space or, with
``planning.tool_orientation: level``, among the level-tool configurations), verify the spline, and time it under the
plant's joint limits. The result is the "original" trajectory that the retimer later slows down.
Infeasible queries are kept as failed records with a reason, never raised.
"""

from __future__ import annotations

import hashlib
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from evoplan_cli.data import publish, table_from_columns, write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.planning.ik import IKError, solve_ik, tool_down_pose
from evoplan_cli.planning.level import JointSubspace
from evoplan_cli.planning.rrt import GeometricPlan, plan_joint_path
from evoplan_cli.planning.scene import Workcell
from evoplan_cli.plant.model import Plant
from evoplan_cli.progress import tracked
from evoplan_cli.recipe import Recipe, ToolPose
from evoplan_cli.timing.parameterize import Trajectory, time_parameterize

PLANS_SCHEMA = pa.schema(
    [
        ("plan_id", pa.int64()),
        ("obstacle_height_m", pa.float64()),
        ("planner", pa.string()),
        ("status", pa.string()),
        ("reason", pa.string()),
        ("solve_time_s", pa.float64()),
        ("path_length_rad", pa.float64()),
        ("duration_s", pa.float64()),
        ("n_waypoints", pa.int64()),
        ("start_m", pa.list_(pa.float64())),
        ("goal_m", pa.list_(pa.float64())),
    ]
)
TRAJECTORIES_SCHEMA = pa.schema(
    [
        ("plan_id", pa.int64()),
        ("waypoint_index", pa.int64()),
        ("t", pa.float64()),
        ("q", pa.list_(pa.float64())),
        ("qd", pa.list_(pa.float64())),
        ("qdd", pa.list_(pa.float64())),
    ]
)


@dataclass(frozen=True)
class PlannedTransfer:
    """One query of the pool: the geometric plan and, when it succeeded, its timed trajectory."""

    plan_id: int
    obstacle_height_m: float
    start_m: tuple[float, ...]  # the drawn start and goal points of the sensor origin (world), m
    goal_m: tuple[float, ...]
    plan: GeometricPlan
    trajectory: Trajectory | None = None

    @property
    def ok(self) -> bool:
        return self.plan.status == "success"

    def row(self) -> dict:
        """The query's row of ``plans.parquet``."""
        path = self.plan.path
        return {
            "plan_id": self.plan_id,
            "obstacle_height_m": self.obstacle_height_m,
            "planner": self.plan.planner,
            "status": self.plan.status,
            "reason": self.plan.reason,
            "solve_time_s": self.plan.solve_time_s,
            "path_length_rad": path.length if path is not None else float("nan"),
            "duration_s": self.trajectory.duration if self.trajectory is not None else float("nan"),
            "n_waypoints": len(path.waypoints) if path is not None else 0,
            "start_m": list(self.start_m),
            "goal_m": list(self.goal_m),
        }


def planning_box(plant: Plant, recipe: Recipe) -> tuple[np.ndarray, np.ndarray]:
    """The joint box the planner samples (rad): the recipe's, which must lie inside the plant's limits."""
    planning = recipe.planning
    if planning.joint_lower_rad is None:
        return plant.lower.copy(), plant.upper.copy()
    lower, upper = np.array(planning.joint_lower_rad), np.array(planning.joint_upper_rad)
    if len(lower) != plant.nq:
        raise InputError(f"{recipe.source}: planning.joint_lower_rad: expected {plant.nq} values, got {len(lower)}")
    if np.any(lower < plant.lower - 1e-12) or np.any(upper > plant.upper + 1e-12):
        raise InputError(
            f"{recipe.source}: planning.joint_lower_rad: the planning box must lie inside the joint limits"
        )
    return lower, upper


def planning_space(plant: Plant, recipe: Recipe) -> JointSubspace:
    """The configurations the planner searches: all, or the level-tool set (``planning.tool_orientation``)."""
    if recipe.planning.tool_orientation == "free":
        return JointSubspace.full(plant.nq)
    try:
        return JointSubspace.level_tool(plant)
    except InputError as e:
        raise InputError(f"{recipe.source}: planning.tool_orientation: level needs {e}") from None


def query_seed(seed: int, plan_id: int) -> int:
    """A per-query seed (31 bits) derived from the recipe seed, independent of the other queries."""
    return int(np.random.SeedSequence([seed, plan_id]).generate_state(1)[0] % (2**31 - 2))


def waypoint_hash(waypoints: np.ndarray) -> str:
    """A fingerprint of a joint path: SHA-256 of its (K, nq) waypoints in rad, rounded to 1e-9 rad (so
    that the float64 values stored in ``trajectories.parquet`` and the planned ones agree; -0.0 is 0.0)."""
    rounded = np.round(np.asarray(waypoints, dtype=np.float64), 9) + 0.0
    return hashlib.sha256(np.ascontiguousarray(rounded).tobytes() + str(rounded.shape).encode()).hexdigest()


def obstacle_heights(recipe: Recipe) -> np.ndarray:
    """The pool's obstacle heights (m), uniform in the recipe's range, seeded by the recipe."""
    low, high = recipe.scene.obstacle_height_m
    return np.random.default_rng(recipe.seed).uniform(low, high, recipe.planning.queries)


class TransferPlanner:
    """Plans pallet -> conveyor transfers for one recipe on ``plant`` (collision models loaded once).

    ``certify=False`` plans without the certifying scenes: OMPL's own motion check and a dense re-check
    of every sample, the exact reference the fast checks are tested and benchmarked against (the same
    paths, several times slower; it counts every state of a motion against ``planning.max_checks``, so
    give it a larger budget).
    """

    def __init__(self, recipe: Recipe, plant: Plant, certify: bool = True) -> None:
        self.recipe = recipe
        self.plant = plant
        self.certify = certify
        self.lower, self.upper = planning_box(self.plant, recipe)
        self.space = planning_space(self.plant, recipe)
        self.workcell = Workcell(self.plant, recipe.scene, 0.5 * recipe.planning.max_motion_step_m)

    def _ik(
        self, pose: ToolPose, position_m: np.ndarray, accept: Callable[[np.ndarray], bool], rng: np.random.Generator
    ) -> np.ndarray:
        return solve_ik(
            self.plant,
            tool_down_pose(position_m, pose.yaw_rad),
            seeds=[self.plant.home],
            restarts=self.recipe.planning.ik_restarts,
            rng=rng,
            lower=self.lower,
            upper=self.upper,
            accept=accept,
            space=self.space,
        )

    def plan(self, plan_id: int, obstacle_height_m: float, seed: int | None = None) -> PlannedTransfer:
        """One query: start and goal points, IK for both, RRT, dense check, time parameterization.
        ``seed``: the seed its query seed derives from (default the recipe's)."""
        recipe, planner = self.recipe, self.recipe.planning.planner
        seed = query_seed(recipe.seed if seed is None else seed, plan_id)
        scene, planning_scene = self.workcell.scene(obstacle_height_m), self.workcell.planning_scene(obstacle_height_m)
        rng, points = np.random.default_rng(seed), np.random.default_rng([seed, 1])  # IK restarts; start and goal
        poses = {"start": recipe.scene.start, "goal": recipe.scene.goal}
        positions = {
            name: np.array(pose.position_m) + points.uniform(-1.0, 1.0, 3) * np.array(pose.spread_m)
            for name, pose in poses.items()
        }
        query = (plan_id, obstacle_height_m, tuple(positions["start"]), tuple(positions["goal"]))
        ends = []
        for name, pose in poses.items():
            try:
                ends.append(self._ik(pose, positions[name], planning_scene.is_valid, rng))
            except IKError as e:
                return PlannedTransfer(*query, GeometricPlan("failed", f"{name}: {e}", planner, 0.0))
        certifying = self.workcell.certifying_scenes(obstacle_height_m) if self.certify else []
        plan = plan_joint_path(
            scene,
            planning_scene,
            *ends,
            recipe.planning,
            self.lower,
            self.upper,
            seed,
            self.space,
            certifying,
        )
        if plan.path is None:
            return PlannedTransfer(*query, plan)
        timing = recipe.timing
        trajectory = time_parameterize(
            plan.path,
            self.plant.velocity_limit,
            self.plant.acceleration_limit,
            timing.velocity_scaling,
            timing.acceleration_scaling,
            timing.grid_per_segment,
        )
        return PlannedTransfer(*query, plan, trajectory)

    def pool(self) -> list[PlannedTransfer]:
        """Every query of the recipe, in plan_id order."""
        heights = obstacle_heights(self.recipe)
        return [self.plan(i, float(h)) for i, h in tracked(enumerate(heights), "plan", len(heights), "queries")]

    def queries(self, plan_ids: list[int]) -> list[PlannedTransfer]:
        """These queries of the pool (each planned exactly as :meth:`pool` plans it), in the order given."""
        heights = obstacle_heights(self.recipe)
        return [self.plan(i, float(heights[i])) for i in plan_ids]


def trajectories_table(transfers: list[PlannedTransfer]) -> pa.Table:
    """``trajectories.parquet``: the original waypoints (t, q, qd, qdd) of every successful transfer."""
    parts = [(tr.plan_id, tr.trajectory.waypoints()) for tr in transfers if tr.trajectory is not None]
    if not parts:
        return TRAJECTORIES_SCHEMA.empty_table()
    columns = {
        "plan_id": np.concatenate([np.full(len(w[0]), pid) for pid, w in parts]),
        "waypoint_index": np.concatenate([np.arange(len(w[0])) for _, w in parts]),
        **{name: np.concatenate([w[k] for _, w in parts]) for k, name in enumerate(("t", "q", "qd", "qdd"))},
    }
    return table_from_columns(columns, TRAJECTORIES_SCHEMA)


def write_plans(folder: Path, recipe: Recipe, transfers: list[PlannedTransfer]) -> None:
    """Publish plans.parquet, trajectories.parquet and meta/info.json as ``folder``'s result
    (:func:`~evoplan_cli.data.publish`: all of them or none)."""
    with publish(folder) as staging:
        write_table(staging / "plans.parquet", [tr.row() for tr in transfers], PLANS_SCHEMA)
        write_table(staging / "trajectories.parquet", trajectories_table(transfers))
        write_meta(staging, recipe, tables=["plans.parquet", "trajectories.parquet"])


def summarize(transfers: list[PlannedTransfer]) -> dict:
    solved = [tr for tr in transfers if tr.ok]
    return {
        "queries": len(transfers),
        "succeeded": len(solved),
        "failed": len(transfers) - len(solved),
        "median_solve_time_s": statistics.median(tr.plan.solve_time_s for tr in solved) if solved else None,
        "median_duration_s": statistics.median(tr.trajectory.duration for tr in solved) if solved else None,
    }


def summary_text(summary: dict) -> str:
    """One line: counts, median solve time and duration, output folder."""
    timing = ""
    if summary["succeeded"]:
        timing = f"; median solve {summary['median_solve_time_s']:.3f} s, median duration {summary['median_duration_s']:.2f} s"
    return (
        f"planned {summary['queries']} transfers: {summary['succeeded']} succeeded, {summary['failed']} failed"
        f"{timing}; wrote {summary['out']}"
    )
