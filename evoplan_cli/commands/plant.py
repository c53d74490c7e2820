"""`evoplan plant info` and `evoplan plant wrench`: inspect a robot plant."""

from __future__ import annotations

from evoplan_cli.errors import InputError
from evoplan_cli.plant.checks import check_wrench_state
from evoplan_cli.plant.info import plant_info, plant_info_text, wrench_report, wrench_text
from evoplan_cli.plant.model import load_plant


def info(robot: str) -> tuple[dict, str]:
    """Joints, limits, frames, payload and reach of ``robot``."""
    report = plant_info(robot)
    return report, plant_info_text(report)


def _joint_values(name: str, values: list[float] | None, n: int) -> list[float]:
    if values is None:
        return [0.0] * n
    if len(values) != n:
        raise InputError(f"--{name}: expected {n} values, got {len(values)}")
    return values


def wrench(
    robot: str, mass: float, com: list[float], q: list[float], v: list[float] | None, a: list[float] | None
) -> tuple[dict, str]:
    """Strut wrench, sensor features and joint torques of ``robot`` carrying ``mass`` at one joint state."""
    plant = load_plant(robot)
    q, v, a = _joint_values("q", q, plant.nq), _joint_values("v", v, plant.nq), _joint_values("a", a, plant.nq)
    if len(com) != 3:
        raise InputError(f"--com: expected 3 values, got {len(com)}")
    check_wrench_state(plant, mass, com, q, v, a)
    report = wrench_report(plant, mass, com, q, v, a)
    return report, wrench_text(report)
