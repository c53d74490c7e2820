"""The policy's observation at a waypoint, built in one place for training and evaluation.

Two parts (DESIGN.md, paper III-D):

- the 24 sensor features at the waypoint's tick, in this order: measured force F and torque T (F/T
  sensor), mount linear velocity V (joint encoders' kinematics), measured acceleration A
  (accelerometer), joint angles q and velocities qd; the groups of the recipe's
  ``execution.feature_mask`` are zeroed (the vector keeps its length). The executor records these
  in ``Episode.observations``;
- with a :class:`Preview` (the learning stage's plan preview), the preview's values appended. The
  preview follows the path velocity of the chosen scales, as the windowed retimer does, and reads the
  load from the force measured at rest (the observation at waypoint 0).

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


class ObservationBuilder:
    """The observation of one episode: masked sensor features (+ the preview)."""

    def __init__(self, feature_mask: tuple[str, ...] = (), preview: Preview | None = None) -> None:
        self.feature_mask, self.preview = tuple(feature_mask), preview
        self.sdot = 0.0  # path velocity at the current waypoint, rad/s
        self.rest_force: np.ndarray | None = None  # measured force at rest before the motion, N

    def sensor_features(self, readings: TickReadings, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """(24,) the sensor features at the last tick of ``readings`` (q, qd: (n, nq) joint states of those ticks)."""
        features = np.concatenate(
            [
                readings.measured_force[-1],
                readings.measured_torque[-1],
                readings.velocity[-1],
                readings.measured_accel[-1],
                q[-1],
                qd[-1],
            ]
        )
        for group in self.feature_mask:
            features[list(FEATURE_GROUPS[group])] = 0.0
        return features

    def observe(self, k: int, sensor_features: np.ndarray) -> np.ndarray:
        """The observation at waypoint k from the executor's sensor features there (the first call: at rest)."""
        if self.preview is None:
            return sensor_features
        if self.rest_force is None:
            self.rest_force = sensor_features[:3].copy()
        return np.concatenate([sensor_features, self.preview.features(k, self.sdot, self.rest_force)])

    def advance(self, k: int, scale: float) -> None:
        """Segment k is run at acceleration ``scale``: follow the path velocity to waypoint k+1."""
        if self.preview is not None:
            self.sdot = self.preview.advance(k, self.sdot, scale)
