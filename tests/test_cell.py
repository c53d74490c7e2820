"""The composition root: the transfers' limits (``timing.*_scaling``), fresh strut plants, the payload
passed as an argument, and the cell's round trip to worker processes."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.parameterize import time_parameterize

QUICKSTART = "recipes/quickstart.yaml"
HALF_ACCELERATION = ["timing.acceleration_scaling=0.5"]


@pytest.fixture(scope="module")
def half() -> Cell:
    return Cell.from_recipe(load_recipe(QUICKSTART, HALF_ACCELERATION))


def test_rrt_transfers_are_timed_like_the_planned_pool(half: Cell) -> None:
    """An RRT transfer (simulate --path rrt, the depalletizing shift, the training pool) is timed under
    the plant's limits times the scaling: the same duration as the planner's own trajectory, which
    time_parameterize scales; and slower than at full acceleration."""
    planned = half.planner.plan(0, 0.3)
    assert planned.ok, planned.plan.reason
    transfer = half.planned_transfer(planned)
    np.testing.assert_allclose(transfer.acceleration_limit, 0.5 * half.plant.acceleration_limit)
    np.testing.assert_array_equal(transfer.velocity_limit, half.plant.velocity_limit)
    assert transfer.original().duration == pytest.approx(planned.trajectory.duration, rel=1e-9)
    full = time_parameterize(planned.plan.path, half.plant.velocity_limit, half.plant.acceleration_limit)
    assert transfer.original().duration > 1.2 * full.duration


def test_explicit_meander_limits_are_absolute(half: Cell) -> None:
    """quickstart gives the meander's limits (pi rad/s, 8 rad/s^2): the scaling does not touch them."""
    full = Cell.from_recipe(load_recipe(QUICKSTART))
    np.testing.assert_array_equal(half.meander.acceleration_limit, np.full(6, 8.0))
    assert half.meander.original().duration == full.meander.original().duration


def test_meander_without_limits_is_timed_under_the_scaled_plant_limits() -> None:
    overrides = ["evaluation_path.velocity_limit_rad_s=null", "evaluation_path.acceleration_limit_rad_s2=null"]
    half = Cell.from_recipe(load_recipe(QUICKSTART, [*overrides, *HALF_ACCELERATION]))
    full = Cell.from_recipe(load_recipe(QUICKSTART, overrides))
    plant, path = half.plant, half.meander.path
    np.testing.assert_array_equal(full.meander.acceleration_limit, plant.acceleration_limit)
    expected = time_parameterize(path, plant.velocity_limit, plant.acceleration_limit, acceleration_scaling=0.5)
    assert half.meander.original().duration == pytest.approx(expected.duration, rel=1e-9)
    assert half.meander.original().duration > 1.2 * full.meander.original().duration


def test_every_strut_plant_has_its_own_arm_and_the_oracle_leaves_the_kinematics_alone(half: Cell) -> None:
    first, second = half.strut_plant(), half.strut_plant()
    assert first.plant is not second.plant and half.plant is not first.plant and half.plant is not second.plant
    episode = run_baseline(
        "identify-oracle", half.meander, half.plant, first, Payload(3.0), half.settings, half.worst_case
    )
    assert not episode.dropped and episode.violations == 0
    assert half.plant.payload == Payload(0.0)  # the oracle took the payload as an argument
    assert first.plant.payload == Payload(3.0) and second.plant.payload == Payload(0.0)


def test_a_cell_travels_to_workers_as_its_recipe(half: Cell) -> None:
    again = pickle.loads(pickle.dumps(half))
    assert again.recipe == half.recipe and again.recipe.source == half.recipe.source
    assert again.settings == half.settings and again.worst_case == half.worst_case
    np.testing.assert_array_equal(again.actions.scales, half.actions.scales)
