"""The viability shield of ``proposed-shielded``: its rollout against the executed motion on the exact
Pinocchio plant, and no violation wherever the strongest action reaches the limit, whatever the policy."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_cli.baselines.speed_adjust import speed_adjust
from evoplan_cli.cell import Cell
from evoplan_cli.evaluation.runner import override_needed, reachable
from evoplan_cli.learning.policy import GreedyController
from evoplan_cli.learning.preview import PlanPreview
from evoplan_cli.learning.shield import SHIELD_MARGIN, ViabilityShield
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.executor import RetimedTiming, execute
from evoplan_cli.simulation.observation import ObservationBuilder
from evoplan_cli.simulation.plant_interface import PinocchioStrutPlant
from evoplan_cli.timing.actions import PAPER_ACTIONS
from evoplan_cli.timing.transfer import Transfer


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/quickstart.yaml", ["planning.queries=2"]))


@pytest.fixture(scope="module")
def transfers(cell: Cell) -> list[Transfer]:
    return list(cell.heldout_transfers(3, "eval.transfers").transfers)


def _preview(cell: Cell, transfer: Transfer) -> PlanPreview:
    return PlanPreview(cell.plant, transfer.retimer(), cell.settings.violation_n, PAPER_ACTIONS)


def test_the_rollout_is_the_executed_motion_on_the_exact_plant(cell: Cell, transfers: list[Transfer]) -> None:
    """Segment 0 under each action, then the strongest to the end: the preview's worst peak per kg times the
    mass is the peak the exact plant (Pinocchio's wrench at every 1 kHz tick) shows, within the grid's 2 %."""
    transfer, mass = transfers[0], 3.0
    worst = mass * _preview(cell, transfer).viability(0, 0.0)
    strongest = float(PAPER_ACTIONS.scales.min())
    exact = PinocchioStrutPlant(Cell.from_recipe(cell.recipe).plant, exact=True)
    for action, scale in enumerate(PAPER_ACTIONS.scales):
        run = execute(
            RetimedTiming(transfer.retimer()),
            exact,
            Payload(mass),
            transfer.q_start,
            cell.settings,
            lambda k, o, scale=scale: scale if k == 0 else strongest,
        )
        assert run.peak_shear.max() == pytest.approx(worst[action], rel=0.02), (action, run.peak_shear, worst)


def test_shielded_the_fastest_policy_never_violates_where_the_strongest_action_reaches(
    cell: Cell, transfers: list[Transfer]
) -> None:
    """The policy that never reduces (action 0, the original timing) violates on reachable runs; behind the
    shield it violates on none of them (the executor's 1 kHz check); where no action reaches, the shield
    sends the action of least worst peak."""
    strut, settings, limit = cell.strut_plant(), cell.settings, cell.settings.violation_n
    seen = {True: 0, False: 0}
    unshielded_violations = 0
    for transfer in transfers:
        preview = _preview(cell, transfer)
        for mass in (2.0, 3.5, 5.0):
            payload = Payload(mass)
            can = reachable(override_needed(speed_adjust(transfer, strut, payload, settings)), 0.5)
            seen[can] += 1
            for shield in (None, ViabilityShield(preview)):
                observer = ObservationBuilder(settings.feature_mask, preview)
                controller = GreedyController(lambda obs: 0, PAPER_ACTIONS, observer, shield)
                run = execute(RetimedTiming(transfer.retimer()), strut, payload, transfer.q_start, settings, controller)
                if shield is None:
                    unshielded_violations += int(can and run.violations > 0)
                elif can:
                    assert run.violations == 0 and run.peak_shear.max() <= limit, (transfer.name, mass)
                else:
                    load = float(np.linalg.norm(observer.rest_force)) / 9.81
                    first = load * preview.viability(0, 0.0)
                    assert first.min() > SHIELD_MARGIN * limit and controller.actions[0] == int(np.argmin(first))
    assert unshielded_violations > 0 and seen[True] > 0 and seen[False] > 0
