"""Episodes and ticks as Parquet tables (DESIGN.md schema), shared by `simulate`, `train` and `eval`.

``episodes.parquet``: one row per executed transfer. ``ticks.parquet``: one row per control tick;
``force``/``torque`` are the physical strut wrench (sensor frame, on the sensor: what the limits are
judged on), ``force_measured``/``torque_measured``/``accel`` what the F/T sensor and accelerometer
report (what a policy observes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from evoplan_cli.data import table_from_columns
from evoplan_cli.plant import Payload
from evoplan_cli.simulation.executor import Episode

_LIST = pa.list_(pa.float64())
EPISODES_SCHEMA = pa.schema(
    [
        ("episode_index", pa.int64()),
        ("robot", pa.string()),
        ("method", pa.string()),
        ("path", pa.string()),
        ("mass_kg", pa.float64()),
        ("com_offset_m", _LIST),
        ("obstacle_height_m", pa.float64()),
        ("seed", pa.int64()),
        ("planned_time_s", pa.float64()),
        ("executed_time_s", pa.float64()),
        ("peak_fx_n", pa.float64()),
        ("peak_fy_n", pa.float64()),
        ("violations", pa.int64()),
        ("dropped", pa.bool_()),
        ("drop_time_s", pa.float64()),
        ("mean_scale", pa.float64()),
    ]
)
TICKS_SCHEMA = pa.schema(
    [
        ("episode_index", pa.int64()),
        ("timestamp", pa.float64()),
        ("q", _LIST),
        ("qd", _LIST),
        ("qdd", _LIST),
        ("force", _LIST),
        ("torque", _LIST),
        ("force_measured", _LIST),
        ("torque_measured", _LIST),
        ("accel", _LIST),
    ]
)


@dataclass(frozen=True)
class EpisodeInfo:
    """What identifies an episode in the dataset besides its ticks."""

    episode_index: int
    robot: str
    method: str
    path: str
    payload: Payload
    obstacle_height_m: float
    seed: int
    planned_time_s: float


def episode_row(info: EpisodeInfo, episode: Episode) -> dict:
    peak = episode.peak_shear
    return {
        "episode_index": info.episode_index,
        "robot": info.robot,
        "method": info.method,
        "path": info.path,
        "mass_kg": info.payload.mass_kg,
        "com_offset_m": list(info.payload.com_offset_m),
        "obstacle_height_m": info.obstacle_height_m,
        "seed": info.seed,
        "planned_time_s": info.planned_time_s,
        "executed_time_s": episode.executed_time_s,
        "peak_fx_n": float(peak[0]),
        "peak_fy_n": float(peak[1]),
        "violations": episode.violations,
        "dropped": episode.dropped,
        "drop_time_s": episode.executed_time_s if episode.dropped else float("nan"),
        "mean_scale": float(np.mean(episode.scales)) if len(episode.scales) else 1.0,
    }


def ticks_table(indexed: list[tuple[int, Episode]]) -> pa.Table:
    """All ticks of the given (episode_index, episode) pairs as one table."""
    if not indexed:
        return TICKS_SCHEMA.empty_table()
    r = [e.readings for _, e in indexed]
    columns = {
        "episode_index": np.concatenate([np.full(len(e.t), i) for i, e in indexed]),
        "timestamp": np.concatenate([e.t for _, e in indexed]),
        "q": np.concatenate([e.q for _, e in indexed]),
        "qd": np.concatenate([e.qd for _, e in indexed]),
        "qdd": np.concatenate([e.qdd for _, e in indexed]),
        "force": np.concatenate([x.force for x in r]),
        "torque": np.concatenate([x.torque for x in r]),
        "force_measured": np.concatenate([x.measured_force for x in r]),
        "torque_measured": np.concatenate([x.measured_torque for x in r]),
        "accel": np.concatenate([x.measured_accel for x in r]),
    }
    return table_from_columns(columns, TICKS_SCHEMA)
