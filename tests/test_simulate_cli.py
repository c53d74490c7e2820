"""`evoplan simulate`: datasets in the documented schema, one line per episode, exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan

from evoplan_cli.cell import Cell
from evoplan_cli.recipe import load_recipe

EPISODE_COLUMNS = {
    "episode_index",
    "robot",
    "method",
    "mass_kg",
    "com_offset_m",
    "obstacle_height_m",
    "seed",
    "planned_time_s",
    "executed_time_s",
    "peak_fx_n",
    "peak_fy_n",
    "violations",
    "dropped",
}
TICK_COLUMNS = {"episode_index", "timestamp", "q", "qd", "qdd", "force", "torque", "accel"}


def test_simulate_writes_episodes_and_ticks(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    proc = evoplan(
        "simulate",
        "recipes/paper-ur5.yaml",
        "--method",
        "original",
        "--mass",
        "1.0",
        "--mass",
        "4.89",
        "--out",
        str(out),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert [row["dropped"] for row in report["episodes"]] == [False, True]
    episodes = pd.read_parquet(out / "episodes.parquet")
    ticks = pd.read_parquet(out / "ticks.parquet")
    assert EPISODE_COLUMNS <= set(episodes.columns) and TICK_COLUMNS <= set(ticks.columns)
    assert len(episodes) == 2 and episodes["dropped"].tolist() == [False, True]
    first = ticks[ticks.episode_index == 0]
    assert np.allclose(np.diff(first.timestamp), 1e-3)  # 1 kHz
    assert len(first.q.iloc[0]) == 6 and len(first.force.iloc[0]) == 3
    # the episode row agrees with its ticks
    peak_fy = np.abs(np.stack(first.force.to_numpy())[:, 1]).max()
    assert episodes.peak_fy_n.iloc[0] == pytest.approx(peak_fy)
    assert (out / "meta" / "info.json").is_file()


def test_simulate_rrt_path_with_a_seed(tmp_path: Path) -> None:
    out = tmp_path / "rrt"
    proc = evoplan(
        "simulate",
        "recipes/quickstart.yaml",
        "--method",
        "speed-adjust",
        "--path",
        "rrt",
        "--seed",
        "3",
        "--mass",
        "4.0",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    row = pd.read_parquet(out / "episodes.parquet").iloc[0]
    assert row.path == "rrt-3" and 0.0 <= row.obstacle_height_m <= 1.0
    assert not row.dropped and max(row.peak_fx_n, row.peak_fy_n) <= 15.0
    assert "speed-adjust" in proc.stdout and "rrt-3" in proc.stdout


def test_simulate_rrt_path_is_timed_under_the_recipes_scaling(tmp_path: Path) -> None:
    """``timing.acceleration_scaling`` applies to the RRT transfer as to the planned pool: the planned
    time is the planner's own trajectory duration for the same query (seed 3: plan 3, obstacle height
    drawn with seed 3)."""
    args = ["--method", "original", "--path", "rrt", "--seed", "3", "--mass", "1.0", "--json"]
    times = {}
    for scaling in (1.0, 0.5):
        overrides = [f"timing.acceleration_scaling={scaling}"]
        out = tmp_path / str(scaling)
        proc = evoplan("simulate", "recipes/quickstart.yaml", *args, "--set", overrides[0], "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        times[scaling] = json.loads(proc.stdout)["episodes"][0]["planned_time_s"]
        cell = Cell.from_recipe(load_recipe("recipes/quickstart.yaml", overrides))
        planned = cell.planner.plan(3, float(np.random.default_rng(3).uniform(0.0, 1.0)))
        assert times[scaling] == pytest.approx(planned.trajectory.duration, rel=1e-9)
    assert times[0.5] > times[1.0]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--method", "fastest"], "--method: unknown method 'fastest'"),
        (["--method", "oracle", "--mass", "-2"], "--mass"),
        (["--method", "oracle", "--set", "limits.drop_n=5"], "limits"),
        (["--method", "oracle", "--set", "execution.rate_hz=3"], "execution.rate_hz"),
        (["--method", "oracle", "--set", "execution.feature_mask=[smell]"], "execution.feature_mask"),
    ],
)
def test_simulate_bad_input_exits_2(tmp_path: Path, args: list[str], fragment: str) -> None:
    proc = evoplan("simulate", "recipes/paper-ur5.yaml", *args, "--out", str(tmp_path / "x"))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()  # nothing half-written
