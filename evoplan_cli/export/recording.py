"""A Rerun recording (``.rrd``, rerun-sdk 0.46) of one executed episode: what ``evoplan view`` writes.

Entities, all on the timeline ``episode`` (s from the motion start, one row per 1 kHz tick unless said):

- ``arm/...``: the arm from its URDF with its meshes (``rerun.urdf.UrdfTree``, ``package://`` resolved
  against the plant's package folders), static; ``arm/joint_transforms/<joint>``: each moving joint's
  transform at every tick (frames named after the URDF links, the root link's frame is the world);
- ``payload_pose``: the sensor frame in the world (Pinocchio forward kinematics of the executed q) as
  the transform world -> ``payload``; ``payload/strut``, ``payload/object``: the strut and the object
  as cylinders along +z of the sensor frame (recipe payload definition), static in that frame;
- ``cell/<box>``: floor, pallet, conveyor and (when the episode had one) the obstacle, world frame, static;
- ``force/F_x``, ``force/F_y``: the physical strut shear force (N, sensor frame) at every tick;
  ``force/limit/violation_pos|neg``, ``force/limit/drop_pos|neg``: the ±violation (15 N) and ±drop
  (25 N) lines, two samples each (first and last tick);
- ``action/scale``, ``action/label``: the acceleration scale chosen at each waypoint (learned methods;
  one row per decision, at the tick nearest the waypoint on the executed path);
- ``events/drop``: one text row at the drop, and the object's centre there (``events/drop_point``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import rerun as rr
import rerun.urdf as rru

from evoplan_cli.plant import Plant
from evoplan_cli.recipe import Box

TIMELINE = "episode"
APPLICATION_ID = "evoplan"
PAYLOAD_FRAME = "payload"


@dataclass(frozen=True)
class EpisodeView:
    """One executed episode: its ticks (t in s, q in rad, the physical strut force in N, sensor frame)
    and what is marked on them."""

    label: str
    t: np.ndarray  # (N,)
    q: np.ndarray  # (N, nq)
    force: np.ndarray  # (N, 3)
    scales: np.ndarray  # (K,) acceleration scale chosen at waypoints 0..K-1 (empty: a fixed timing)
    labels: Sequence[str]  # (K,) the chosen actions' labels
    waypoints: np.ndarray | None  # (K + 1, nq) the path's waypoints, None when unknown
    dropped: bool


@contextmanager
def _ros_package_path(folders: Sequence[str]) -> Iterator[None]:
    """``ROS_PACKAGE_PATH`` set to ``folders`` while Rerun's URDF loader resolves ``package://`` URIs."""
    before = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(folders)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("ROS_PACKAGE_PATH")
        else:
            os.environ["ROS_PACKAGE_PATH"] = before


def waypoint_ticks(q: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """For each waypoint, the tick whose q is nearest to it, searching forward from the previous one
    (the executed path passes through the waypoints in order)."""
    ticks, start = [], 0
    for w in waypoints:
        start += int(np.argmin(np.linalg.norm(q[start:] - w, axis=1)))
        ticks.append(start)
    return np.array(ticks)


def sensor_poses(plant: Plant, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World position (m), rotation matrix and quaternion (x, y, z, w) of the sensor frame at each q."""
    data = plant.model.createData()
    translations, rotations, quaternions = np.empty((len(q), 3)), np.empty((len(q), 3, 3)), np.empty((len(q), 4))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(plant.model, data, qi)
        pose = data.oMf[plant.sensor_frame_id]
        translations[i], rotations[i] = pose.translation, pose.rotation
        quaternions[i] = pin.Quaternion(pose.rotation).coeffs()
    return translations, rotations, quaternions


def write_recording(
    out: Path,
    plant: Plant,
    boxes: Mapping[str, Box],
    episode: EpisodeView,
    violation_n: float,
    drop_n: float,
) -> Path:
    """Write the recording of ``episode`` to ``out`` (an ``.rrd`` file, replaced atomically)."""
    out = Path(out)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=episode.label)
    temporary = out.with_name(f".{out.name}.partial")
    out.parent.mkdir(parents=True, exist_ok=True)
    rec.save(temporary)
    with _ros_package_path(plant.config.package_dirs()):  # the meshes are read while logging
        tree = rru.UrdfTree.from_file_path(plant.config.urdf_path(), entity_path_prefix="arm")
        tree.log_to_recording(rec)
    world = tree.root_link().name
    times = rr.TimeColumn(TIMELINE, duration=episode.t)

    joints = {j.name: j for j in tree.joints()}
    for i, name in enumerate(plant.joint_names):
        columns = joints[name].compute_transform_columns(episode.q[:, i], clamp=False)
        rec.send_columns(f"arm/joint_transforms/{name}", indexes=[times], columns=columns)

    translations, rotations, quaternions = sensor_poses(plant, episode.q)
    n = len(episode.t)
    pose = rr.Transform3D.columns(
        translation=translations, quaternion=quaternions, parent_frame=[world] * n, child_frame=[PAYLOAD_FRAME] * n
    )
    rec.send_columns("payload_pose", indexes=[times], columns=pose)
    payload = plant.payload_config
    parts = {
        "strut": (payload.strut.length_m, 0.5 * payload.strut.diameter_m, 0.5 * payload.strut.length_m, [150] * 3),
        "object": (payload.object.height_m, 0.5 * payload.object.diameter_m, payload.object_centre_m, [230, 140, 40]),
    }
    for name, (length, radius, centre, colour) in parts.items():
        rec.log(
            f"payload/{name}",
            rr.Cylinders3D(lengths=[length], radii=[radius], centers=[[0.0, 0.0, centre]], colors=[colour]),
            rr.CoordinateFrame(PAYLOAD_FRAME),
            static=True,
        )
    for name, box in boxes.items():
        half = 0.5 * np.asarray(box.size_m)
        rec.log(
            f"cell/{name}",
            rr.Boxes3D(centers=[box.center_m], half_sizes=[half]),
            rr.CoordinateFrame(world),
            static=True,
        )

    for axis, column in (("F_x", 0), ("F_y", 1)):
        rec.send_columns(f"force/{axis}", indexes=[times], columns=rr.Scalars.columns(scalars=episode.force[:, column]))
    ends = rr.TimeColumn(TIMELINE, duration=episode.t[[0, -1]])
    for name, value in (("violation", violation_n), ("drop", drop_n)):
        for sign, suffix in ((1.0, "pos"), (-1.0, "neg")):
            entity = f"force/limit/{name}_{suffix}"
            rec.send_columns(entity, indexes=[ends], columns=rr.Scalars.columns(scalars=[sign * value] * 2))

    if len(episode.scales) and episode.waypoints is not None:
        at = waypoint_ticks(episode.q, episode.waypoints[: len(episode.scales)])
        decided = rr.TimeColumn(TIMELINE, duration=episode.t[at])
        rec.send_columns("action/scale", indexes=[decided], columns=rr.Scalars.columns(scalars=episode.scales))
        rec.send_columns("action/label", indexes=[decided], columns=rr.TextLog.columns(text=list(episode.labels)))
    if episode.dropped:
        rec.set_time(TIMELINE, duration=float(episode.t[-1]))
        rec.log("events/drop", rr.TextLog(f"object dropped at {episode.t[-1]:.3f} s", level="ERROR"))
        point = translations[-1] + rotations[-1] @ np.array([0.0, 0.0, payload.object_centre_m])
        rec.log(
            "events/drop_point", rr.Points3D([point], radii=[0.03], colors=[[220, 30, 30]]), rr.CoordinateFrame(world)
        )
    rec.flush()
    rec.disconnect()
    os.replace(temporary, out)
    return out
