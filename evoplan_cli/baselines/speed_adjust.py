"""`speed-adjust`: the manual adjustment of today's factories (paper Fig. 9), automated.

One uniform acceleration override c for the whole motion (MoveIt's ``acceleration_scaling``), found
by bisection so that the peak shear force, measured through the same executor as every other method,
stays under the violation limit. ``worst-case`` tunes c once for the heaviest payload and uses it for
every object, as a technician who cannot weigh each box would.
"""

from __future__ import annotations

from dataclasses import dataclass

from evoplan_cli.plant import Payload
from evoplan_cli.simulation.executor import ExecutionSettings, FixedTiming, execute
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.parameterize import Trajectory
from evoplan_cli.timing.transfer import Transfer

MIN_OVERRIDE = 0.01


@dataclass(frozen=True)
class SpeedAdjustment:
    override: float  # acceleration scaling in (0, 1]
    trajectory: Trajectory
    peak_shear_n: float
    feasible: bool  # False when even MIN_OVERRIDE keeps the force above the limit


def speed_adjust(
    transfer: Transfer, plant: StrutPlant, payload: Payload, settings: ExecutionSettings, iterations: int = 14
) -> SpeedAdjustment:
    """The largest override (to 2^-iterations) whose executed peak |F_x|, |F_y| is <= settings.violation_n."""

    def timed(c: float) -> tuple[Trajectory, float]:
        trajectory = transfer.scaled(c)
        episode = execute(FixedTiming(trajectory), plant, payload, transfer.q_start, settings)
        return trajectory, float(episode.peak_shear.max())

    best = timed(1.0)
    if best[1] <= settings.violation_n:
        return SpeedAdjustment(1.0, best[0], best[1], True)
    low, high = MIN_OVERRIDE, 1.0
    best = timed(low)
    if best[1] > settings.violation_n:
        return SpeedAdjustment(low, best[0], best[1], False)
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        candidate = timed(mid)
        if candidate[1] <= settings.violation_n:
            low, best = mid, candidate
        else:
            high = mid
    return SpeedAdjustment(low, best[0], best[1], True)
