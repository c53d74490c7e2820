"""`evoplan simulate`: one baseline on the evaluation meander or on one RRT transfer.

Writes ``episodes.parquet``, ``ticks.parquet`` and ``meta/info.json`` into the output folder and
prints one line per episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evoplan_cli.baselines.methods import BASELINES, run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.data import publish, write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.plant import FEATURE_NAMES, Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.dataset import EPISODES_SCHEMA, EpisodeInfo, episode_row, ticks_table
from evoplan_cli.timing.transfer import Transfer

DEFAULT_MASS_KG = 4.89  # the paper's case (Fig. 9)


def default_out(method: str) -> Path:
    """``datasets/simulate-<method>`` (relative to the working directory)."""
    return Path("datasets") / f"simulate-{method}"


def rrt_transfer(cell: Cell, seed: int) -> Transfer:
    """One RRT transfer pallet -> conveyor; the obstacle height is drawn from the recipe range with ``seed``."""
    low, high = cell.recipe.scene.obstacle_height_m
    height = float(np.random.default_rng(seed).uniform(low, high))
    planned = cell.planner.plan(seed, height)
    if not planned.ok:
        raise InputError(f"--path rrt --seed {seed}: planning failed ({planned.plan.reason})")
    return cell.planned_transfer(planned)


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


def run(
    recipe_path: str,
    overrides: list[str],
    method: str,
    masses: list[float],
    path_kind: str,
    seed: int,
    out: Path | None,
) -> tuple[dict, str]:
    recipe = load_recipe(recipe_path, overrides)
    if method not in BASELINES:
        raise InputError(f"--method: unknown method '{method}' (known: {', '.join(BASELINES)})")
    masses = masses or [DEFAULT_MASS_KG]
    folder = Path(out) if out is not None else default_out(method)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder, evaluation_path=path_kind == "meander", masses_kg=masses)
        rows = simulate(cell, method, masses, path_kind, seed, folder)
    text = "\n".join([*map(episode_line, rows), f"wrote {folder}"])
    return {"out": str(folder), "episodes": rows}, text


def simulate(cell: Cell, method: str, masses: list[float], path_kind: str, seed: int, folder: Path) -> list[dict]:
    """Run ``method`` once per mass and publish the episodes into ``folder``; the episode rows."""
    transfer = cell.meander if path_kind == "meander" else rrt_transfer(cell, seed)
    strut = cell.strut_plant()
    planned = transfer.original().duration
    rows, episodes = [], []
    for index, mass in enumerate(masses):
        payload = Payload(mass)
        episode = run_baseline(
            method, transfer, cell.plant, strut, payload, cell.settings, cell.worst_case, seed, cell.cup_model()
        )
        info = EpisodeInfo(
            index, cell.plant.name, method, transfer.name, payload, transfer.obstacle_height_m, seed, planned
        )
        rows.append(episode_row(info, episode) | episode.extra)
        episodes.append((index, episode))
    with publish(folder) as staging:
        episode_rows = [{k: r[k] for k in EPISODES_SCHEMA.names} for r in rows]
        write_table(staging / "episodes.parquet", episode_rows, EPISODES_SCHEMA)
        write_table(staging / "ticks.parquet", ticks_table(episodes))
        tables = ["episodes.parquet", "ticks.parquet"]
        write_meta(staging, cell.recipe, FEATURE_NAMES, tables=tables, method=method)
    return rows
