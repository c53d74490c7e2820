"""Input shaping of a path timing: the motion along the path passed through an impulse sequence tuned to
a lightly damped mode (the compliant cup's lateral mode), so the mode is barely excited.

A shaper is impulses A_j >= 0 (sum 1) at delays t_j >= 0 (s). The shaped path motion is

    s_sh(t) = sum_j A_j s(t - t_j),    sdot_sh(t) = sum_j A_j sdot(t - t_j)    (s(t < 0) = s_0),

a convex combination of delayed copies of the time law s(t): it stays on the geometric path, its path
velocity and (sum of the delayed) accelerations stay within the convex hull of the original's, and it
ends at rest t_last later. For a mode x'' + 2 zeta omega x' + omega^2 x = omega^2 F(t), a ZV shaper
(A = (1, K) / (1 + K), t = (0, T_d / 2), K = exp(-zeta pi / sqrt(1 - zeta^2)), T_d = 2 pi / omega_d)
leaves no residual vibration after any step of F; ZVD (1, 2K, K^2) / (1 + K)^2 at (0, T_d / 2, T_d)
is insensitive to the frequency to first order. A frequency range (the cup's stiffness is uncertain) is
covered by convolving ZV shapers at several frequencies across it (:func:`range_shaper`): each zeroes
the vibration at its own frequency.

The rigid force F_r = a(s) sddot + b(s) sdot^2 + c(s) is linear in sddot but not in sdot^2, so the
shaped F_r is the convex combination of the delayed F_r only up to the change of sdot and of the path
coefficients over the shaper's duration (a few tens of ms): the budget retimer re-weights its budgets
along the path against the shaped motion's own rigid shear (:func:`~evoplan_cli.timing.budget.shaped_weights`),
re-checked by executing it (tests/test_budget.py, benchmarks/bench_budget_reach.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evoplan_cli.timing.parameterize import Trajectory
from evoplan_cli.timing.path import JointPath

SAMPLE_S = 0.002  # s: the shaped motion is sampled at this step and followed with constant sddot between


@dataclass(frozen=True)
class Shaper:
    """Impulses ``amplitudes`` (n,) (nonnegative, sum 1) at ``delays`` (n,) s, the first at 0."""

    amplitudes: np.ndarray
    delays: np.ndarray

    @property
    def duration(self) -> float:
        """The delay of the last impulse, s: the time the shaped motion adds."""
        return float(self.delays.max())

    def then(self, other: "Shaper") -> "Shaper":
        """The convolution of the two impulse sequences."""
        amplitudes = np.outer(self.amplitudes, other.amplitudes).ravel()
        delays = np.add.outer(self.delays, other.delays).ravel()
        return Shaper(amplitudes, delays)


def zv_shaper(omega: float, zeta: float, derivatives: int = 0) -> Shaper:
    """ZV (``derivatives`` 0), ZVD (1), ZVDD (2), ... for a mode of natural frequency ``omega`` rad/s and
    damping ratio ``zeta`` < 1: the binomial impulses (1 + K z)^(n+1) / (1 + K)^(n+1) at half periods."""
    if not (omega > 0.0 and 0.0 <= zeta < 1.0):
        raise ValueError(f"shaper: need omega > 0 and 0 <= zeta < 1, got {omega}, {zeta}")
    damped = math.sqrt(1.0 - zeta**2)
    k = math.exp(-zeta * math.pi / damped)
    n = derivatives + 1
    amplitudes = np.array([math.comb(n, j) * k**j for j in range(n + 1)]) / (1.0 + k) ** n
    return Shaper(amplitudes, np.arange(n + 1) * math.pi / (omega * damped))


def range_shaper(omega_low: float, omega_high: float, zeta: float, count: int) -> Shaper:
    """ZV shapers at ``count`` frequencies spread geometrically over [omega_low, omega_high] rad/s,
    convolved: residual vibration zero at each of them and small between."""
    if count < 1 or not 0.0 < omega_low <= omega_high:
        raise ValueError(
            f"range shaper: need 0 < omega_low <= omega_high and count >= 1, got {omega_low}, {omega_high}, {count}"
        )
    shaper = Shaper(np.ones(1), np.zeros(1))
    for omega in np.geomspace(omega_low, omega_high, count):
        shaper = shaper.then(zv_shaper(float(omega), zeta))
    return shaper


class TimeLaw:
    """s(t), sdot(t) of a trajectory on a grid (u constant per interval), for any t (s): before 0 at the
    start at rest-or-not, after the end at the end."""

    def __init__(self, s_grid: np.ndarray, x_grid: np.ndarray) -> None:
        self.s = np.asarray(s_grid, dtype=float)
        self.sdot = np.sqrt(np.maximum(np.asarray(x_grid, dtype=float), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(
                self.sdot[:-1] + self.sdot[1:] > 0.0, 2.0 * np.diff(self.s) / (self.sdot[:-1] + self.sdot[1:]), 0.0
            )
        self.t = np.concatenate(([0.0], np.cumsum(tau)))
        self.u = np.where(tau > 0.0, np.diff(self.sdot) / np.where(tau > 0.0, tau, 1.0), 0.0)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """s (rad) and sdot (rad/s) at times ``t``; held before 0 (s_0, 0 if the start is at rest) and after the end."""
        t = np.asarray(t, dtype=float)
        clipped = np.clip(t, 0.0, self.t[-1])
        i = np.clip(np.searchsorted(self.t, clipped, side="right") - 1, 0, len(self.u) - 1)
        tau = clipped - self.t[i]
        sdot = np.maximum(self.sdot[i] + self.u[i] * tau, 0.0)
        s = np.minimum(self.s[i] + tau * (self.sdot[i] + 0.5 * self.u[i] * tau), self.s[i + 1])
        sdot = np.where(t > self.t[-1], self.sdot[-1], np.where(t < 0.0, self.sdot[0], sdot))
        return s, sdot


def shaped_law(law: TimeLaw, shaper: Shaper, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s_sh, sdot_sh of the shaped motion at times ``t`` (s) (module docstring)."""
    s, sdot = np.zeros(len(t)), np.zeros(len(t))
    for amplitude, delay in zip(shaper.amplitudes.tolist(), shaper.delays.tolist()):
        s_j, sdot_j = law.at(t - delay)
        s += amplitude * s_j
        sdot += amplitude * sdot_j
    return s, sdot


def shaped_piece(
    path: JointPath, law: TimeLaw, shaper: Shaper, t_from: float, s_from: float, s_to: float, x_from: float
) -> tuple[Trajectory, float]:
    """The shaped motion from time ``t_from`` (s), where it is at ``s_from`` with x = sdot^2 ``x_from``, to
    ``s_to`` (rad), sampled every :data:`SAMPLE_S` and followed with constant sddot between samples; and
    the time at which it reaches ``s_to``. ``law`` must cover the shaped motion up to there."""
    horizon = float(np.interp(s_to, law.s, law.t)) + shaper.duration  # the raw motion reaches s_to before
    t = np.arange(t_from, horizon + SAMPLE_S, SAMPLE_S)
    s, sdot = shaped_law(law, shaper, t)
    reach = np.flatnonzero(s >= s_to)
    if len(reach) and reach[0] > 0:  # between the last sample below s_to and the first at or above it
        j = int(reach[0])
        w = (s_to - s[j - 1]) / (s[j] - s[j - 1])
        t_end, sdot_end = float(t[j - 1] + w * SAMPLE_S), float(sdot[j - 1] + w * (sdot[j] - sdot[j - 1]))
    else:
        t_end, sdot_end = (float(t[0]), float(sdot[0])) if len(reach) else (horizon, 0.0)
    # samples at least half a step from both ends in time, strictly inside in s (no sliver intervals)
    inside = (t > t_from + 0.5 * SAMPLE_S) & (t < t_end - 0.5 * SAMPLE_S) & (s > s_from) & (s < s_to)
    s_grid = np.concatenate(([s_from], s[inside], [s_to]))
    x_grid = np.concatenate(([x_from], sdot[inside] ** 2, [sdot_end**2]))
    u_grid = np.diff(x_grid) / (2.0 * np.diff(s_grid))
    return Trajectory(path, s_grid, x_grid, u_grid), t_end
