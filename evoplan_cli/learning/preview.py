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
from evoplan_cli.timing.retime import Retimer, batched_profiles

G = float(np.linalg.norm(GRAVITY))  # m/s^2
MAX_CACHED_PLANS = 1024  # per transfer: (waypoint, path velocity) pairs whose preview is kept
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
        self._plans: dict[tuple[int, float], np.ndarray] = {}  # (k, sdot) -> the preview without the load
        self._viability: dict[tuple[int, float], np.ndarray] = {}  # (k, sdot) -> :meth:`viability`

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """(5 x actions,) the preview at waypoint k with path velocity ``sdot`` (rad/s), the shears in newtons
        for the load of the measured force at rest ``rest_force`` (3,) N."""
        n = len(self.scales)
        plan = self._plans.get((k, sdot))
        if plan is None:
            plan = self._keep(k, sdot, plans([(self, k, sdot)])[0])
        load_kg = float(np.linalg.norm(rest_force)) / G
        shear_now, shear_after = load_kg * plan[:n], load_kg * plan[n : 2 * n]
        excess = np.maximum(0.0, np.concatenate([shear_now, shear_after]) - self.limit_n)
        return np.concatenate([shear_now, shear_after, plan[2 * n :], excess])

    def _keep(self, k: int, sdot: float, plan: np.ndarray) -> np.ndarray:
        if len(self._plans) < MAX_CACHED_PLANS:
            self._plans[(k, sdot)] = plan
        return plan

    def _plan(self, k: int, now: np.ndarray, after: np.ndarray | None) -> np.ndarray:
        """(3 x actions,) the payload-independent part at waypoint k from the re-timed profiles of segment k
        under each action ``now`` (actions, n+1) and of segment k+1 after each of them ``after`` (actions^2,
        n'+1; None at the last segment): segment k's peak shear per kg under each action, the least of
        segment k+1's after it, and the time cost."""
        retimer, n = self.retimer, len(self.scales)
        least_after = self._peaks(k + 1, after).reshape(n, n).min(axis=1) if after is not None else np.zeros(n)
        start, stop = retimer.grid.knot_index[k], retimer.grid.knot_index[k + 1]
        sdot_grid = np.sqrt(np.maximum(now, 0.0))
        interval_time = 2.0 * np.diff(retimer.grid.s[start : stop + 1]) / (sdot_grid[:, :-1] + sdot_grid[:, 1:])
        duration = np.cumsum(interval_time, axis=1)[:, -1]
        cost = (duration - self.planned_segment_times[k]) / self.planned_time
        return np.concatenate([self._peaks(k, now), least_after, cost])

    def viability(self, k: int, sdot: float) -> np.ndarray:
        """(actions,) the worst peak shear per kg (N/kg) over the rest of the path if segment k runs under each
        action from path velocity ``sdot`` (rad/s) and every later segment under the strongest action (the
        smallest scale): what the viability shield (:mod:`~evoplan_cli.learning.shield`) checks."""
        worst = self._viability.get((k, sdot))
        if worst is not None:
            return worst
        retimer, scales = self.retimer, np.array(self.scales)
        x = np.full(len(scales), float(sdot) ** 2)
        worst = np.zeros(len(scales))
        for j in range(k, retimer.n_segments):
            profiles = retimer.profiles(j, x, scales if j == k else np.full(len(scales), scales.min()))
            worst = np.maximum(worst, self._peaks(j, profiles))
            x = np.maximum(profiles[:, -1], 0.0)
        if len(self._viability) < MAX_CACHED_PLANS:
            self._viability[(k, sdot)] = worst
        return worst

    def _peaks(self, k: int, x_grid: np.ndarray) -> np.ndarray:
        """(m,) peak shear per kg of m profiles (m, n+1) of segment k, as ``ShearConstraint.segment_peak``."""
        start, stop = self.retimer.grid.knot_index[k], self.retimer.grid.knot_index[k + 1]
        u_grid = np.diff(x_grid, axis=1) / (2.0 * self.retimer.grid.delta[start:stop])
        return self.shear.interval_peaks(int(start), x_grid, u_grid).max(axis=1)

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k at ``scale`` (what the executor will run)."""
        return self.retimer.segment(k, sdot, scale).sdot_end


def plans(requests: list[tuple[PlanPreview, int, float]]) -> list[np.ndarray]:
    """The payload-independent plans of several (preview, waypoint k, path velocity sdot) at once: every
    action's segment k and every pair's segment k+1 re-timed in two batched passes
    (:func:`~evoplan_cli.timing.retime.batched_profiles`, exactly as ``Retimer.segment`` one by one)."""
    now = batched_profiles(
        [(p.retimer, k, np.full(len(p.scales), float(sdot) ** 2), np.array(p.scales)) for p, k, sdot in requests]
    )
    going_on = [i for i, (p, k, _) in enumerate(requests) if k + 1 < p.retimer.n_segments]
    after_requests = []
    for i in going_on:
        preview, k, _ = requests[i]
        n = len(preview.scales)
        sdot_end = np.sqrt(np.maximum(now[i][:, -1], 0.0))
        after_requests.append((preview.retimer, k + 1, np.repeat(sdot_end, n) ** 2, np.tile(preview.scales, n)))
    after: list[np.ndarray | None] = [None] * len(requests)
    for i, profile in zip(going_on, batched_profiles(after_requests)):
        after[i] = profile
    return [preview._plan(k, now[i], after[i]) for i, (preview, k, _) in enumerate(requests)]


def prefetch(requests: list[tuple[PlanPreview, int, float]]) -> None:
    """Plan the uncached of these (preview, waypoint k, path velocity sdot) together (:func:`plans`), so that
    each preview's :meth:`~PlanPreview.features` there finds its plan: what lock-step environments call
    before they observe."""
    missing = {(id(p), k, sdot): (p, k, sdot) for p, k, sdot in requests if (k, sdot) not in p._plans}
    for (preview, k, sdot), plan in zip(missing.values(), plans(list(missing.values()))):
        preview._keep(k, sdot, plan)
