"""Joint servo model: PD position tracking with lag, as a ros_control joint trajectory controller
with a position loop behaves, beside ideal tracking.

Each joint follows the reference as a critically damped (by default) second-order system,

    qdd = omega^2 (q_ref - q) + 2 zeta omega (qd_ref - qd) + k_ff qdd_ref,

integrated with semi-implicit Euler at the control period. ``feedforward`` k_ff in [0, 1] sets how
much of the reference acceleration the drive knows in advance (1: no lag for a reference that starts
on the arm's state). The parameters are the recipe's ``execution.servo`` section
(:class:`~evoplan_cli.recipe.ServoSection`: ``bandwidth_hz``, the natural frequency of the position
loop, ``damping`` and ``feedforward``).
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.recipe import ServoSection

SETTLE_TOLERANCE_RAD = 1e-3  # after the reference stops, the arm has settled within this of it
MAX_SETTLE_S = 1.0  # and waits at most this long for it


class ServoState:
    """The arm's actual joint state under the servo, advanced tick by tick from rest at ``q0``."""

    def __init__(self, model: ServoSection, q0: np.ndarray, dt: float) -> None:
        self.model, self.dt = model, dt
        q0 = np.array(q0, dtype=float)
        self.q, self.qd = q0.copy(), np.zeros_like(q0)
        self.omega = 2.0 * np.pi * model.bandwidth_hz
        self._last_ref = q0.copy()

    def _tick(self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> np.ndarray:
        m, w = self.model, self.omega
        qdd = w * w * (q_ref - self.q) + 2.0 * m.damping * w * (qd_ref - self.qd) + m.feedforward * qdd_ref
        self.qd = self.qd + qdd * self.dt
        self.q = self.q + self.qd * self.dt
        return qdd

    def track(
        self, q_ref: np.ndarray, qd_ref: np.ndarray, qdd_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actual (q, qd, qdd) (n, nq) for n reference ticks."""
        q, qd, qdd = np.empty_like(q_ref), np.empty_like(q_ref), np.empty_like(q_ref)
        for i in range(len(q_ref)):
            qdd[i] = self._tick(q_ref[i], qd_ref[i], qdd_ref[i])
            q[i], qd[i] = self.q, self.qd
        if len(q_ref):
            self._last_ref = q_ref[-1].copy()
        return q, qd, qdd

    def settle(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ticks after the reference stopped, until the error is within tolerance (at most MAX_SETTLE_S)."""
        zero = np.zeros_like(self.q)
        rows: list[np.ndarray] = []
        for _ in range(int(MAX_SETTLE_S / self.dt)):
            at_rest = np.max(np.abs(self.qd)) < 1e-2
            if at_rest and np.max(np.abs(self._last_ref - self.q)) < SETTLE_TOLERANCE_RAD:
                break
            qdd = self._tick(self._last_ref, zero, zero)
            rows.append(np.concatenate([self.q, self.qd, qdd]))
        states = np.array(rows, dtype=float).reshape(-1, 3, len(self.q))
        return states[:, 0], states[:, 1], states[:, 2]
