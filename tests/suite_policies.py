"""External policies for `evoplan suite score --policy tests.suite_policies:NAME` (tests/test_suite.py)."""

from __future__ import annotations

import os

import numpy as np

from evoplan_cli.learning.policy import Decide, LearnedPolicy


class RandomPolicy:
    """Uniform random actions of the six, seeded per episode by the case number."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, case: int) -> None:
        self.rng = np.random.default_rng(case)

    def __call__(self, observation: np.ndarray) -> int:
        return int(self.rng.integers(6))


class TrainedPolicy:
    """The run folder in ``$EVOPLAN_TEST_MODEL`` as an external policy: its greedy decider on the observation."""

    def __init__(self) -> None:
        self.model: LearnedPolicy | None = None
        self.decide: Decide | None = None

    def reset(self, case: int) -> None:
        if self.model is None:
            self.model = LearnedPolicy.load(os.environ["EVOPLAN_TEST_MODEL"])
        self.decide = self.model.deciders()

    def __call__(self, observation: np.ndarray) -> int:
        assert self.decide is not None
        return self.decide(observation)


def raising(observation: np.ndarray) -> int:
    raise ValueError("this policy is broken")


def out_of_range(observation: np.ndarray) -> int:
    return 6


def first_waypoint_float(observation: np.ndarray) -> float:
    return 0.0


random_policy = RandomPolicy()
trained = TrainedPolicy()
