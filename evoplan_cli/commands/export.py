"""`evoplan export`: the executed trajectories of a simulate or eval output for ROS / MoveIt replay
(YAML/JSON JointTrajectory messages, or a ROS 2 bag), or a run's steps and ticks as LeRobot datasets."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.commands.preflight import claim_output
from evoplan_cli.data import publish
from evoplan_cli.errors import InputError
from evoplan_cli.export.lerobot import export_lerobot
from evoplan_cli.export.ros import export_ros
from evoplan_cli.export.rosbag import export_rosbag


def default_out(run_dir: Path, fmt: str) -> Path:
    """``RUN_DIR/export-<format>``."""
    return Path(run_dir) / f"export-{fmt}"


def run(
    run_dir: Path, fmt: str, encoding: str, rate_hz: float, out: Path | None, storage: str = "mcap"
) -> tuple[dict, str]:
    folder = Path(out) if out is not None else default_out(run_dir, fmt)
    if Path(folder).resolve() in (Path(run_dir).resolve(), (Path(run_dir) / "eval").resolve()):
        raise InputError(f"--out: {folder}: is the folder being exported; give another")
    with claim_output(folder), publish(folder) as staging:
        if fmt == "lerobot":
            infos = export_lerobot(run_dir, staging)
            parts = [
                f"{name} ({info['total_episodes']} episodes, {info['total_frames']} frames at {info['fps']} fps)"
                for name, info in infos.items()
            ]
            payload = {"out": str(folder), "datasets": {name: str(folder / name) for name in infos}}
            return payload, f"wrote LeRobot v3.0 datasets {', '.join(parts)} to {folder}"
        if fmt == "rosbag2":
            export_rosbag(run_dir, staging, storage, rate_hz)
            files = sorted(folder / f.name for f in staging.iterdir())
            return {"out": str(folder), "files": [str(f) for f in files]}, f"wrote a ROS 2 bag ({storage}) to {folder}"
        files = [folder / f.relative_to(staging) for f in export_ros(run_dir, staging, encoding, rate_hz)]
    return {
        "out": str(folder),
        "files": [str(f) for f in files],
    }, f"wrote {len(files)} JointTrajectory messages to {folder}"
