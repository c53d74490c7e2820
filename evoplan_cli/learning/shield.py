"""The viability shield of the evaluation method ``proposed-shielded``: the paper's trained policy, unchanged,
with every action it picks checked against the plan before it is sent.

A (transfer, mass) is *reachable* for ``proposed`` where its strongest action (-50 %) on every segment keeps
the load under the limit. A policy that only looks one segment ahead can leave that set: after a fast
segment even the strongest action cannot brake in time for the next corner. At waypoint k the shield asks
the plan preview (:meth:`~evoplan_cli.learning.preview.PlanPreview.viability`, the same windowed retimer
the executor runs) for the worst peak shear over the rest of the path if segment k runs under each action
and every later segment under the strongest one, times the load the F/T sensor read at rest, |F_rest| / g:
an action is *viable* where that stays within :data:`SHIELD_MARGIN` of the limit. The policy's action is
sent if it is viable; otherwise the largest viable scale (the fastest safe one); where none is, the action
with the least worst peak (the policy's best effort there). Started inside the reachable set, the shielded
motion never leaves it (the strongest continuation that made the last action viable is still available),
so on a rigid strut it violates only where no action could have prevented it, up to the sensor's
estimate of the load and the margin.

It uses the transfer, the arm's kinematics, the limit and the rest reading; never the true payload.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.learning.preview import G, PlanPreview

SHIELD_MARGIN = 0.98  # an action is viable where its worst predicted peak stays within 98 % of the limit


class ViabilityShield:
    """The shield of one transfer's ``preview`` (module docstring)."""

    def __init__(self, preview: PlanPreview, margin: float = SHIELD_MARGIN) -> None:
        self.preview, self.margin = preview, float(margin)

    def __call__(self, k: int, sdot: float, rest_force: np.ndarray, action: int) -> int:
        """The action sent at waypoint k (path velocity ``sdot`` rad/s, ``rest_force`` (3,) N at rest) in
        place of the policy's ``action``."""
        worst = float(np.linalg.norm(rest_force)) / G * self.preview.viability(k, sdot)
        viable = worst <= self.margin * self.preview.limit_n
        if viable[action]:
            return int(action)
        if not viable.any():
            return int(np.argmin(worst))
        scales = np.array(self.preview.scales)
        return int(np.flatnonzero(viable)[np.argmax(scales[viable])])
