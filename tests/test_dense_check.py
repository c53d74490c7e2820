"""The fast checks against checking every state: the dense re-check that skips samples proven free by hull
distances, and the planner's motion check that skips states proven free by the certifying scenes."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.cell import Cell
from evoplan_cli.planning.pool import TransferPlanner, obstacle_heights
from evoplan_cli.planning.rrt import CLEARANCE_TOLERANCE_M, StateChecker, dense_samples, first_invalid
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
        scene, workcell = planner.workcell.scene(float(height)), planner.workcell
        levels = [*workcell.certifying_scenes(float(height)), workcell.planning_scene(float(height))]
        waypoints = transfer.plan.path.waypoints
        paths = [transfer.plan.path] + [
            JointPath(waypoints + rng.normal(0.0, sigma, waypoints.shape)) for sigma in (0.1, 0.3)
        ]
        for path in paths:
            every = first_invalid(scene, path, recipe.planning.verify_step_m, planner.lower, planner.upper)
            skipping = first_invalid(scene, path, recipe.planning.verify_step_m, planner.lower, planner.upper, levels)
            assert every == skipping
            found += every is not None and every > 0.0
        s, q = dense_samples(transfer.plan.path, scene.geometry_lever_arms(), recipe.planning.verify_step_m)
        assert all(scene.is_valid(qi) for qi in q[:: max(1, len(q) // 200)])  # the planned spline is free
    assert found >= 2  # some paths collide after their start: the skipping stops at the right sample


def test_a_state_free_in_a_certifying_scene_has_every_pair_beyond_its_margin(planner: TransferPlanner) -> None:
    """What the certified motion check relies on, beside the pair lever arms: coal's broad and narrow phase
    honour every pair's margin (``pair_margins_m``), on the hulls' exact distances."""
    rng = np.random.default_rng(4)
    for height in (0.0, 0.5, 0.9):
        clearance = planner.workcell.clearance_scene(height)
        for certifying in planner.workcell.certifying_scenes(height):
            margins = certifying.pair_margins_m
            assert np.all(margins >= planner.workcell.planning_scene(height).pair_margins_m)
            for q in rng.uniform(planner.lower, planner.upper, (100, len(planner.lower))):
                distances = clearance.pair_distances(q)
                if np.all(np.abs(distances - margins) > 1e-6):
                    assert certifying.is_valid(q) == bool(np.all(distances > margins))


def test_certified_motion_check_agrees_with_checking_every_state(
    planner: TransferPlanner, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The segments the planner asks about in two queries (most are blocked between free ends), and segments
    between random free states: the certifying anchors give the answer of checking every state of the
    segment in the planning scene."""
    asked: list[tuple[float, np.ndarray, np.ndarray, int]] = []
    motion_valid, height = StateChecker.motion_valid, 0.0

    def recorded(self: StateChecker, z1: np.ndarray, z2: np.ndarray, n: int) -> bool:
        asked.append((height, z1, z2, n))
        return motion_valid(self, z1, z2, n)

    monkeypatch.setattr(StateChecker, "motion_valid", recorded)
    for plan_id, height in enumerate(obstacle_heights(planner.recipe)[:2]):
        planner.plan(plan_id, float(height))
    monkeypatch.undo()
    recipe, space, rng = planner.recipe, planner.space, np.random.default_rng(3)
    segments = [asked[i] for i in rng.choice(len(asked), min(60, len(asked)), replace=False)]
    planning = planner.workcell.planning_scene(0.5)
    resolution = recipe.planning.max_motion_step_m / np.linalg.norm(space.lever_arms(planning.geometry_lever_arms()))
    lo, hi = space.bounds(planner.lower, planner.upper)
    exact = StateChecker(planning, [], space, planner.lower, planner.upper)
    free = [z for z in rng.uniform(lo, hi, (300, len(lo))) if exact.motion_valid(z, z, 1)]  # free states
    for z1, other in zip(free[0::2], free[1::2]):
        for fraction in (0.05, 0.3, 1.0):  # part of the way to the other free state
            z2 = z1 + fraction * (other - z1)
            segments.append((0.5, z1, z2, max(1, int(np.ceil(np.linalg.norm(z2 - z1) / resolution)))))
    answers, checks = [], np.zeros(2)
    for height, z1, z2, n in segments:
        planning, certifying = planner.workcell.planning_scene(height), planner.workcell.certifying_scenes(height)
        exact = StateChecker(planning, [], space, planner.lower, planner.upper)
        certified = StateChecker(planning, certifying, space, planner.lower, planner.upper)
        q = exact.joints(z1 + (z2 - z1) * (np.arange(1, n + 1) / n)[:, None])
        every = bool(exact.inside(q).all()) and all(planning.is_valid(qi) for qi in q)
        assert certified.motion_valid(z1, z2, n) == every == exact.motion_valid(z1, z2, n)
        answers.append((every, bool(exact.inside(q[-1])) and planning.is_valid(q[-1])))
        checks += (certified.checks, exact.checks)
    every, end_free = np.array(answers).T
    assert every.sum() > 30 and (~every & end_free).sum() > 30  # free segments, and blocked ones with free ends
    assert checks[0] < 0.5 * checks[1]  # and it saved checks


def test_certified_motion_check_plans_the_paths_of_ompls_own_check(planner: TransferPlanner) -> None:
    """The same queries with OMPL's DiscreteMotionValidator and a dense check of every sample (no certifying
    scenes): the same waypoints."""
    exact = TransferPlanner(planner.recipe, planner.plant, certify=False)
    certified = [planner.plan(i, float(h)) for i, h in enumerate(obstacle_heights(planner.recipe))]
    reference = [exact.plan(i, float(h)) for i, h in enumerate(obstacle_heights(planner.recipe))]
    assert sum(tr.ok for tr in reference) >= 2
    for fast, exact in zip(certified, reference):
        assert fast.ok == exact.ok
        if fast.ok:
            assert np.array_equal(fast.plan.path.waypoints, exact.plan.path.waypoints)
            assert fast.plan.state_checks < exact.plan.state_checks
