"""The shear-budget method: its retimer against IPOPT and the joint-limited timing, a 1 kHz re-check of
its budgets, a controller built from observations only, and its randomization keys and draws."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.cell import Cell
from evoplan_cli.learning.agent import QNetwork
from evoplan_cli.learning.budget import PLAN_BLOCKS, ShearBudgetPlan, plan_names
from evoplan_cli.learning.env import EpisodeSampler, PlantDraw
from evoplan_cli.learning.policy import GreedyController
from evoplan_cli.learning.train import draw_columns
from evoplan_cli.plant import Payload, strut_wrench
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.executor import Execution
from evoplan_cli.simulation.observation import ObservationBuilder
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.timing.budget import BudgetRetimer
from evoplan_cli.timing.parameterize import path_grid
from evoplan_cli.timing.shear import ShearConstraint
from tests.evoplan_run import evoplan_main

LIMIT = 15.0


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/robust-quick.yaml"))


def _retimer(cell: Cell, mass: float, limit: float = LIMIT) -> tuple[BudgetRetimer, ShearConstraint]:
    tr = cell.meander
    shear = ShearConstraint.on_grid(
        cell.plant, path_grid(tr.path, tr.grid_per_segment), cell.plant.payload_body(Payload(mass))
    )
    return BudgetRetimer(tr, shear, limit), shear


def _dense_shear(cell: Cell, trajectory, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (1 kHz) and max(|F_x|, |F_y|) of the rigid strut wrench there, recomputed with Pinocchio."""
    t = np.arange(0.0, trajectory.duration, 1e-3)
    q, qd, qdd = trajectory.sample(t)
    cell.plant.set_payload(mass)
    try:
        force = strut_wrench(cell.plant, q, qd, qdd).force
    finally:
        cell.plant.set_payload(0.0)
    return t, np.abs(force[:, :2]).max(axis=1)


def test_a_full_budget_is_the_ipopt_oracle_and_no_budget_the_joint_limited_timing(cell: Cell) -> None:
    retimer, shear = _retimer(cell, 4.89)
    full = retimer.run(np.ones(retimer.n_segments))
    oracle, _ = oracle_trajectory(cell.plant, cell.meander, cell.plant.payload_body(Payload(4.89)), LIMIT)
    assert full.duration == pytest.approx(oracle.duration, rel=2e-3)  # reachability vs IPOPT, same grid and margin
    assert shear.profile(full).max() <= 0.99 * LIMIT + 1e-9
    free, _ = _retimer(cell, 4.89, limit=1e6)
    np.testing.assert_allclose(free.run(np.ones(free.n_segments)).x_grid, cell.meander.original().x_grid, atol=1e-9)


def test_mixed_budgets_hold_on_a_1khz_recheck_and_stop_at_the_end(cell: Cell) -> None:
    mass = 4.0
    retimer, _ = _retimer(cell, mass)
    fractions = np.array([1.0, 0.55, 0.9, 0.6, 1.0, 0.7, 0.55, 1.0, 0.8])
    sdot, start = 0.0, 0.0
    for k, f in enumerate(fractions):
        segment = retimer.segment(k, sdot, f)
        t, peak = _dense_shear(cell, segment, mass)
        assert peak.max() <= 1.02 * LIMIT  # the full budget (1 % margin) holds between grid points within 2 %
        if not segment.fallback:  # no braking after a larger budget: this segment's own budget holds
            assert peak.max() <= 1.02 * f * LIMIT, (k, f, peak.max())
        sdot, start = segment.sdot_end, start + segment.duration
    assert sdot == 0.0
    assert sum(bool(retimer.segment(k, 0.0, f).fallback) for k, f in enumerate(fractions)) == 0  # from rest: none


def _network(actions) -> QNetwork:
    torch.manual_seed(0)
    return QNetwork(len(plan_names(actions)), 16, actions, PLAN_BLOCKS).eval()


def test_the_controller_reads_observations_only_never_the_true_payload(cell: Cell) -> None:
    """An episode's readings replayed into fresh plans and controllers give the episode's actions, whatever
    payload the arm model carries meanwhile."""
    tr, settings, actions = cell.meander, cell.settings, cell.actions
    planned = np.diff(tr.original().t_grid[tr.original().knot_index])
    network = _network(actions)

    class RecordingPlan(ShearBudgetPlan):
        def sense(self, readings) -> None:
            self.readings = [*getattr(self, "readings", []), readings]
            super().sense(readings)

    def fresh() -> tuple[RecordingPlan, GreedyController]:
        plan = RecordingPlan(tr, cell.plant, settings.violation_n, actions, planned)
        return plan, GreedyController(network, actions, ObservationBuilder(settings.feature_mask, plan))

    recorded, controller = fresh()
    plant = PinocchioStrutPlant(Cell.from_recipe(cell.recipe).plant)
    run = Execution(recorded, plant, Payload(3.3), tr.q_start, settings, 5)
    observations = []
    while not run.done:
        observations.append(run.observation)
        run.step(controller(run.k, run.observation))
    replayed = []
    for carried in (Payload(0.5), Payload(4.9, (0.02, 0.0, 0.0))):
        cell.plant.set_payload(carried.mass_kg, carried.com_offset_m)
        try:
            plan, replay = fresh()
            plan.sense(recorded.readings[0])
            for k, (observation, segment) in enumerate(zip(observations, recorded.readings[1:])):
                sdot = replay.observer.sdot
                plan.segment(k, sdot, replay(k, observation))
                plan.sense(segment)
        finally:
            cell.plant.set_payload(0.0)
        replayed.append(replay.actions)
    assert replayed[0] == replayed[1] == controller.actions
    assert plan.identified is not None and plan.identified.mass_kg == pytest.approx(3.3, abs=0.05)


def test_randomization_draws_are_seeded_within_their_ranges_and_logged() -> None:
    recipe = load_recipe("recipes/robust-quick.yaml")
    ranges = recipe.train.randomize
    assert ranges is not None
    draws = [PlantDraw.sample(ranges, np.random.default_rng(7)) for _ in range(2)]
    assert draws[0] == draws[1]
    many = [PlantDraw.sample(ranges, rng) for rng in [np.random.default_rng(1)] for _ in range(200)]
    stiffness = np.array([d.stiffness_factor for d in many])
    assert ranges.stiffness_factor[0] <= stiffness.min() and stiffness.max() <= ranges.stiffness_factor[1]
    assert 0.1 < np.mean([d.rigid for d in many]) < 0.3  # rigid_share 0.2
    row = draw_columns(many[0])
    assert row["stiffness_factor"] == many[0].stiffness_factor and row["plant_rigid"] == many[0].rigid
    sampler = EpisodeSampler(recipe.train, recipe.limits.violation_n, seed=3)
    assert isinstance(sampler.train.randomize, type(ranges))


@pytest.mark.parametrize(
    "override, key",
    [
        ("train.randomize.stiffness_factor=[3.0, 0.3]", "train.randomize.stiffness_factor"),
        ("train.randomize.friction_coefficient=[-0.1, 0.5]", "train.randomize.friction_coefficient"),
        ("train.randomize.rigid_share=1.5", "train.randomize.rigid_share"),
        ("train.budget_fractions=[0.6, 0.9]", "train.budget_fractions"),
        ("plant.kind=pinocchio", "train.randomize"),
    ],
)
def test_bad_randomization_exits_2_naming_the_key(override: str, key: str) -> None:
    code, out, err = evoplan_main("recipe", "check", "recipes/robust-quick.yaml", "--set", override)
    assert code == 2
    assert key in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
