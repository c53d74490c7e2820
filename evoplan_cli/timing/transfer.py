"""A transfer: one geometric joint path and the joint limits it is timed under.

Every method times a :class:`Transfer` (the planned "original" timing, the windowed retimer, an
override, the oracle) and the executor runs it. The limits are final: the recipe's
``timing.*_scaling`` are applied where a transfer is built (:mod:`evoplan_cli.cell`), never here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evoplan_cli.timing.parameterize import GRID_PER_SEGMENT, Trajectory, time_parameterize
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.retime import Retimer


@dataclass(frozen=True)
class Transfer:
    """A geometric path and the joint limits (rad/s, rad/s^2) it is timed under; ``jerk_limit`` (rad/s^3,
    every joint) only for the ``jerk-limited`` baseline."""

    name: str
    path: JointPath
    velocity_limit: np.ndarray
    acceleration_limit: np.ndarray
    grid_per_segment: int = GRID_PER_SEGMENT
    obstacle_height_m: float = float("nan")
    jerk_limit: float | None = None

    @property
    def q_start(self) -> np.ndarray:
        return self.path.waypoints[0]

    def original(self) -> Trajectory:
        """The time-optimal timing under the limits, as planned."""
        return time_parameterize(
            self.path, self.velocity_limit, self.acceleration_limit, grid_per_segment=self.grid_per_segment
        )

    def scaled(self, acceleration_scaling: float) -> Trajectory:
        """The time-optimal timing with every acceleration limit scaled by ``acceleration_scaling``."""
        return time_parameterize(
            self.path,
            self.velocity_limit,
            self.acceleration_limit,
            acceleration_scaling=acceleration_scaling,
            grid_per_segment=self.grid_per_segment,
        )

    def retimer(self) -> Retimer:
        """The windowed retimer along the path (per-segment acceleration scales)."""
        return Retimer(self.path, self.velocity_limit, self.acceleration_limit, grid_per_segment=self.grid_per_segment)
