"""Export executed trajectories as ROS ``trajectory_msgs/JointTrajectory`` messages (YAML or JSON).

One message per episode of a dataset folder (``episodes.parquet`` + ``ticks.parquet``, as written by
``simulate`` and ``eval``), with the field names of the ROS message so that a ROS or MoveIt user can
replay it (``rostopic pub``/``ros2 topic pub`` from YAML, or a small script from JSON):

    joint_names: [...]
    points: [{positions, velocities, accelerations, time_from_start: {sec, nanosec}}, ...]

The 1 kHz ticks are decimated to ``rate_hz`` (the last tick, at rest at the goal, is always kept).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from evoplan_cli.data import META_FILE, atomic_write, read_meta, read_table, verify_manifest
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Plant, load_plant


def _duration(t: float) -> dict:
    """builtin_interfaces/Duration (ROS 2 field names; ROS 1 ``secs``/``nsecs`` hold the same numbers)."""
    sec = int(np.floor(t))
    return {"sec": sec, "nanosec": int(round((t - sec) * 1e9))}


def joint_trajectory(joint_names: list[str], ticks: pd.DataFrame, rate_hz: float) -> dict:
    """One JointTrajectory from one episode's ticks (timestamps in s from the motion start)."""
    t = ticks["timestamp"].to_numpy()
    points_per_tick = rate_hz * float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    # a rate below one point per motion keeps both ends (and 1 / points_per_tick could overflow)
    step = len(t) if points_per_tick * len(t) < 1.0 else max(1, int(round(1.0 / points_per_tick)))
    keep = np.unique(np.append(np.arange(0, len(t), step), len(t) - 1))
    q, qd, qdd = (np.stack(ticks[c].to_numpy())[keep] for c in ("q", "qd", "qdd"))
    points = [
        {
            "positions": q[i].tolist(),
            "velocities": qd[i].tolist(),
            "accelerations": qdd[i].tolist(),
            "time_from_start": _duration(float(t[keep[i]])),
        }
        for i in range(len(keep))
    ]
    return {"joint_names": list(joint_names), "points": points}


def read_joint_trajectory(path: Path) -> dict:
    """Read back a message written by :func:`export_ros` (YAML or JSON, by suffix)."""
    text = Path(path).read_text()
    return json.loads(text) if Path(path).suffix == ".json" else yaml.safe_load(text)


def dataset_folder(run_dir: Path) -> Path:
    """The folder holding the executed episodes: ``run_dir`` itself (simulate) or its ``eval/`` (a run)."""
    for folder in (Path(run_dir), Path(run_dir) / "eval"):
        if (folder / "episodes.parquet").is_file() and (folder / "ticks.parquet").is_file():
            return folder
    raise InputError(f"{run_dir}: no episodes.parquet + ticks.parquet here or in eval/ (a simulate or eval output)")


@dataclass(frozen=True)
class ExecutedDataset:
    """The executed episodes of a simulate or eval output: the arm, and its episode and tick rows."""

    folder: Path
    plant: Plant
    episodes: pd.DataFrame
    ticks: pd.DataFrame

    def episode_ticks(self, index: int) -> pd.DataFrame:
        return self.ticks[self.ticks["episode_index"] == index]


def recipe_robot(folder: Path) -> str:
    """The ``robot`` of the recipe in a dataset folder's ``meta/info.json``."""
    recipe = read_meta(folder).get("recipe")
    robot = recipe.get("robot") if isinstance(recipe, dict) else None
    if not isinstance(robot, str):
        raise InputError(f"{Path(folder) / META_FILE}: recipe.robot: missing, not an evoplan dataset folder")
    return robot


def verify_executed(folder: Path) -> None:
    """A simulate or eval output's episodes, ticks and meta as its manifest lists them (else an :class:`InputError`)."""
    verify_manifest(
        folder, ("episodes.parquet", "ticks.parquet", META_FILE.as_posix()), remedy="re-run the simulate or eval"
    )


def read_executed(run_dir: Path) -> ExecutedDataset:
    """Read the episodes and ticks of ``run_dir`` (or its ``eval/``, checked against its manifest) and the
    arm its recipe names; the episodes are those with ticks (an evaluation records the meander's, not the
    held-out transfers')."""
    folder = dataset_folder(run_dir)
    verify_executed(folder)
    robot = recipe_robot(folder)
    episodes = read_table(folder / "episodes.parquet").to_pandas()
    ticks = read_table(folder / "ticks.parquet").to_pandas()
    recorded = episodes["episode_index"].isin(ticks["episode_index"].unique())  # held-out runs keep no ticks
    return ExecutedDataset(folder, load_plant(robot), episodes[recorded], ticks)


def check_rate(rate_hz: float) -> None:
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(f"--rate: must be a finite number > 0 Hz, got {rate_hz}")


def export_ros(run_dir: Path, out: Path, encoding: str = "yaml", rate_hz: float = 100.0) -> list[Path]:
    """Write ``out/episode_<i>.<encoding>`` for every executed episode of ``run_dir``; returns the files."""
    if encoding not in ("yaml", "json"):
        raise InputError(f"--encoding: unknown encoding '{encoding}' (yaml, json)")
    check_rate(rate_hz)
    data = read_executed(run_dir)
    written = []
    for index in data.episodes["episode_index"]:
        message = joint_trajectory(data.plant.joint_names, data.episode_ticks(index), rate_hz)
        text = json.dumps(message) if encoding == "json" else yaml.safe_dump(message, sort_keys=False)
        written.append(
            atomic_write(Path(out) / f"episode_{index:04d}.{encoding}", lambda f, b=text.encode(): f.write(b))
        )
    return written
