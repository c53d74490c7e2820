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
    """The largest override c whose executed peak |F_x|, |F_y| is <= settings.violation_n, to the
    resolution of ``iterations`` bisection steps on [MIN_OVERRIDE, 1], i.e. (1 - MIN_OVERRIDE) 2^-iterations.

    The bracket [low, high] (low safe, high not) shrinks by probing a pair of overrides ``resolution`` apart
    around the secant estimate of where the peak crosses the limit: near the crossing the peak is close
    to linear in c, so the pair usually closes the bracket at once (about 6 executions instead of 16); a
    step that does not halve the bracket is followed by a bisection step, so the search never takes more
    than about twice bisection's executions.
    """
    limit = settings.violation_n
    resolution = (1.0 - MIN_OVERRIDE) / 2**iterations

    def timed(c: float) -> tuple[Trajectory, float]:
        trajectory = transfer.scaled(c)
        episode = execute(FixedTiming(trajectory), plant, payload, transfer.q_start, settings)
        return trajectory, float(episode.peak_shear.max())

    best = timed(1.0)
    if best[1] <= limit:
        return SpeedAdjustment(1.0, best[0], best[1], True)
    low, high, peak_high = MIN_OVERRIDE, 1.0, best[1]
    best = timed(low)
    if best[1] > limit:
        return SpeedAdjustment(low, best[0], best[1], False)
    peak_low, secant = best[1], True
    while high - low > resolution:
        width = high - low
        if secant:  # the chord's crossing of the limit, probed resolution/2 either side, inside the bracket
            crossing = low + (limit - peak_low) / (peak_high - peak_low) * width
            inside = (
                min(max(crossing + d * resolution, low + resolution / 4), high - resolution / 4) for d in (-0.5, 0.5)
            )
            probes = sorted(set(inside))
        else:
            probes = [0.5 * (low + high)]
        for c in probes:
            if not low < c < high:
                continue
            candidate = timed(c)
            if candidate[1] <= limit:
                low, peak_low, best = c, candidate[1], candidate
            else:
                high, peak_high = c, candidate[1]
        secant = high - low <= 0.5 * width
    return SpeedAdjustment(low, best[0], best[1], True)
