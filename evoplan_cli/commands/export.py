"""`evoplan export`: the executed trajectories of a simulate or eval output for ROS / MoveIt replay
(YAML/JSON JointTrajectory messages, or a ROS 2 bag)."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.commands.preflight import check_output_folder
from evoplan_cli.export.ros import export_ros
from evoplan_cli.export.rosbag import export_rosbag


def default_out(run_dir: Path, fmt: str) -> Path:
    """``RUN_DIR/export-<format>``."""
    return Path(run_dir) / f"export-{fmt}"


def run(
    run_dir: Path, fmt: str, encoding: str, rate_hz: float, out: Path | None, storage: str = "mcap"
) -> tuple[dict, str]:
    folder = Path(out) if out is not None else default_out(run_dir, fmt)
    check_output_folder(folder)
    if fmt == "rosbag2":
        bag = export_rosbag(run_dir, folder, storage, rate_hz)
        files = sorted(str(f) for f in bag.iterdir())
        return {"out": str(bag), "files": files}, f"wrote a ROS 2 bag ({storage}) to {bag}"
    files = export_ros(run_dir, folder, encoding, rate_hz)
    return {
        "out": str(folder),
        "files": [str(f) for f in files],
    }, f"wrote {len(files)} JointTrajectory messages to {folder}"
