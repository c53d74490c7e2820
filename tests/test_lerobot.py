"""`evoplan export --format lerobot`, read back with lerobot's own ``LeRobotDataset`` (the optional extra
``lerobot``), and written side by side with lerobot's own writer for the format.

lerobot pins its own torch, so CI runs this file in a separate virtual environment (``.ci/run``) with
``EVOPLAN_REQUIRE_LEROBOT=1``, where a missing lerobot is an error; elsewhere, without the extra, the file
is skipped with that reason (shown by ``pytest -ra``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from evoplan_run import evoplan

try:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
except ImportError as e:
    if os.environ.get("EVOPLAN_REQUIRE_LEROBOT"):  # .ci/run's lerobot environment: it must be there
        raise ImportError(
            f"tests/test_lerobot.py: EVOPLAN_REQUIRE_LEROBOT is set but lerobot is missing ({e})"
        ) from None
    pytest.skip(
        "lerobot is not installed (the `lerobot` extra, in a virtual environment of its own: .ci/run runs this "
        "file there with EVOPLAN_REQUIRE_LEROBOT=1)",
        allow_module_level=True,
    )

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", autouse=True)
def datasets_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Hugging Face ``datasets`` (under LeRobotDataset) caches the Parquet it reads: here, not in the user's cache."""
    import datasets

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(datasets.config, "HF_DATASETS_CACHE", tmp_path_factory.mktemp("hf-datasets"))
        yield


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory, tiny_recipe: Path) -> Path:
    """A tiny training run (steps.parquet) with an executed evaluation in eval/ (ticks.parquet)."""
    run = tmp_path_factory.mktemp("run") / "run"
    sets = ["--set", "train.episodes=8", "--set", "train.checkpoint_every=8"]
    proc = evoplan("train", str(tiny_recipe), "--out", str(run), *sets)
    assert proc.returncode == 0, proc.stderr
    proc = evoplan(
        "simulate",
        str(tiny_recipe),
        "--method",
        "original",
        "--mass",
        "1.0",
        "--mass",
        "4.0",
        "--out",
        str(run / "eval"),
    )
    assert proc.returncode == 0, proc.stderr
    return run


@pytest.fixture(scope="module")
def exported(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("lerobot") / "export"
    proc = evoplan("export", str(run_dir), "--format", "lerobot", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _frames(dataset: LeRobotDataset) -> pd.DataFrame:
    return dataset.hf_dataset.with_format(None).to_pandas()


def _stack(column: pd.Series) -> np.ndarray:
    return np.stack(column.to_numpy())


def test_steps_open_in_lerobot_frame_for_frame(exported: Path, run_dir: Path) -> None:
    dataset = LeRobotDataset("evoplan/steps", root=exported / "steps")
    source = pd.read_parquet(run_dir / "steps.parquet").sort_values(["episode_index", "frame_index"], kind="stable")
    frames = _frames(dataset)
    assert dataset.meta.info["codebase_version"] == "v3.0"
    assert len(dataset) == len(source) and dataset.num_episodes == source["episode_index"].nunique()
    np.testing.assert_array_equal(_stack(frames["observation.state"]), _stack(source["observation.state"]))
    np.testing.assert_array_equal(frames["observation.waypoint_time"], source["timestamp"])
    for column in ("action", "next.reward", "next.done", "episode_index", "frame_index"):
        np.testing.assert_array_equal(frames[column], source[column], err_msg=column)
    # the decision clock: regular at fps
    np.testing.assert_allclose(frames["timestamp"], frames["frame_index"] / dataset.fps, atol=1e-6)
    names = json.loads((run_dir / "meta" / "info.json").read_text())["feature_names"]
    assert dataset.meta.features["observation.state"]["names"] == names
    # LeRobot's own indexing (torch path): one frame, and its episode's range
    last = len(dataset) - 1
    item = dataset[last]
    assert int(item["episode_index"]) == source["episode_index"].iloc[-1] and bool(item["next.done"])
    assert item["task"] == dataset.meta.tasks.index[0]
    episode = dataset.meta.episodes[int(item["episode_index"])]
    assert episode["dataset_to_index"] == len(dataset)


def test_ticks_open_in_lerobot_frame_for_frame(exported: Path, run_dir: Path) -> None:
    dataset = LeRobotDataset(
        "evoplan/ticks", root=exported / "ticks", delta_timestamps={"observation.force": [-0.001, 0]}
    )
    source = pd.read_parquet(run_dir / "eval" / "ticks.parquet")
    frames = _frames(dataset)
    assert dataset.fps == 1000 and len(dataset) == len(source) and dataset.num_episodes == 2
    pairs = {
        "observation.state": "q",
        "observation.velocity": "qd",
        "observation.acceleration": "qdd",
        "observation.force": "force",
        "observation.torque": "torque",
        "observation.force_measured": "force_measured",
        "observation.accel": "accel",
    }
    for feature, column in pairs.items():
        np.testing.assert_allclose(
            _stack(frames[feature]), _stack(source[column]), rtol=1e-6, atol=1e-6, err_msg=feature
        )  # float32 of the float64 source
    np.testing.assert_allclose(frames["timestamp"], source["timestamp"], atol=1e-6)
    np.testing.assert_array_equal(frames["episode_index"], source["episode_index"])
    assert list(dataset.meta.tasks.index) == ["original"]
    # a delta-timestamp query through LeRobot: the previous tick's force
    item = dataset[5]
    np.testing.assert_allclose(item["observation.force"].numpy(), _stack(source["force"])[4:6], rtol=1e-6, atol=1e-6)
    stats = dataset.meta.stats["observation.force"]
    np.testing.assert_allclose(stats["max"], _stack(source["force"]).max(axis=0), rtol=1e-6)
    np.testing.assert_allclose(stats["mean"], _stack(source["force"]).mean(axis=0), rtol=1e-6, atol=1e-5)


def _rewrite_with_lerobot(root: Path, reference: Path) -> None:
    """The frames of the dataset ``root``, written again by lerobot's ``LeRobotDataset.create`` into ``reference``."""
    ours = LeRobotDataset("evoplan/ours", root=root)
    features = {k: v for k, v in ours.meta.features.items() if k not in ("timestamp", "frame_index", "episode_index")}
    features = {k: v for k, v in features.items() if k not in ("index", "task_index")}
    theirs = LeRobotDataset.create("evoplan/theirs", fps=ours.fps, features=features, root=reference, use_videos=False)
    frames = _frames(ours)
    tasks = list(ours.meta.tasks.index)
    for _, episode in frames.groupby("episode_index", sort=True):
        for _, row in episode.iterrows():
            frame = {k: np.asarray(row[k], dtype=features[k]["dtype"]).reshape(features[k]["shape"]) for k in features}
            theirs.add_frame({**frame, "task": tasks[int(row["task_index"])]})
        theirs.save_episode()
    theirs.finalize()


@pytest.mark.parametrize("name", ["steps", "ticks"])
def test_layout_matches_lerobots_own_writer(exported: Path, tmp_path: Path, name: str) -> None:
    ours, theirs = exported / name, tmp_path / name
    _rewrite_with_lerobot(ours, theirs)
    files = {p.relative_to(ours) for p in ours.rglob("*") if p.is_file()}
    assert files == {p.relative_to(theirs) for p in theirs.rglob("*") if p.is_file()}
    info, reference = (json.loads((root / "meta" / "info.json").read_text()) for root in (ours, theirs))
    assert info == {**reference, "robot_type": "ur5"}  # lerobot's create() leaves robot_type None
    data = "data/chunk-000/file-000.parquet"
    assert pq.read_schema(ours / data).remove_metadata() == pq.read_schema(theirs / data).remove_metadata()
    hf = (json.loads(pq.read_schema(root / data).metadata[b"huggingface"])["info"] for root in (ours, theirs))
    assert next(hf) == next(hf)
    episodes = "meta/episodes/chunk-000/file-000.parquet"
    mine, other = (pq.read_table(root / episodes) for root in (ours, theirs))
    assert mine.schema == other.schema
    plain = [c for c in mine.column_names if not c.startswith("stats/")]
    assert mine.select(plain).to_pylist() == other.select(plain).to_pylist()
    # quantiles: ours exact, lerobot's from histograms; lerobot reduces float32 features in float32, we in float64
    for column in mine.column_names:
        if column.startswith("stats/") and column.rsplit("/", 1)[1] in ("min", "max", "mean", "std", "count"):
            values = (np.array(table[column].to_pylist(), float) for table in (mine, other))
            np.testing.assert_allclose(next(values), next(values), rtol=1e-3, atol=1e-4, err_msg=column)
    tasks = (pd.read_parquet(root / "meta" / "tasks.parquet") for root in (ours, theirs))
    pd.testing.assert_frame_equal(next(tasks), next(tasks))
