"""The sensor model at the strut mounting: F/T low-pass and noise, accelerometer lag and noise.

Parameters come from the plant YAML's ``sensor`` section. The model is stateful across calls, so a
trajectory can be streamed segment by segment (paper Fig. 4) and read exactly as if in one piece.
"""

from __future__ import annotations

import numpy as np

from evoplan_cli.plant.config import SensorModel

_BLOCK = 64  # ticks filtered per matrix product


class LowPass:
    """First-order low-pass y_k = y_{k-1} + alpha (x_k - y_{k-1}), alpha = 1 - exp(-2 pi f_c dt).

    Vectorised over time: within a block of n ticks, y = L x + d y_0 with L the lower-triangular impulse
    response (alpha (1-alpha)^(i-j)) and d = (1-alpha)^(i+1). A call filters all its blocks with one
    batched product from rest, then carries each block's end state into the next.
    """

    def __init__(self, cutoff_hz: float, dt: float, channels: int) -> None:
        self.alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)
        lag = np.subtract.outer(np.arange(_BLOCK), np.arange(_BLOCK))
        keep = 1.0 - self.alpha
        self._impulse = np.where(lag >= 0, self.alpha * keep ** np.maximum(lag, 0), 0.0)
        self._decay = keep ** (np.arange(_BLOCK) + 1.0)
        self.state: np.ndarray | None = None
        self.channels = channels

    def reset(self, initial: np.ndarray) -> None:
        self.state = np.asarray(initial, dtype=float).copy()

    def end_weights(self, n: int) -> np.ndarray:
        """(n,) w such that n samples x take the output from y to (1 - alpha)^n y + w @ x (:meth:`advance`)."""
        return self.alpha * (1.0 - self.alpha) ** np.arange(n - 1, -1, -1.0)

    def advance(self, weighted: np.ndarray, n: int) -> np.ndarray:
        """The last output after n samples whose :meth:`end_weights` sum is ``weighted`` (channels,), continuing
        from the last call (after :meth:`reset`): :meth:`__call__`'s last row without the others."""
        assert self.state is not None, "reset the filter first"
        self.state = (1.0 - self.alpha) ** n * self.state + weighted
        return self.state.copy()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Filter (n, channels) samples, continuing from the last call."""
        if self.state is None:
            self.reset(x[0])
        n = len(x)
        if n == 0:
            return np.empty_like(x)
        blocks = -(-n // _BLOCK)
        padded = np.zeros((blocks * _BLOCK, x.shape[1]))
        padded[:n] = x
        y = np.matmul(self._impulse, padded.reshape(blocks, _BLOCK, -1))  # from rest, block by block
        state = self.state
        for b in range(blocks):
            y[b] += self._decay[:, None] * state
            state = y[b, -1]
        y = y.reshape(blocks * _BLOCK, -1)[:n]
        self.state = y[-1].copy()
        return y


class Delay:
    """Pure delay by a whole number of ticks; the first reading is held until history exists."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self._history: np.ndarray | None = None

    def reset(self, initial: np.ndarray) -> None:
        self._history = np.repeat(np.asarray(initial, dtype=float)[None], self.ticks, axis=0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.ticks == 0:
            return x
        if self._history is None:
            self.reset(x[0])
        joined = np.vstack([self._history, x])
        self._history = joined[-self.ticks :]
        return joined[: len(x)]

    def last(self, tail: np.ndarray) -> np.ndarray:
        """The last output after samples whose last min(n, ticks + 1) rows are ``tail``, continuing from the
        last call (after :meth:`reset`): :meth:`__call__`'s last row, the history advanced alike."""
        if self.ticks == 0:
            return tail[-1]
        assert self._history is not None, "reset the delay first"
        joined = np.vstack([self._history, tail])
        self._history = joined[-self.ticks :]
        return joined[-self.ticks - 1]


class SensorChain:
    """F/T sensor (low-pass + white noise) and accelerometer (delay + white noise), seeded."""

    def __init__(self, model: SensorModel, dt: float, seed: int) -> None:
        self.model = model
        self.ft_filter = LowPass(model.ft_cutoff_hz, dt, channels=6)
        self.accel_delay = Delay(int(round(model.accel_lag_s / dt)))
        self.rng = np.random.default_rng(seed)
        self._noise_std = np.array([model.force_noise_std_n] * 3 + [model.torque_noise_std_nm] * 3)

    def reset(self, wrench0: np.ndarray, accel0: np.ndarray, seed: int) -> None:
        """Start at rest readings (the sensor has settled before the motion starts)."""
        self.ft_filter.reset(wrench0)
        self.accel_delay.reset(accel0)
        self.rng = np.random.default_rng(seed)

    def read(self, wrench: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured (n,6) wrench and (n,3) acceleration for true values at consecutive ticks."""
        n = len(wrench)
        measured_wrench = self.ft_filter(wrench) + self.rng.standard_normal((n, 6)) * self._noise_std
        measured_accel = self.accel_delay(accel) + self.rng.standard_normal((n, 3)) * self.model.accel_noise_std_mps2
        return measured_wrench, measured_accel

    def read_last(self, weighted_wrench: np.ndarray, accel_tail: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`read`'s last row, (6,) wrench and (3,) acceleration, for n ticks given by the
        :meth:`LowPass.end_weights` sum of their true wrench (6,) and their last ``accel_delay.ticks + 1``
        true accelerations (or all n, if fewer); the filter, delay and noise stream advance as in :meth:`read`."""
        measured_wrench = (
            self.ft_filter.advance(weighted_wrench, n) + self.rng.standard_normal((n, 6))[-1] * self._noise_std
        )
        noise = self.rng.standard_normal((n, 3))[-1] * self.model.accel_noise_std_mps2
        return measured_wrench, self.accel_delay.last(accel_tail) + noise
