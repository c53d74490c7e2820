"""Shared fixtures. A plant is mutable (``set_payload``), so every test gets its own (loading one takes ~20 ms)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from evoplan_cli.plant import Plant, load_plant


@pytest.fixture(scope="session", autouse=True)
def user_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """evoplan's user cache (unpacked FMUs) in a temporary folder for the session and its subprocesses:
    the tests neither read nor fill the user's."""
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("cache")
        patch.setenv("XDG_CACHE_HOME", str(folder))
        yield folder


@pytest.fixture
def ur5() -> Plant:
    """A fresh UR5 without payload: tests attach payloads to it."""
    return load_plant("ur5")


#: A recipe small enough for end-to-end runs in CI: two short RRT transfers, a 4-point meander, a few
#: dozen training episodes, two evaluation trials (and one held-out transfer), a six-pick shift.
TINY_RECIPE = """
robot: ur5
seed: 0
planning: {queries: 2, n_waypoints: 12,
  joint_lower_rad: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159],
  joint_upper_rad: [3.14159, 3.14159, 3.14159, 3.14159, 3.14159, 3.14159]}
evaluation_path:
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15]]
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
train: {episodes: 24, n_envs: 4, learning_starts: 8, batch_size: 4, normalizer_episodes: 4, checkpoint_every: 12,
        epsilon_decay_episodes: 12}
eval: {trials: 2, transfers: 1, workers: 1}
depalletize: {picks: 6, unknown_share: 0.5, transfers: 2, handling_time_s: 1.5}
"""


@pytest.fixture(scope="module")
def tiny_recipe(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("recipe") / "tiny.yaml"
    path.write_text(TINY_RECIPE)
    return path
