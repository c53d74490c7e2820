"""The plan preview (``train.plan_preview``): what the planner knows about the next segments.

The paper's 24 features are sensor readings: they show what the payload felt, not what the next
segment will demand (a corner, a reversal, the braking before it). The controller, however, is about
to send that segment, so it can look at it. At waypoint k, from the current path velocity sdot_k,
the preview re-times (with the same windowed retimer as the executor) segment k under every action
and, after each, segment k+1 at the largest reduction (how much braking the choice at k forces on
the next segment). Three blocks of one value per action (:data:`PREVIEW_NAMES`):

- the peak shear of segment k, max(|F_x|, |F_y|) (:class:`~evoplan_cli.learning.transfers.PathShear`,
  per kg of payload) times the load the F/T sensor read at rest before the motion, |F_rest| / g:
  the shear force the plan predicts, N;
- the same for segment k+1 at the largest reduction after it (zero at the last segment), N;
- the time the action costs, (tau_k - tau_k^original) / T_original: segment k's duration against
  the original timing's, as a fraction of the original transfer time (what ``time_reward:
  per_waypoint`` charges).

The policy still has to learn how far to trust the predictions (a centre-of-mass offset, sensor
noise) and what comes after. The preview uses the plant's kinematics, the transfer and the first
sensor reading, never the true payload.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.learning.transfers import ACTION_SCALES, PathShear
from evoplan_cli.plant import GRAVITY, Plant
from evoplan_cli.timing.retime import Retimer

PREVIEW_SCALES = tuple(float(c) for c in ACTION_SCALES)  # every action
G = float(np.linalg.norm(GRAVITY))  # m/s^2
PREVIEW_NAMES: tuple[str, ...] = (
    *(f"plan_shear_at_{round(100 * c)}_n" for c in PREVIEW_SCALES),
    *(f"plan_shear_next_after_{round(100 * c)}_n" for c in PREVIEW_SCALES),
    *(f"plan_time_cost_at_{round(100 * c)}" for c in PREVIEW_SCALES),
)  # fmt: skip
PREVIEW_BLOCKS = 3  # blocks of one value per action: shear now, shear of the next segment, time cost


class PlanPreview:
    """The preview of one transfer (its retimer), stepped along with the execution; the state (k,
    sdot) is passed in, so one instance serves any number of episodes."""

    def __init__(self, kinematics: Plant, retimer: Retimer) -> None:
        self.retimer = retimer
        self.shear = PathShear(kinematics, retimer)
        self.slowest = float(ACTION_SCALES[-1])
        original = retimer.original
        knot_times = original.t_grid[original.knot_index]
        self.planned_segment_times, self.planned_time = np.diff(knot_times), float(knot_times[-1])

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """(18,) the preview at waypoint k with path velocity ``sdot`` (rad/s), the shears in newtons
        for the load of the measured force at rest ``rest_force`` (3,) N."""
        now = [self.retimer.segment(k, sdot, c) for c in PREVIEW_SCALES]
        if k + 1 < self.retimer.n_segments:
            after = [self.shear.segment_peak(self.retimer.segment(k + 1, s.sdot_end, self.slowest)) for s in now]
        else:
            after = [0.0] * len(now)
        load_kg = float(np.linalg.norm(rest_force)) / G
        cost = [(s.duration - self.planned_segment_times[k]) / self.planned_time for s in now]
        return np.concatenate([load_kg * np.array([self.shear.segment_peak(s) for s in now]), load_kg * np.array(after), cost])

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k at ``scale`` (what the executor will run)."""
        return self.retimer.segment(k, sdot, scale).sdot_end
