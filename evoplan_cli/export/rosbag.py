"""Export executed episodes as a ROS 2 bag (``rosbags``): what ``ros2 bag play`` and Foxglove open.

One bag for a whole dataset folder (``episodes.parquet`` + ``ticks.parquet`` of ``simulate`` or
``eval``), its episodes laid one after the other on the bag's clock with ``EPISODE_GAP_S`` between
them (the first at ``BAG_START_NS``, so the same dataset always gives the same bag). Topics:

- ``/evoplan/joint_trajectory`` (``trajectory_msgs/msg/JointTrajectory``): one per episode, stamped at
  its start, the executed motion decimated to ``rate_hz`` (as the YAML/JSON export);
- ``/joint_states`` (``sensor_msgs/msg/JointState``): every 1 kHz tick, position (rad) and velocity (rad/s);
- ``/evoplan/strut_wrench`` and ``/evoplan/strut_wrench_measured`` (``geometry_msgs/msg/WrenchStamped``):
  the strut's true and measured (F/T sensor) wrench at every tick, N and N·m in the sensor frame
  (``header.frame_id`` is the plant's sensor frame).

Message definitions are those of ROS 2 Humble (``rosbags``' type store); storage ``mcap`` (default,
what Foxglove prefers) or ``sqlite3``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from evoplan_cli.errors import InputError
from evoplan_cli.export.ros import check_rate, joint_trajectory, read_executed

BAG_START_NS = 1_000_000_000_000_000_000  # 2001-09-09: a fixed, plausible wall-clock origin
EPISODE_GAP_S = 1.0
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
TOPICS = {
    "/evoplan/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/evoplan/strut_wrench": "geometry_msgs/msg/WrenchStamped",
    "/evoplan/strut_wrench_measured": "geometry_msgs/msg/WrenchStamped",
}
_TYPES = get_typestore(Stores.ROS2_HUMBLE)
_T = _TYPES.types


def _time(ns: int):
    return _T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _trajectory_message(message: dict, stamp_ns: int, frame: str):
    points = [
        _T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.asarray(p["positions"], float),
            velocities=np.asarray(p["velocities"], float),
            accelerations=np.asarray(p["accelerations"], float),
            effort=np.zeros(0),
            time_from_start=_T["builtin_interfaces/msg/Duration"](**p["time_from_start"]),
        )
        for p in message["points"]
    ]
    header = _T["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame)
    return _T["trajectory_msgs/msg/JointTrajectory"](header=header, joint_names=message["joint_names"], points=points)


def _wrench_message(force: np.ndarray, torque: np.ndarray, stamp_ns: int, frame: str):
    vector = _T["geometry_msgs/msg/Vector3"]
    wrench = _T["geometry_msgs/msg/Wrench"](force=vector(*map(float, force)), torque=vector(*map(float, torque)))
    return _T["geometry_msgs/msg/WrenchStamped"](
        header=_T["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame), wrench=wrench
    )


def export_rosbag(run_dir: Path, out: Path, storage: str = "mcap", rate_hz: float = 100.0) -> Path:
    """Write the bag of the executed episodes of ``run_dir`` into the empty folder ``out``: ``metadata.yaml``
    and ``episodes.mcap`` (or ``episodes.db3``); returns ``out``."""
    if storage not in STORAGES:
        raise InputError(f"--storage: unknown storage '{storage}' ({', '.join(STORAGES)})")
    check_rate(rate_hz)
    data = read_executed(run_dir)
    joints = data.plant.joint_names
    sensor_frame = data.plant.model.frames[data.plant.sensor_frame_id].name
    base_frame = data.plant.model.frames[0].name
    out = Path(out)
    bag = out / "episodes"  # rosbags creates the bag folder and names its storage file after it
    start_ns = BAG_START_NS
    with Writer(bag, version=9, storage_plugin=STORAGES[storage]) as writer:
        topics = {name: writer.add_connection(name, kind, typestore=_TYPES) for name, kind in TOPICS.items()}

        def write(topic: str, stamp_ns: int, message) -> None:
            writer.write(topics[topic], stamp_ns, _TYPES.serialize_cdr(message, TOPICS[topic]))

        for index in data.episodes["episode_index"]:
            ticks = data.episode_ticks(index)
            trajectory = joint_trajectory(joints, ticks, rate_hz)
            write("/evoplan/joint_trajectory", start_ns, _trajectory_message(trajectory, start_ns, base_frame))
            stamps = start_ns + np.round(ticks["timestamp"].to_numpy() * 1e9).astype(np.int64)
            columns = [np.stack(ticks[c].to_numpy()) for c in ("q", "qd", "force", "torque")]
            measured = [np.stack(ticks[c].to_numpy()) for c in ("force_measured", "torque_measured")]
            for i, stamp in enumerate(map(int, stamps)):
                header = _T["std_msgs/msg/Header"](stamp=_time(stamp), frame_id="")
                state = _T["sensor_msgs/msg/JointState"](
                    header=header, name=joints, position=columns[0][i], velocity=columns[1][i], effort=np.zeros(0)
                )
                write("/joint_states", stamp, state)
                write(
                    "/evoplan/strut_wrench", stamp, _wrench_message(columns[2][i], columns[3][i], stamp, sensor_frame)
                )
                write(
                    "/evoplan/strut_wrench_measured",
                    stamp,
                    _wrench_message(measured[0][i], measured[1][i], stamp, sensor_frame),
                )
            start_ns = int(stamps[-1]) + int(EPISODE_GAP_S * 1e9)
    for file in bag.iterdir():  # metadata.yaml names its storage file relative to the bag folder
        file.rename(out / file.name)
    bag.rmdir()
    return out
