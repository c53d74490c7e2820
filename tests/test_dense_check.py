"""The dense re-check that skips samples proven free by hull distances, against checking every sample."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.cell import Cell
from evoplan_cli.planning.pool import TransferPlanner, obstacle_heights
from evoplan_cli.planning.rrt import CLEARANCE_TOLERANCE_M, dense_samples, first_invalid
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.path import JointPath


@pytest.fixture(scope="module")
def planner() -> TransferPlanner:
    recipe = load_recipe("recipes/paper-ur5.yaml", ["planning.queries=3"])
    return Cell.from_recipe(recipe).planner


def test_pair_lever_arms_bound_the_change_of_every_pair_distance(planner: TransferPlanner) -> None:
    """Random configurations and steps: |distance change| <= arms . |dq| for every pair, on the hulls."""
    scene = planner.workcell.clearance_scene(0.6)
    arms = scene.pair_lever_arms()
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = rng.uniform(planner.lower, planner.upper)
        dq = rng.normal(0.0, 0.05, len(q))
        change = np.abs(scene.pair_distances(q + dq) - scene.pair_distances(q))
        assert np.all(change <= arms @ np.abs(dq) + 1e-9)


def test_hull_distances_are_lower_bounds_of_the_mesh_distances(planner: TransferPlanner) -> None:
    """Up to coal's distance accuracy (below a micrometre here), well inside the tolerance the check subtracts."""
    hulls, meshes = planner.workcell.clearance_scene(0.6), planner.workcell.scene(0.6)
    rng = np.random.default_rng(1)
    for q in rng.uniform(planner.lower, planner.upper, (10, len(planner.lower))):
        assert np.all(hulls.pair_distances(q) <= meshes.pair_distances(q) + 0.1 * CLEARANCE_TOLERANCE_M)


def test_skipping_proven_free_samples_finds_the_same_first_invalid_sample(planner: TransferPlanner) -> None:
    """Planned (free) splines, and the same splines bent into obstacles and out of the joint box."""
    recipe, rng = planner.recipe, np.random.default_rng(2)
    found = 0
    for plan_id, height in enumerate(obstacle_heights(recipe)):
        transfer = planner.plan(plan_id, float(height))
        if not transfer.ok:
            continue
        scene, clearance = planner.workcell.scene(float(height)), planner.workcell.clearance_scene(float(height))
        waypoints = transfer.plan.path.waypoints
        paths = [transfer.plan.path] + [
            JointPath(waypoints + rng.normal(0.0, sigma, waypoints.shape)) for sigma in (0.1, 0.3)
        ]
        for path in paths:
            every = first_invalid(scene, path, recipe.planning.verify_step_m, planner.lower, planner.upper)
            skipping = first_invalid(
                scene, path, recipe.planning.verify_step_m, planner.lower, planner.upper, clearance
            )
            assert every == skipping
            found += every is not None and every > 0.0
        s, q = dense_samples(transfer.plan.path, scene.geometry_lever_arms(), recipe.planning.verify_step_m)
        assert all(scene.is_valid(qi) for qi in q[:: max(1, len(q) // 200)])  # the planned spline is free
    assert found >= 2  # some paths collide after their start: the skipping stops at the right sample
