"""LeRobot v3.0 datasets of a run's learning steps and executed ticks, written with pyarrow (no
``lerobot`` at run time), in the layout ``lerobot`` 0.4's ``LeRobotDataset(repo_id, root=...)`` reads:

    meta/info.json                              codebase_version "v3.0", fps, features, totals, paths
    meta/stats.json                             min, max, mean, std, count, q01 ... q99 of every feature
    meta/tasks.parquet                          task strings (pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet    one row per episode: length, data file, frame range,
                                                its own stats (``stats/<feature>/<stat>``)
    data/chunk-000/file-000.parquet ...         one row per frame; a new file every ~100 MB of frames

Two datasets (each its own root):

- ``steps``: the decisions of ``steps.parquet`` (training). A decision is an event, not a sample: the
  waypoints of an episode fall at irregular times that the policy's own actions change, and resampling
  would repeat or drop rewards. So a frame is one decision and ``timestamp`` is the *decision clock*
  ``frame_index / fps``, ``fps`` the median decision rate of the source (rounded, at least 1); the
  executed time of each decision (s from the motion start) is kept as ``observation.waypoint_time``.
- ``ticks``: the executed control ticks of ``ticks.parquet`` (``simulate``/``eval``) at the control
  rate (``fps`` = 1 / median tick interval, 1000 Hz by default). Ticks on the regular grid
  ``t0 + k / fps`` (to 1 µs) are copied; otherwise every channel is linearly interpolated onto that grid
  from the episode's first to its last tick (:func:`resample`). ``task`` is the episode's method.

Both renumber episodes 0..N-1 in the order of their source ``episode_index`` (LeRobot addresses
episodes by position) and store float channels as float32 (LeRobot's convention; the source Parquet
keeps float64). Statistics are exact (``numpy.quantile``, linear), where ``lerobot`` estimates its
quantiles from histograms; the dataset-wide ones are computed over all frames, not merged per episode.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from evoplan_cli.data import META_FILE, atomic_write, read_meta, read_table, verify_manifest
from evoplan_cli.errors import InputError
from evoplan_cli.export.ros import dataset_folder, recipe_robot, verify_executed
from evoplan_cli.plant import load_plant

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder (lerobot's default)
DATA_FILES_SIZE_MB = 100  # a new data file once this many MB of frames (Arrow, uncompressed) are in one
VIDEO_FILES_SIZE_MB = 200  # lerobot's default; these datasets hold no videos
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH = "data/" + CHUNK_FILE
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
REGULAR_TOLERANCE_S = 1e-6
DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
_ARROW = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_()}


@dataclass(frozen=True)
class Frames:
    """One dataset's frames: per-frame columns (1-D: scalar feature, 2-D: vector feature) with their
    feature names, episode lengths (episodes 0..N-1 in order) and each episode's task."""

    columns: dict[str, np.ndarray]
    names: dict[str, list[str] | None]
    lengths: np.ndarray
    tasks: list[str]
    fps: int


def resample(t: np.ndarray, values: np.ndarray, fps: int) -> np.ndarray:
    """``values`` (N, k) sampled at times ``t`` (s, increasing), on the grid ``t[0] + j / fps`` up to
    ``t[-1]``: the rows themselves when ``t`` is on that grid, else linear interpolation per column."""
    n = int(np.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    grid = t[0] + np.arange(n) / fps
    if len(t) == n and np.all(np.abs(t - grid) <= REGULAR_TOLERANCE_S):
        return values
    return np.stack([np.interp(grid, t, values[:, j]) for j in range(values.shape[1])], axis=1)


def _feature(values: np.ndarray, names: list[str] | None) -> dict:
    dtype = "bool" if values.dtype == np.bool_ else "int64" if values.dtype.kind in "iu" else "float32"
    return {"dtype": dtype, "shape": [values.shape[1] if values.ndim == 2 else 1], "names": names}


def _stats(columns: Mapping[str, np.ndarray], rows: slice = slice(None)) -> dict[str, dict[str, list]]:
    """LeRobot's statistics of every feature over ``rows``, per dimension (a scalar feature gives lists of
    one value): min and max in the feature's dtype, the rest as float64; all features in one pass."""
    parts = {key: values[rows].reshape(len(values[rows]), -1) for key, values in columns.items()}
    numbers = np.concatenate([x.astype(np.float64) for x in parts.values()], axis=1)
    summary = {
        "mean": numbers.mean(axis=0),
        "std": numbers.std(axis=0),
        **dict(zip(QUANTILES, np.quantile(numbers, list(QUANTILES.values()), axis=0))),
    }
    stats, at = {}, 0
    for key, x in parts.items():
        width, at = slice(at, at + x.shape[1]), at + x.shape[1]
        stats[key] = {"min": x.min(axis=0).tolist(), "max": x.max(axis=0).tolist()}
        stats[key].update({name: summary[name][width].tolist() for name in ("mean", "std")}, count=[len(x)])
        stats[key].update({q: summary[q][width].tolist() for q in QUANTILES})
    return stats


def _arrow_column(values: np.ndarray, dtype: str) -> pa.Array:
    flat = pa.array(values.reshape(-1).astype(np.float32) if dtype == "float32" else values.reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1]) if values.ndim == 2 else flat


def _hf_feature(feature: dict) -> dict:
    """The Hugging Face ``datasets`` feature ``lerobot`` derives from a LeRobot feature."""
    value = {"dtype": feature["dtype"], "_type": "Value"}
    return value if feature["shape"] == [1] else {"feature": value, "length": feature["shape"][0], "_type": "List"}


def _write_parquet(path: Path, table: pa.Table) -> None:
    atomic_write(path, lambda file: pq.write_table(table, file, compression="snappy"))


def write_dataset(root: Path, frames: Frames, robot_type: str | None) -> dict:
    """Write the LeRobot dataset ``root`` (replaced if it exists); returns its ``meta/info.json``."""
    root = Path(root)
    if root.exists():
        shutil.rmtree(root)
    n_frames, n_episodes = int(frames.lengths.sum()), len(frames.lengths)
    starts = np.concatenate([[0], np.cumsum(frames.lengths)])
    task_names = list(dict.fromkeys(frames.tasks))
    task_of = np.array([task_names.index(t) for t in frames.tasks], dtype=np.int64)
    columns = {
        **frames.columns,
        "timestamp": (np.concatenate([np.arange(n) for n in frames.lengths]) / frames.fps).astype(np.float32),
        "frame_index": np.concatenate([np.arange(n) for n in frames.lengths]).astype(np.int64),
        "episode_index": np.repeat(np.arange(n_episodes), frames.lengths).astype(np.int64),
        "index": np.arange(n_frames, dtype=np.int64),
        "task_index": np.repeat(task_of, frames.lengths),
    }
    features = {key: _feature(v, frames.names.get(key)) for key, v in columns.items()}
    schema_metadata = {
        "huggingface": json.dumps({"info": {"features": {k: _hf_feature(f) for k, f in features.items()}}})
    }
    table = pa.table({k: _arrow_column(v, features[k]["dtype"]) for k, v in columns.items()})
    table = table.replace_schema_metadata(schema_metadata)

    # data files: whole episodes, a new file once DATA_FILES_SIZE_MB of frames are in one
    bytes_per_frame = table.nbytes / max(n_frames, 1)
    file_of = np.floor(starts[:-1] * bytes_per_frame / (DATA_FILES_SIZE_MB * 1024**2)).astype(np.int64)
    for number in np.unique(file_of):
        episodes = np.flatnonzero(file_of == number)
        first, last = starts[episodes[0]], starts[episodes[-1] + 1]
        location = {"chunk_index": int(number) // CHUNKS_SIZE, "file_index": int(number) % CHUNKS_SIZE}
        _write_parquet(root / DATA_PATH.format(**location), table.slice(first, last - first))

    rows = []
    for e in range(n_episodes):
        part = slice(starts[e], starts[e + 1])
        row = {
            "episode_index": e,
            "tasks": [frames.tasks[e]],
            "length": int(frames.lengths[e]),
            "data/chunk_index": int(file_of[e]) // CHUNKS_SIZE,
            "data/file_index": int(file_of[e]) % CHUNKS_SIZE,
            "dataset_from_index": int(starts[e]),
            "dataset_to_index": int(starts[e + 1]),
        }
        for key, stats in _stats(columns, part).items():
            row.update({f"stats/{key}/{stat}": v for stat, v in stats.items()})
        rows.append({**row, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
    _write_parquet(root / EPISODES_PATH.format(chunk_index=0, file_index=0), pa.Table.from_pylist(rows))

    buffer = io.BytesIO()
    pd.DataFrame({"task_index": np.arange(len(task_names))}, index=task_names).to_parquet(buffer)
    atomic_write(root / "meta" / "tasks.parquet", lambda file: file.write(buffer.getvalue()))
    _write_json(root / "meta" / "stats.json", _stats(columns))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": n_episodes,
        "total_frames": n_frames,
        "total_tasks": len(task_names),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_MB,
        "fps": frames.fps,
        "splits": {"train": f"0:{n_episodes}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": features,
    }
    _write_json(root / "meta" / "info.json", info)
    return info


def _write_json(path: Path, data: Mapping) -> None:
    text = json.dumps(data, indent=4, ensure_ascii=False).encode()
    atomic_write(path, lambda file: file.write(text))


def _episode_order(episode_index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row order grouping the episodes by source index (stable inside each), the source indices and
    each episode's number of rows."""
    order = np.argsort(episode_index, kind="stable")
    ids, lengths = np.unique(episode_index, return_counts=True)
    return order, ids, lengths


def _matrix(table: pa.Table, column: str) -> np.ndarray:
    """A list column of equal-length lists as an (N, k) array."""
    lists = table[column].combine_chunks()
    flat = lists.flatten().to_numpy(zero_copy_only=False)
    return flat.reshape(len(lists), -1) if len(lists) else flat.reshape(0, 1)


def _bounds(lengths: np.ndarray) -> list[tuple[int, int]]:
    starts = np.concatenate([[0], np.cumsum(lengths)])
    return list(zip(starts[:-1].tolist(), starts[1:].tolist()))


def steps_frames(run_dir: Path) -> Frames:
    """The ``steps`` dataset of a training run folder (``steps.parquet`` + ``meta/info.json``)."""
    path = Path(run_dir) / "steps.parquet"
    steps = read_table(path)
    if len(steps) == 0:
        raise InputError(f"{path}: no decisions to export")
    order, _, lengths = _episode_order(steps["episode_index"].to_numpy())
    steps = steps.take(order)
    state = _matrix(steps, "observation.state").astype(np.float32)
    names = read_meta(run_dir).get("feature_names") or None
    t = steps["timestamp"].to_numpy().astype(np.float64)
    gaps = np.concatenate([np.diff(t[a:b]) for a, b in _bounds(lengths)])
    gaps = gaps[gaps > 0]
    return Frames(
        columns={
            "observation.state": state,
            "observation.waypoint_time": t.astype(np.float32),
            "action": steps["action"].to_numpy().astype(np.int64),
            "next.reward": steps["next.reward"].to_numpy().astype(np.float32),
            "next.done": steps["next.done"].to_numpy(zero_copy_only=False).astype(bool),
        },
        names={"observation.state": names if names is not None and len(names) == state.shape[1] else None},
        lengths=lengths,
        tasks=[STEPS_TASK] * len(lengths),
        fps=max(1, int(round(1.0 / float(np.median(gaps))))) if len(gaps) else 1,
    )


STEPS_TASK = "carry the payload within the strut shear limit (training)"
TICK_CHANNELS = {  # LeRobot feature: (ticks.parquet column, dimension names; None: the arm's joints)
    "observation.state": ("q", None),
    "observation.velocity": ("qd", None),
    "observation.acceleration": ("qdd", None),
    "observation.force": ("force", ["F_x", "F_y", "F_z"]),
    "observation.torque": ("torque", ["T_x", "T_y", "T_z"]),
    "observation.force_measured": ("force_measured", ["F_x", "F_y", "F_z"]),
    "observation.torque_measured": ("torque_measured", ["T_x", "T_y", "T_z"]),
    "observation.accel": ("accel", ["A_x", "A_y", "A_z"]),
}


def has_ticks(run_dir: Path) -> bool:
    try:
        dataset_folder(run_dir)
    except InputError:
        return False
    return True


def ticks_frames(run_dir: Path) -> tuple[Frames, str]:
    """The ``ticks`` dataset of a simulate or eval output (or a run folder's ``eval/``), and its robot."""
    folder = dataset_folder(run_dir)
    verify_executed(folder)
    robot = recipe_robot(folder)
    joints = load_plant(robot).joint_names
    ticks = read_table(folder / "ticks.parquet")
    if len(ticks) == 0:
        raise InputError(f"{folder / 'ticks.parquet'}: no ticks to export")
    episodes = read_table(folder / "episodes.parquet", columns=["episode_index", "method"]).to_pydict()
    methods = dict(zip(episodes["episode_index"], episodes["method"]))
    order, ids, lengths = _episode_order(ticks["episode_index"].to_numpy())
    ticks = ticks.take(order)
    t = ticks["timestamp"].to_numpy()
    steps = np.diff(t)
    fps = int(round(1.0 / float(np.median(steps[steps > 0]))))
    channels = [_matrix(ticks, column) for column, _ in TICK_CHANNELS.values()]
    raw = np.concatenate(channels, axis=1)
    pieces = [resample(t[a:b], raw[a:b], fps) for a, b in _bounds(lengths)]
    values = np.concatenate(pieces).astype(np.float32)
    widths = np.cumsum([0] + [c.shape[1] for c in channels])
    columns = {key: values[:, widths[i] : widths[i + 1]] for i, key in enumerate(TICK_CHANNELS)}
    names = {key: dims or list(joints) for key, (_, dims) in TICK_CHANNELS.items()}
    tasks = [str(methods.get(int(i), "unknown")) for i in ids]
    return Frames(columns, names, np.array([len(p) for p in pieces]), tasks, fps), robot


def export_lerobot(run_dir: Path, out: Path) -> dict[str, dict]:
    """Write ``out/steps`` (a training run's decisions) and ``out/ticks`` (the executed ticks of a
    simulate/eval output, or of a run folder's ``eval/``), whichever ``run_dir`` holds; returns each
    dataset's ``info.json``."""
    run_dir, out = Path(run_dir), Path(out)
    has_steps = (run_dir / "steps.parquet").is_file()
    if not has_steps and not has_ticks(run_dir):
        raise InputError(f"{run_dir}: neither steps.parquet (train) nor episodes + ticks here or in eval/ (eval)")
    written = {}
    if has_steps:
        verify_manifest(run_dir, ("steps.parquet", META_FILE.as_posix()), remedy="re-run evoplan train")
        written["steps"] = write_dataset(out / "steps", steps_frames(run_dir), recipe_robot(run_dir))
    if has_ticks(run_dir):
        frames, robot = ticks_frames(run_dir)
        written["ticks"] = write_dataset(out / "ticks", frames, robot)
    return written
