"""`evoplan export`: JointTrajectory messages that read back to the executed motion; LeRobot ticks (no lerobot)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan, evoplan_main

from evoplan_cli.data import write_manifest
from evoplan_cli.export.lerobot import resample
from evoplan_cli.export.ros import read_joint_trajectory


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    proc = evoplan(
        "simulate",
        "recipes/paper-ur5.yaml",
        "--method",
        "speed-adjust",
        "--mass",
        "1.5",
        "--mass",
        "4.0",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize("encoding", ["yaml", "json"])
def test_export_round_trips_positions_and_times(simulated: Path, tmp_path: Path, encoding: str) -> None:
    proc = evoplan(
        "export", str(simulated), "--format", "ros", "--encoding", encoding, "--rate", "1000", "--out", str(tmp_path)
    )
    assert proc.returncode == 0, proc.stderr
    ticks = pd.read_parquet(simulated / "ticks.parquet")
    for index in (0, 1):
        message = read_joint_trajectory(tmp_path / f"episode_{index:04d}.{encoding}")
        assert message["joint_names"][0] == "shoulder_pan_joint" and len(message["joint_names"]) == 6
        mine = ticks[ticks.episode_index == index]
        times = [p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in message["points"]]
        np.testing.assert_allclose(times, mine.timestamp.to_numpy(), atol=1e-9)
        np.testing.assert_allclose([p["positions"] for p in message["points"]], np.stack(mine.q.to_numpy()), atol=1e-12)
        np.testing.assert_allclose(
            [p["velocities"] for p in message["points"]], np.stack(mine.qd.to_numpy()), atol=1e-12
        )


def test_export_decimates_but_keeps_the_goal(simulated: Path, tmp_path: Path) -> None:
    assert evoplan("export", str(simulated), "--rate", "50", "--out", str(tmp_path)).returncode == 0
    message = read_joint_trajectory(tmp_path / "episode_0000.yaml")
    mine = pd.read_parquet(simulated / "ticks.parquet").query("episode_index == 0")
    assert len(message["points"]) == pytest.approx(len(mine) / 20, abs=2)
    np.testing.assert_allclose(message["points"][-1]["positions"], mine.q.iloc[-1], atol=1e-12)
    assert np.all(
        np.diff([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in message["points"]]) > 0
    )


def test_export_of_a_folder_without_episodes_exits_2(tmp_path: Path) -> None:
    proc = evoplan("export", str(tmp_path))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "episodes.parquet" in proc.stderr


@pytest.mark.parametrize("rate", ["nan", "inf", "-inf", "0", "abc"])
def test_export_rate_must_be_a_finite_positive_number(simulated: Path, tmp_path: Path, rate: str) -> None:
    code, _, err = evoplan_main("export", str(simulated), "--rate", rate, "--out", str(tmp_path / "x"))
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: --rate"), err  # nan: a traceback, inf: exit 0
    assert not (tmp_path / "x").exists()


def test_export_at_a_rate_below_one_point_per_motion_keeps_both_ends(simulated: Path, tmp_path: Path) -> None:
    code, _, err = evoplan_main(
        "export", str(simulated), "--rate", "1e-320", "--out", str(tmp_path)
    )  # an OverflowError
    assert code == 0, err
    message = read_joint_trajectory(tmp_path / "episode_0000.yaml")
    mine = pd.read_parquet(simulated / "ticks.parquet").query("episode_index == 0")
    assert [p["positions"] for p in message["points"]] == [mine.q.iloc[0].tolist(), mine.q.iloc[-1].tolist()]


def test_export_of_a_truncated_or_undescribed_dataset_exits_2(simulated: Path, tmp_path: Path) -> None:
    truncated = tmp_path / "truncated"
    shutil.copytree(simulated, truncated)
    data = (truncated / "ticks.parquet").read_bytes()
    (truncated / "ticks.parquet").write_bytes(data[: len(data) // 2])
    code, _, err = evoplan_main("export", str(truncated), "--out", str(tmp_path / "a"))
    assert code == 2 and err.count("\n") == 1 and "ticks.parquet: does not match meta/manifest.json" in err, err
    write_manifest(truncated)  # a manifest that agrees: the Parquet reader itself must refuse it
    code, _, err = evoplan_main("export", str(truncated), "--out", str(tmp_path / "a"))
    assert code == 2 and err.count("\n") == 1 and "ticks.parquet: not a readable Parquet file" in err, err
    undescribed = tmp_path / "undescribed"
    shutil.copytree(simulated, undescribed)
    (undescribed / "meta" / "info.json").unlink()
    code, _, err = evoplan_main("export", str(undescribed), "--out", str(tmp_path / "b"))
    assert code == 2 and err.count("\n") == 1 and "meta/info.json: no such file" in err, err  # a FileNotFoundError


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbag2_reads_back_with_rosbags_to_the_ticks(simulated: Path, tmp_path: Path, storage: str) -> None:
    """The bag, read with rosbags' own Reader and type store, holds every tick of every episode."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "bag"
    proc = evoplan("export", str(simulated), "--format", "rosbag2", "--storage", storage, "--out", str(bag))
    assert proc.returncode == 0, proc.stderr
    ticks = pd.read_parquet(simulated / "ticks.parquet")
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {
            "/evoplan/joint_trajectory": 2,
            "/joint_states": len(ticks),
            "/evoplan/strut_wrench": len(ticks),
            "/evoplan/strut_wrench_measured": len(ticks),
        }
        states = [c for c in reader.connections if c.topic == "/joint_states"]
        wrenches = [c for c in reader.connections if c.topic == "/evoplan/strut_wrench"]
        positions, stamps = [], []
        for connection, stamp, raw in reader.messages(connections=states):
            positions.append(store.deserialize_cdr(raw, connection.msgtype).position)
            stamps.append(stamp)
        forces = [
            store.deserialize_cdr(raw, c.msgtype).wrench.force.x for c, _, raw in reader.messages(connections=wrenches)
        ]
    np.testing.assert_allclose(np.stack(positions), np.stack(ticks["q"].to_numpy()), atol=0)
    np.testing.assert_allclose(forces, np.stack(ticks["force"].to_numpy())[:, 0], atol=0)
    # the second episode starts one gap after the first ends, each on its own 1 kHz clock
    first = ticks["episode_index"].to_numpy() == ticks["episode_index"].iloc[0]
    gaps = np.diff(np.asarray(stamps, np.int64)) / 1e9
    np.testing.assert_allclose(gaps[: first.sum() - 1], np.diff(ticks["timestamp"].to_numpy()[first]), atol=1e-9)
    assert gaps[first.sum() - 1] == pytest.approx(1.0, abs=2e-3)


def test_rosbag2_bad_storage_is_a_usage_error(simulated: Path, tmp_path: Path) -> None:
    proc = evoplan("export", str(simulated), "--format", "rosbag2", "--storage", "zip", "--out", str(tmp_path / "b"))
    assert proc.returncode == 2 and "--storage" in proc.stderr and "Traceback" not in proc.stderr


def test_lerobot_resample_keeps_a_regular_grid_and_interpolates_an_irregular_one() -> None:
    t = np.arange(11) / 1000.0
    values = np.stack([np.sin(t), t], axis=1)
    assert resample(t, values, 1000) is values  # on the grid: the rows themselves
    jittered = np.sort(np.concatenate([[0.0, 0.0104], np.random.default_rng(0).uniform(0.0, 0.0104, 30)]))
    line = np.stack([2.0 + 3.0 * jittered, -jittered], axis=1)  # linear: interpolation is exact
    grid = np.arange(11) / 1000.0  # up to the last tick, 10.4 ms
    np.testing.assert_allclose(resample(jittered, line, 1000), np.stack([2.0 + 3.0 * grid, -grid], axis=1), atol=1e-12)


def test_lerobot_export_of_a_folder_without_steps_or_ticks_exits_2(tmp_path: Path) -> None:
    code, _, err = evoplan_main("export", str(tmp_path), "--format", "lerobot", "--out", str(tmp_path / "x"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "steps.parquet" in err


def test_lerobot_ticks_of_a_simulate_output_are_the_ticks_on_their_grid(simulated: Path, tmp_path: Path) -> None:
    """Without lerobot (tests/test_lerobot.py reads them with it): the data file holds the ticks, float32."""
    assert evoplan_main("export", str(simulated), "--format", "lerobot", "--out", str(tmp_path))[0] == 0
    assert not (tmp_path / "steps").exists()
    frames = pd.read_parquet(tmp_path / "ticks" / "data" / "chunk-000" / "file-000.parquet")
    ticks = pd.read_parquet(simulated / "ticks.parquet")
    np.testing.assert_allclose(np.stack(frames["observation.force"]), np.stack(ticks["force"]), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(frames["timestamp"], frames["frame_index"] / 1000.0, atol=1e-6)
