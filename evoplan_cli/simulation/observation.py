"""The policy's observation at a waypoint, built in one place for training and evaluation.

Two parts (DESIGN.md, paper III-D):

- the 24 sensor features at the waypoint's tick (:func:`sensor_features`), in this order: measured
  force F and torque T (F/T sensor), mount linear velocity V (joint encoders' kinematics), measured
  acceleration A (accelerometer), joint angles q and velocities qd. The executor records them
  unmasked in ``Episode.observations``; the builder zeroes the groups of the recipe's
  ``execution.feature_mask`` (the vector keeps its length);
- with a :class:`Preview` (the learning stage's plan preview), the preview's values appended. The
  preview follows the path velocity of the chosen scales, as the windowed retimer does, and reads the
  load from the force measured at rest (the features at waypoint 0, read before masking: a masked
  force hides the F/T sensor from the network, not the rest load from the planner).

One :class:`ObservationBuilder` per episode: the training environment and the evaluation controller
build their observations with it, so the two cannot drift apart.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from evoplan_cli.plant import FEATURE_GROUPS
from evoplan_cli.simulation.plant_interface import TickReadings


class Preview(Protocol):
    """What the planner predicts for the next segments (e.g. :class:`~evoplan_cli.learning.preview.PlanPreview`)."""

    def features(self, k: int, sdot: float, rest_force: np.ndarray) -> np.ndarray:
        """The preview at waypoint k from path velocity ``sdot`` (rad/s), for the load of ``rest_force`` (3,) N."""

    def advance(self, k: int, sdot: float, scale: float) -> float:
        """The path velocity at waypoint k+1 after segment k at acceleration ``scale``, rad/s."""


def sensor_features(readings: TickReadings, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """(24,) the unmasked sensor features at the last tick of ``readings`` (q, qd: (n, nq) joint states of those ticks)."""
    return np.concatenate(
        [
            readings.measured_force[-1],
            readings.measured_torque[-1],
            readings.velocity[-1],
            readings.measured_accel[-1],
            q[-1],
            qd[-1],
        ]
    )


class ObservationBuilder:
    """The observation of one episode: masked sensor features (+ the preview)."""

    def __init__(self, feature_mask: tuple[str, ...] = (), preview: Preview | None = None) -> None:
        self.preview = preview
        self.masked = [i for group in feature_mask for i in FEATURE_GROUPS[group]]  # indices zeroed
        self.sdot = 0.0  # path velocity at the current waypoint, rad/s
        self.rest_force: np.ndarray | None = None  # measured force at rest before the motion, N

    def observe(self, k: int, sensor_features: np.ndarray) -> np.ndarray:
        """The observation at waypoint k from the executor's unmasked sensor features there (the first
        call: at rest)."""
        if self.rest_force is None:
            self.rest_force = sensor_features[:3].copy()
        features = np.array(sensor_features, dtype=float)
        features[self.masked] = 0.0
        if self.preview is None:
            return features
        return np.concatenate([features, self.preview.features(k, self.sdot, self.rest_force)])

    def advance(self, k: int, scale: float) -> None:
        """Segment k is run at acceleration ``scale``: follow the path velocity to waypoint k+1."""
        if self.preview is not None:
            self.sdot = self.preview.advance(k, self.sdot, scale)
