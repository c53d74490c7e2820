"""The action space of a per-waypoint retiming policy: the acceleration scales it may choose from.

Action k scales the acceleration limits of the next path segment by ``scales[k]`` (DESIGN.md: the
paper's six reductions, k = 0..5 reduces by 10 k %, scale 1.0 ... 0.5). A value object, so that a
method with other choices carries its own; the learned policy stores its scales in ``model.pt``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class ActionSpace:
    """Acceleration scales in (0, 1], one per action, largest first (action 0: as planned)."""

    scales: np.ndarray

    @classmethod
    def reductions(cls, step: float, count: int) -> "ActionSpace":
        """``count`` actions, action k reducing the acceleration by ``k * step`` (scale 1 - k step)."""
        return cls(1.0 - step * np.arange(count))

    def __post_init__(self) -> None:
        scales = np.asarray(self.scales, dtype=float)
        if scales.ndim != 1 or not len(scales) or not np.all((scales > 0.0) & (scales <= 1.0)):
            raise ValueError(f"action scales: need values in (0, 1], got {self.scales}")
        object.__setattr__(self, "scales", scales)

    def __len__(self) -> int:
        return len(self.scales)

    def scale(self, action: int) -> float:
        """The acceleration scale of ``action``."""
        return float(self.scales[action])

    def index(self, scales: np.ndarray) -> np.ndarray:
        """(n,) the action of each of the acceleration ``scales`` (n,): the nearest scale's."""
        distance = np.abs(np.subtract.outer(np.asarray(scales, dtype=float), self.scales))
        return distance.argmin(axis=1).astype(np.int64)

    def label(self, action: int) -> str:
        """How ``action`` changes the acceleration, e.g. "−20 %"."""
        reduction = 100.0 * (1.0 - self.scales[action])
        return f"−{reduction:.0f} %" if reduction > 0 else "0 %"

    def percent(self, action: int) -> int:
        """The scale of ``action`` in percent (100 for action 0), as feature names spell it."""
        return round(100 * float(self.scales[action]))


#: The paper's actions (DESIGN.md): six reductions of 0, 10, ..., 50 %.
PAPER_ACTIONS = ActionSpace.reductions(0.1, 6)
