"""Joint servo model: PD position tracking with lag, as a ros_control joint trajectory controller
with a position loop behaves, beside ideal tracking.

Each joint follows the reference as a critically damped (by default) second-order system,

    qdd = omega^2 (q_ref - q) + 2 zeta omega (qd_ref - qd) + k_ff qdd_ref,

integrated with semi-implicit Euler at the control period. ``feedforward`` k_ff in [0, 1] sets how
much of the reference acceleration the drive knows in advance (1: no lag for a reference that starts
on the arm's state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ServoModel:
    bandwidth_hz: float = 8.0  # natural frequency of the position loop
    damping: float = 1.0
    feedforward: float = 0.0
    settle_tolerance_rad: float = 1e-3
    max_settle_s: float = 1.0

    def start(self, q0: np.ndarray, dt: float) -> "ServoState":
        return ServoState(self, np.array(q0, dtype=float), dt)


class ServoState:
    """The arm's actual joint state under the servo, advanced tick by tick."""

    def __init__(self, model: ServoModel, q0: np.ndarray, dt: float) -> None:
        self.model, self.dt = model, dt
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
        """Ticks after the reference stopped, until the error is within tolerance (at most max_settle_s)."""
        zero = np.zeros_like(self.q)
        rows: list[np.ndarray] = []
        for _ in range(int(self.model.max_settle_s / self.dt)):
            at_rest = np.max(np.abs(self.qd)) < 1e-2
            if at_rest and np.max(np.abs(self._last_ref - self.q)) < self.model.settle_tolerance_rad:
                break
            qdd = self._tick(self._last_ref, zero, zero)
            rows.append(np.concatenate([self.q, self.qd, qdd]))
        states = np.array(rows, dtype=float).reshape(-1, 3, len(self.q))
        return states[:, 0], states[:, 1], states[:, 2]
