"""The `evoplan simulate` command: run one method on the evaluation meander or on an RRT transfer.

Writes ``episodes.parquet``, ``ticks.parquet`` and ``meta/info.json`` into the output folder and
returns one summary row per episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evoplan_cli.data import write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.fmu.plant import strut_plant_from_recipe
from evoplan_cli.planning.meander import meander_limits, meander_waypoints
from evoplan_cli.planning.pool import TransferPlanner
from evoplan_cli.plant import FEATURE_NAMES, Payload, Plant, load_plant
from evoplan_cli.recipe import Recipe
from evoplan_cli.simulation.dataset import EPISODES_SCHEMA, EpisodeInfo, episode_row, ticks_table
from evoplan_cli.simulation.executor import ExecutionSettings
from evoplan_cli.simulation.methods import BASELINES, Transfer, run_baseline
from evoplan_cli.simulation.servo import ServoModel
from evoplan_cli.timing.path import JointPath


def execution_settings(recipe: Recipe) -> ExecutionSettings:
    """The executor's settings from the recipe's ``limits`` and ``execution`` sections."""
    ex = recipe.execution
    servo = ServoModel(**ex.servo.model_dump()) if ex.servo is not None else None
    return ExecutionSettings(
        rate_hz=ex.rate_hz,
        violation_n=recipe.limits.violation_n,
        drop_n=recipe.limits.drop_n,
        settle_s=ex.settle_s,
        feature_mask=tuple(ex.feature_mask),
        servo=servo,
    )


def meander_transfer(plant: Plant, recipe: Recipe) -> Transfer:
    """The evaluation meander (paper Fig. 6) with its own joint limits."""
    if recipe.evaluation_path is None:
        raise InputError(f"{recipe.source}: evaluation_path: the recipe defines no evaluation path")
    velocity, acceleration = meander_limits(plant, recipe.evaluation_path)
    path = JointPath(meander_waypoints(plant, recipe.evaluation_path))
    return Transfer("meander", path, velocity, acceleration, recipe.timing.grid_per_segment)


def rrt_transfer(plant: Plant, recipe: Recipe, seed: int) -> Transfer:
    """One RRT transfer pallet -> conveyor; the obstacle height is drawn from the recipe range with ``seed``."""
    low, high = recipe.scene.obstacle_height_m
    height = float(np.random.default_rng(seed).uniform(low, high))
    planned = TransferPlanner(recipe, plant).plan(seed, height)
    if not planned.ok:
        raise InputError(f"--path rrt --seed {seed}: planning failed ({planned.plan.reason})")
    return Transfer(
        f"rrt-{seed}",
        planned.plan.path,
        plant.velocity_limit,
        plant.acceleration_limit,
        recipe.timing.grid_per_segment,
        height,
    )


def run_simulate(recipe: Recipe, method: str, masses: list[float], path_kind: str, seed: int, out: Path) -> list[dict]:
    if method not in BASELINES:
        raise InputError(f"--method: unknown method '{method}' (known: {', '.join(BASELINES)})")
    for mass in masses:
        if mass < 0:
            raise InputError(f"--mass: must be >= 0 kg, got {mass}")
    plant = load_plant(recipe.robot)
    heaviest = plant.payload_config.mass_range_kg[1]
    transfer = meander_transfer(plant, recipe) if path_kind == "meander" else rrt_transfer(plant, recipe, seed)
    settings = execution_settings(recipe)
    strut = strut_plant_from_recipe(recipe, plant, settings.dt)
    planned = transfer.original().duration
    rows, episodes = [], []
    for index, mass in enumerate(masses):
        payload = Payload(mass)
        episode = run_baseline(method, transfer, plant, strut, payload, settings, Payload(heaviest), seed)
        info = EpisodeInfo(index, plant.name, method, transfer.name, payload, transfer.obstacle_height_m, seed, planned)
        rows.append(episode_row(info, episode) | episode.extra)
        episodes.append((index, episode))
    write_table(out / "episodes.parquet", [{k: r[k] for k in EPISODES_SCHEMA.names} for r in rows], EPISODES_SCHEMA)
    write_table(out / "ticks.parquet", ticks_table(episodes))
    write_meta(out, recipe, FEATURE_NAMES, tables=["episodes.parquet", "ticks.parquet"], method=method)
    return rows


def episode_line(row: dict) -> str:
    """One line per episode for the terminal."""
    status = f"DROPPED at {row['drop_time_s']:.3f} s" if row["dropped"] else f"{row['violations']} violating waypoints"
    extra = f", override {row['override']:.3f}" if "override" in row else ""
    extra += f", identified {row['identified_mass_kg']:.3f} kg" if "identified_mass_kg" in row else ""
    return (
        f"{row['method']:<24} {row['path']:<8} m={row['mass_kg']:.2f} kg  T={row['executed_time_s']:.3f} s "
        f"(planned {row['planned_time_s']:.3f} s)  peak |Fx| {row['peak_fx_n']:.2f} N |Fy| {row['peak_fy_n']:.2f} N  "
        f"{status}{extra}"
    )
