"""The plan preview (``train.plan_preview``): what the planner knows about the next segments.

The paper's 24 features are sensor readings: they show what the payload felt, not what the next
segment will demand (a corner, a reversal, the braking before it). The controller, however, is about
to send that segment, so it can look at it. At waypoint k, from the current path velocity sdot_k,
the preview re-times (with the same windowed retimer as the executor) segment k under every action
and, after each, segment k+1 under every action (how much the choice at k commits the next segment:
its least shear, which is not always at the largest reduction, since a gentler deceleration has to
start earlier). Five blocks of one value per action (:data:`PREVIEW_NAMES`):

- the peak shear of segment k, max(|F_x|, |F_y|) (the path's
  :class:`~evoplan_cli.timing.shear.ShearConstraint`, per kg of payload) times the load the F/T sensor read at rest before the motion, |F_rest| / g:
  the shear force the plan predicts, N;
- the least of the same over the actions of segment k+1 after it (zero at the last segment), N:
  above the limit, segment k+1 will violate whatever is chosen there;
- the time the action costs, (tau_k - tau_k^original) / T_original: segment k's duration against
  the original timing's, as a fraction of the original transfer time (what ``time_reward:
  per_waypoint`` charges);
- (two blocks) the excess of the first two over the violation limit, max(0, F - F_limit), N: zero for an action
  the plan expects to be safe, so that "beyond the limit" is an input rather than a threshold the
  network has to find.

The policy still has to learn how far to trust the predictions (a centre-of-mass offset, sensor
noise) and what comes after. The preview uses the plant's kinematics, the transfer and the first
sensor reading, never the true payload. The observation it is appended to is built by
:class:`~evoplan_cli.simulation.observation.ObservationBuilder`.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.learning.transfers import shear_per_kg
from evoplan_cli.plant import FEATURE_NAMES, GRAVITY, Plant
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.retime import Retimer

G = float(np.linalg.norm(GRAVITY))  # m/s^2
PREVIEW_BLOCKS = 5  # blocks of one value per action: shear now, least of the next segment, time cost, both excesses


def preview_names(actions: ActionSpace) -> tuple[str, ...]:
    """Names of the preview's values, block by block, one per action (named by its scale in percent)."""
    percents = [actions.percent(a) for a in range(len(actions))]
    return (
        *(f"plan_shear_at_{c}_n" for c in percents),
        *(f"plan_shear_next_least_after_{c}_n" for c in percents),
        *(f"plan_time_cost_at_{c}" for c in percents),
        *(f"plan_excess_at_{c}_n" for c in percents),
        *(f"plan_excess_next_least_after_{c}_n" for c in percents),
    )


def feature_names(plan_preview: bool, actions: ActionSpace) -> tuple[str, ...]:
    """Names of the observation vector: the paper's 24, then the preview if enabled."""
    return FEATURE_NAMES + (preview_names(actions) if plan_preview else ())


class PlanPreview:
    """The preview of one transfer (its retimer), stepped along with the execution; the state (k,
    sdot) is passed in, so one instance serves any number of episodes."""

    def __init__(self, kinematics: Plant, retimer: Retimer, limit_n: float, actions: ActionSpace) -> None:
        self.retimer, self.limit_n = retimer, limit_n  # limit_n: the violation limit on |F_x|, |F_y|, N
        self.scales = tuple(float(c) for c in actions.scales)  # every action
        self.shear = shear_per_kg(kinematics, retimer.grid)
        original = retimer.original
        knot_times = original.t_grid[original.knot_index]
        self.planned_segment_times, self.planned_time = np.diff(knot_times), float(knot_times[-1])

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """(5 x actions,) the preview at waypoint k with path velocity ``sdot`` (rad/s), the shears in newtons
        for the load of the measured force at rest ``rest_force`` (3,) N."""
        now = [self.retimer.segment(k, sdot, c) for c in self.scales]
        if k + 1 < self.retimer.n_segments:
            after = [
                min(self.shear.segment_peak(self.retimer.segment(k + 1, s.sdot_end, c)) for c in self.scales)
                for s in now
            ]
        else:
            after = [0.0] * len(now)
        load_kg = float(np.linalg.norm(rest_force)) / G
        shear_now = load_kg * np.array([self.shear.segment_peak(s) for s in now])
        shear_after = load_kg * np.array(after)
        cost = [(s.duration - self.planned_segment_times[k]) / self.planned_time for s in now]
        excess = np.maximum(0.0, np.concatenate([shear_now, shear_after]) - self.limit_n)
        return np.concatenate([shear_now, shear_after, cost, excess])

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k at ``scale`` (what the executor will run)."""
        return self.retimer.segment(k, sdot, scale).sdot_end
