"""The methods that time a transfer, all run through the same executor (DESIGN.md baselines).

- ``original``: the planned time-optimal timing, as is.
- ``speed-adjust``: one acceleration override per known mass, tuned by bisection (paper Fig. 9).
- ``speed-adjust-worst-case``: the override tuned once for the heaviest payload, used for every mass.
- ``oracle``: force-limited time-optimal timing with the true mass and centre of mass (CasADi).
- ``identify-oracle``: mass and centre of mass identified from the F/T reading at rest, then ``oracle``.

The learned policy (``proposed``) is a controller on the windowed retimer and is added by the
learning stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoplan_cli.baselines.identify import identify_payload
from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.baselines.speed_adjust import speed_adjust
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Payload, Plant, mount_motion
from evoplan_cli.simulation.executor import (
    Episode,
    ExecutionSettings,
    FixedTiming,
    TimingSource,
    execute,
    rest_readings,
)
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.parameterize import GRID_PER_SEGMENT, Trajectory, time_parameterize
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.retime import Retimer

BASELINES: tuple[str, ...] = ("original", "speed-adjust", "speed-adjust-worst-case", "oracle", "identify-oracle")


@dataclass(frozen=True)
class Transfer:
    """A geometric path and the joint limits (rad/s, rad/s^2) it is timed under."""

    name: str
    path: JointPath
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    grid_per_segment: int = GRID_PER_SEGMENT
    obstacle_height_m: float = float("nan")

    @property
    def q_start(self) -> np.ndarray:
        return self.path.waypoints[0]

    def original(self) -> Trajectory:
        return time_parameterize(
            self.path, self.velocity_limit, self.acceleration_limit, grid_per_segment=self.grid_per_segment
        )

    def retimer(self) -> Retimer:
        return Retimer(self.path, self.velocity_limit, self.acceleration_limit, grid_per_segment=self.grid_per_segment)


def baseline_timing(
    method: str,
    transfer: Transfer,
    plant: Plant,
    strut_plant: StrutPlant,
    payload: Payload,
    settings: ExecutionSettings,
    worst_case: Payload,
    seed: int = 0,
) -> tuple[TimingSource, dict]:
    """The timing that ``method`` gives ``transfer`` for ``payload``, and what it found (override, estimate)."""
    tr = transfer
    if method == "original":
        return FixedTiming(tr.original()), {}
    if method in ("speed-adjust", "speed-adjust-worst-case"):
        tuned_for = payload if method == "speed-adjust" else worst_case
        found = speed_adjust(
            tr.path, tr.velocity_limit, tr.acceleration_limit, strut_plant, tuned_for, settings, tr.grid_per_segment
        )
        return FixedTiming(found.trajectory), {"override": found.override, "override_feasible": found.feasible}
    if method in ("oracle", "identify-oracle"):
        known = payload
        if method == "identify-oracle":
            rest = rest_readings(strut_plant, payload, tr.q_start, settings, seed)
            zero = np.zeros(plant.nq)
            rotation = np.repeat(mount_motion(plant, tr.q_start, zero, zero).rotation, len(rest.measured_force), axis=0)
            known = identify_payload(plant, rotation, rest.measured_force, rest.measured_torque)
        plant.set_payload(known.mass_kg, known.com_offset_m)
        trajectory, solution = oracle_trajectory(
            plant, tr.path, tr.velocity_limit, tr.acceleration_limit, settings.violation_n, tr.grid_per_segment
        )
        found = {"oracle_solve_time_s": solution.solve_time_s}
        if method == "identify-oracle":
            found |= {"identified_mass_kg": known.mass_kg, "identified_com_offset_m": list(known.com_offset_m)}
        return FixedTiming(trajectory), found
    raise InputError(f"--method: unknown method '{method}' (known: {', '.join(BASELINES)})")


def run_baseline(
    method: str,
    transfer: Transfer,
    plant: Plant,
    strut_plant: StrutPlant,
    payload: Payload,
    settings: ExecutionSettings,
    worst_case: Payload,
    seed: int = 0,
) -> Episode:
    """Time ``transfer`` with ``method`` and execute it; the episode's ``extra`` says what the method found."""
    timing, found = baseline_timing(method, transfer, plant, strut_plant, payload, settings, worst_case, seed)
    episode = execute(timing, strut_plant, payload, transfer.q_start, settings, seed=seed)
    episode.extra.update(found)
    return episode
