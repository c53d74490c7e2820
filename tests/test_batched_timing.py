"""The batched retimer and the plan preview built on it, against the segment-by-segment computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evoplan_cli.cell import Cell
from evoplan_cli.learning.preview import G, PlanPreview, prefetch
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.actions import PAPER_ACTIONS
from evoplan_cli.timing.retime import Retimer, batched_profiles


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/paper-ur5.yaml"))


def test_profiles_equal_segment_by_segment_retiming_bit_for_bit(cell: Cell) -> None:
    """Random start states up to the full-scale controllable curve (many of them brake) and random scales."""
    retimer = cell.meander.retimer()
    rng = np.random.default_rng(0)
    scales = np.array(PAPER_ACTIONS.scales, dtype=float)
    braking = 0
    for _ in range(60):
        k = int(rng.integers(0, retimer.n_segments))
        x_top = float(retimer.controllable(1.0)[retimer.grid.knot_index[k]])
        x = np.append(rng.uniform(0.0, x_top, 4), [0.0, x_top])
        chosen = rng.choice(scales, len(x))
        profiles = retimer.profiles(k, x, chosen)
        for row, x0, c in zip(profiles, x, chosen):
            segment = retimer.segment(k, math.sqrt(x0), c)
            braking += segment.fallback
            assert np.array_equal(row, retimer._segment(k, x0, c).x_grid)
    assert braking > 20  # the braking branch is exercised


def test_profiles_refuse_a_state_above_the_controllable_curve(cell: Cell) -> None:
    retimer = cell.meander.retimer()
    x_top = float(retimer.controllable(1.0)[retimer.grid.knot_index[2]])
    with pytest.raises(ValueError, match="above the controllable"):
        retimer.profiles(2, np.array([1.01 * x_top + 1e-3]), np.array([1.0]))


def _reference_features(preview: PlanPreview, retimer: Retimer, k: int, sdot: float, rest: np.ndarray) -> np.ndarray:
    """The preview as defined, one retimed segment at a time."""
    now = [retimer.segment(k, sdot, c) for c in preview.scales]
    after = [0.0] * len(now)
    if k + 1 < retimer.n_segments:
        after = [
            min(preview.shear.segment_peak(retimer.segment(k + 1, s.sdot_end, c)) for c in preview.scales) for s in now
        ]
    load_kg = float(np.linalg.norm(rest)) / G
    shear_now = load_kg * np.array([preview.shear.segment_peak(s) for s in now])
    shear_after = load_kg * np.array(after)
    cost = [(s.duration - preview.planned_segment_times[k]) / preview.planned_time for s in now]
    excess = np.maximum(0.0, np.concatenate([shear_now, shear_after]) - preview.limit_n)
    return np.concatenate([shear_now, shear_after, cost, excess])


def test_preview_equals_the_segment_by_segment_definition_along_random_episodes(cell: Cell) -> None:
    rng = np.random.default_rng(1)
    for transfer in (cell.meander, cell.rrt_transfer("slow", cell.meander.path, 0.0, 0.5)):
        retimer = transfer.retimer()
        preview = PlanPreview(cell.plant, retimer, 15.0, PAPER_ACTIONS)
        for episode in range(4):
            sdot, rest = 0.0, np.array([0.3, -0.2, 9.81 * (0.5 + episode)])
            for k in range(retimer.n_segments):
                for _ in range(2):  # the second call is answered from the cache
                    assert np.array_equal(
                        preview.features(k, sdot, rest), _reference_features(preview, retimer, k, sdot, rest)
                    )
                sdot = preview.advance(k, sdot, float(rng.choice(PAPER_ACTIONS.scales)))


def test_profiles_of_several_retimers_at_once_equal_each_one_segment_by_segment(cell: Cell) -> None:
    """batched_profiles stacks requests on different paths' timings (the lock-step environments'); each row
    must still be its own retimer's segment, bit for bit, braking rows included."""
    retimers = [cell.rrt_transfer(f"v{c}", cell.meander.path, 0.0, c).retimer() for c in (1.0, 0.7, 0.35)]
    rng = np.random.default_rng(2)
    scales = np.array(PAPER_ACTIONS.scales, dtype=float)
    requests = []
    for retimer in retimers * 3:
        k = int(rng.integers(0, retimer.n_segments))
        x_top = float(retimer.controllable(1.0)[retimer.grid.knot_index[k]])
        x = np.append(rng.uniform(0.0, x_top, 5), x_top)
        requests.append((retimer, k, x, rng.choice(scales, len(x))))
    braking = 0
    for (retimer, k, x, chosen), profiles in zip(requests, batched_profiles(requests), strict=True):
        for row, x0, c in zip(profiles, x, chosen, strict=True):
            segment = retimer._segment(k, x0, c)
            braking += segment.fallback
            assert np.array_equal(row, segment.x_grid)
    assert braking > 5


def test_prefetched_plans_of_several_previews_equal_the_definition(cell: Cell) -> None:
    """What lock-step environments do (prefetch, then observe) against the one-segment-at-a-time preview."""
    retimers = [cell.rrt_transfer(f"v{c}", cell.meander.path, 0.0, c).retimer() for c in (1.0, 0.5)]
    previews = [PlanPreview(cell.plant, r, 15.0, PAPER_ACTIONS) for r in retimers]
    rng = np.random.default_rng(3)
    rest = np.array([0.1, 0.2, 9.81 * 3.0])
    states = [0.0] * len(previews)
    for k in range(retimers[0].n_segments):
        prefetch([(p, k, sdot) for p, sdot in zip(previews, states)])
        for i, (preview, retimer) in enumerate(zip(previews, retimers)):
            assert (k, states[i]) in preview._plans
            assert np.array_equal(
                preview.features(k, states[i], rest), _reference_features(preview, retimer, k, states[i], rest)
            )
            states[i] = preview.advance(k, states[i], float(rng.choice(PAPER_ACTIONS.scales)))
