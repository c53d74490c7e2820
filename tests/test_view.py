"""`evoplan view`: the Rerun recording of an executed episode, read back with Rerun's own reader
(``rerun.chunk.RrdReader``): entities, sample counts and values against the ticks, and the arm's pose as
Rerun's URDF model composes it against Pinocchio's forward kinematics."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import pyarrow as pa
import pytest
from evoplan_run import evoplan, evoplan_main
from rerun.chunk import RrdReader

from evoplan_cli.plant import load_plant

pytestmark = pytest.mark.slow
VIOLATION_N, DROP_N = 8.0, 12.0  # lowered so that the tiny meander drops the heavy object without a policy


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory, tiny_recipe: Path) -> Path:
    """A tiny trained run and its evaluation (every method, two heavy trials) in eval/."""
    run = tmp_path_factory.mktemp("view") / "run"
    limits = ["--set", f"limits.violation_n={VIOLATION_N}", "--set", f"limits.drop_n={DROP_N}"]
    proc = evoplan("train", str(tiny_recipe), "--out", str(run), "--set", "train.episodes=8", *limits)
    assert proc.returncode == 0, proc.stderr
    sets = ["--set", "eval.trials=2", "--set", "eval.mass_range_kg=[4.6,5.0]", *limits]
    proc = evoplan("eval", str(tiny_recipe), "--model", str(run), "--out", str(run / "eval"), *sets)
    assert proc.returncode == 0, proc.stderr
    return run


def read_recording(path: Path) -> dict[str, list[pa.RecordBatch]]:
    """Every entity's chunks as record batches (static ones under ``<entity>#static``)."""
    batches: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    for chunk in RrdReader(path).store().stream():
        batches[chunk.entity_path + ("#static" if chunk.is_static else "")].append(chunk.to_record_batch())
    return dict(batches)


def column(rec: dict[str, list[pa.RecordBatch]], entity: str, name: str) -> list:
    """The rows of one column of an entity, over its chunks that have it; one-element lists unwrapped."""
    rows = [row for b in rec[entity] if name in b.schema.names for row in b.column(name).to_pylist()]
    return [row[0] if isinstance(row, list) and len(row) == 1 else row for row in rows]


def times_s(rec: dict[str, list[pa.RecordBatch]], entity: str) -> np.ndarray:
    return np.array([t.total_seconds() for t in column(rec, entity, "episode")])


def _pose(rec: dict[str, list[pa.RecordBatch]], entity: str, i: int) -> pin.SE3:
    x, y, z, w = column(rec, entity, "Transform3D:quaternion")[i]
    rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
    return pin.SE3(rotation, np.asarray(column(rec, entity, "Transform3D:translation")[i], float))


def test_recording_of_a_learned_episode(evaluated: Path, tmp_path: Path) -> None:
    out = tmp_path / "proposed.rrd"
    code, text, err = evoplan_main("view", str(evaluated), "--method", "proposed", "--mass", "4.8", "--out", str(out))
    assert code == 0, err
    episodes = pd.read_parquet(evaluated / "eval" / "episodes.parquet")
    proposed = episodes[episodes["method"] == "proposed"]
    row = proposed.iloc[int(np.argmin(np.abs(proposed["mass_kg"] - 4.8)))]
    ticks = pd.read_parquet(evaluated / "eval" / "ticks.parquet").query(f"episode_index == {row['episode_index']}")
    n = len(ticks)
    assert f"episode {row['episode_index']} (proposed" in text
    rec = read_recording(out)

    plant = load_plant("ur5")
    for joint in plant.joint_names:
        assert len(column(rec, f"/arm/joint_transforms/{joint}", "Transform3D:translation")) == n
    visuals = [k for k in rec if k.startswith("/arm/ur5/visual_geometries/") and column(rec, k, "Asset3D:blob")]
    assert len(visuals) == 7 and all(len(column(rec, k, "Asset3D:blob")[0]) > 1000 for k in visuals)  # meshes
    assert {"/cell/floor#static", "/cell/pallet#static", "/cell/conveyor#static"} <= set(rec)
    assert {"/payload/strut#static", "/payload/object#static"} <= set(rec)

    force = np.stack(ticks["force"].to_numpy())
    for axis, index in (("F_x", 0), ("F_y", 1)):
        np.testing.assert_allclose(column(rec, f"/force/{axis}", "Scalars:scalars"), force[:, index], rtol=1e-12)
        np.testing.assert_allclose(times_s(rec, f"/force/{axis}"), ticks["timestamp"], atol=1e-9)
    for name, value in (("violation", VIOLATION_N), ("drop", DROP_N)):
        assert column(rec, f"/force/limit/{name}_pos", "Scalars:scalars") == [value] * 2
        assert column(rec, f"/force/limit/{name}_neg", "Scalars:scalars") == [-value] * 2
    scales = 1.0 - 0.1 * np.asarray(row["actions"])
    np.testing.assert_allclose(column(rec, "/action/scale", "Scalars:scalars"), scales)
    assert len(column(rec, "/action/label", "TextLog:text")) == len(scales)
    assert "/events/drop" not in rec or row["dropped"]

    # the sensor frame as Rerun composes the URDF (static tf + joint transforms) = Pinocchio's payload_pose
    static = "/tf_static#static"
    children = column(rec, static, "Transform3D:child_frame")
    parent = {
        child: (up, k) for k, (child, up) in enumerate(zip(children, column(rec, static, "Transform3D:parent_frame")))
    }
    moving = {column(rec, f"/arm/joint_transforms/{j}", "Transform3D:child_frame")[0]: j for j in plant.joint_names}
    data = plant.model.createData()
    for i in (0, n // 2, n - 1):
        frame, pose = "tool0", pin.SE3.Identity()
        while frame in parent:
            up, k = parent[frame]
            step = _pose(rec, f"/arm/joint_transforms/{moving[frame]}", i) if frame in moving else _pose(rec, static, k)
            pose, frame = step * pose, up
        assert frame == "world"
        np.testing.assert_allclose(pose.homogeneous, _pose(rec, "/payload_pose", i).homogeneous, atol=1e-5)
        pin.framesForwardKinematics(plant.model, data, np.asarray(ticks["q"].iloc[i]))
        np.testing.assert_allclose(pose.homogeneous, data.oMf[plant.sensor_frame_id].homogeneous, atol=1e-5)


def test_recording_marks_the_drop(evaluated: Path, tmp_path: Path) -> None:
    episodes = pd.read_parquet(evaluated / "eval" / "episodes.parquet")
    dropped = episodes[episodes["dropped"]]
    assert len(dropped), "the lowered drop limit should drop the heavy object of 'original'"
    index = int(dropped["episode_index"].iloc[0])
    out = tmp_path / "drop.rrd"
    code, text, err = evoplan_main("view", str(evaluated), "--episode", str(index), "--out", str(out))
    assert code == 0 and "dropped" in text, err
    rec = read_recording(out)
    last = pd.read_parquet(evaluated / "eval" / "ticks.parquet").query(f"episode_index == {index}")["timestamp"].max()
    assert len(column(rec, "/events/drop", "TextLog:text")) == 1 and abs(times_s(rec, "/events/drop")[0] - last) < 1e-9
    assert len(column(rec, "/events/drop_point", "Points3D:positions")) == 1
    assert "/action/scale" not in rec  # a fixed timing: no decisions


@pytest.mark.parametrize(
    "args, message",
    [
        (["--episode", "999"], "--episode: no episode 999"),
        (["--method", "nope"], "--method: no episode of 'nope'"),
        (["--episode", "0", "--method", "original"], "--episode: give either"),
        (["--mass", "2.0"], "--mass: needs --method"),
    ],
)
def test_bad_selection_exits_2_with_one_line(evaluated: Path, tmp_path: Path, args: list[str], message: str) -> None:
    code, _, err = evoplan_main("view", str(evaluated), *args, "--out", str(tmp_path / "x.rrd"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err
