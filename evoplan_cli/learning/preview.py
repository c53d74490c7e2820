"""The plan preview (``train.plan_preview``): what the planner knows about the next segments.

The paper's 24 features are sensor readings: they show what the payload felt, not what the next
segment will demand (a corner, a reversal, the braking before it). The controller, however, is about
to send that segment, so it can look at it. At waypoint k, from the current path velocity sdot_k,
the preview re-times (with the same windowed retimer as the executor) segment k at the scales
:data:`PREVIEW_SCALES` and, after each, segment k+1 at the largest reduction (how much braking the
choice at k forces on the next segment), takes the peak shear per kg of payload, max(|F_x|, |F_y|)/m,
of each (:class:`~evoplan_cli.learning.transfers.PathShear`) and multiplies it by the load the F/T
sensor read at rest before the motion, |F_rest| / g (kg): six predicted shear forces in newtons
(:data:`PREVIEW_NAMES`; the next-segment ones zero at the last segment). The policy still has to
learn how far to trust them (a centre-of-mass offset, sensor noise, the actions between the
previewed scales). The preview uses the plant's kinematics, the transfer and the first sensor
reading, never the true payload.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.learning.transfers import ACTION_SCALES, PathShear
from evoplan_cli.plant import GRAVITY, Plant
from evoplan_cli.timing.retime import Retimer

PREVIEW_SCALES = (1.0, 0.7, 0.5)
G = float(np.linalg.norm(GRAVITY))  # m/s^2
PREVIEW_NAMES: tuple[str, ...] = (
    *(f"plan_shear_at_{round(100 * c)}_n" for c in PREVIEW_SCALES),
    *(f"plan_shear_next_after_{round(100 * c)}_n" for c in PREVIEW_SCALES),
)  # fmt: skip


class PlanPreview:
    """The preview of one transfer (its retimer), stepped along with the execution; the state (k,
    sdot) is passed in, so one instance serves any number of episodes."""

    def __init__(self, kinematics: Plant, retimer: Retimer) -> None:
        self.retimer = retimer
        self.shear = PathShear(kinematics, retimer)
        self.slowest = float(ACTION_SCALES[-1])

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """(6,) the preview at waypoint k with path velocity ``sdot`` (rad/s), in newtons for the load
        of the measured force at rest ``rest_force`` (3,) N."""
        now = [self.retimer.segment(k, sdot, c) for c in PREVIEW_SCALES]
        if k + 1 < self.retimer.n_segments:
            after = [self.shear.segment_peak(self.retimer.segment(k + 1, s.sdot_end, self.slowest)) for s in now]
        else:
            after = [0.0] * len(now)
        load_kg = float(np.linalg.norm(rest_force)) / G
        return load_kg * np.array([self.shear.segment_peak(s) for s in now] + after)

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k at ``scale`` (what the executor will run)."""
        return self.retimer.segment(k, sdot, scale).sdot_end
