"""`evoplan simulate`: datasets in the documented schema, one line per episode, exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan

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
