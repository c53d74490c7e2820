"""Held-out transfers (never in a training pool), the reach of an action space, and Wilson intervals."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from evoplan_cli.baselines.speed_adjust import speed_adjust
from evoplan_cli.cell import Cell, HeldOut, heldout_seed
from evoplan_cli.depalletize.shift import shift_transfers
from evoplan_cli.evaluation.runner import override_needed, reachable, strongest_scale
from evoplan_cli.evaluation.schema import wilson_interval
from evoplan_cli.learning.transfers import heldout_queries, keep_heldout_queries, load_pool, pool_hashes, run_heldout
from evoplan_cli.planning.pool import TransferPlanner, waypoint_hash, write_plans
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe
from evoplan_cli.simulation.executor import FixedTiming, RetimedTiming, execute
from evoplan_cli.timing.actions import PAPER_ACTIONS

SMALL = ["planning.queries=2", "depalletize.transfers=2"]  # quickstart's cell, two queries per pool


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.from_recipe(load_recipe("recipes/quickstart.yaml", SMALL))


@pytest.fixture(scope="module")
def pools(cell: Cell, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder with training pools 0 (the recipe's seed) and 1 (a replanned pool)."""
    run_dir = tmp_path_factory.mktemp("run")
    for index in (0, 1):
        load_pool(run_dir, cell, cell.recipe.seed, index)
    return run_dir


@pytest.fixture(scope="module")
def heldout(cell: Cell, pools: Path) -> HeldOut:
    return cell.heldout_transfers(2, "eval.transfers", pool_hashes(pools))


def test_wilson_interval_known_values() -> None:
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)  # upper z^2 / (n + z^2)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    assert wilson_interval(10, 10) == pytest.approx((0.72247, 1.0), abs=1e-5)
    z = 1.959963984540054
    for k, n in ((1, 50), (81, 263), (3, 7)):  # the bounds invert the score test: (k/n - p)^2 = z^2 p (1 - p) / n
        f = k / n
        roots = np.sort(np.roots([1 + z * z / n, -(2 * f + z * z / n), f * f]).real)
        assert wilson_interval(k, n) == pytest.approx(tuple(roots), abs=1e-9)
    for bad in ((1, 0), (3, 2), (-1, 4)):
        with pytest.raises(ValueError):
            wilson_interval(*bad)


@pytest.mark.slow
def test_pool_hashes_are_the_planned_paths(cell: Cell, pools: Path, tmp_path: Path) -> None:
    """The hashes read back from pools/*/trajectories.parquet are those of the planned paths (stored
    float64 waypoints, bit for bit), so the check can see a pool path; every pool of the run counts."""
    planned = TransferPlanner(cell.recipe, cell.plant).pool()
    write_plans(tmp_path / "pools" / "007", cell.recipe, planned)
    assert pool_hashes(tmp_path) == {waypoint_hash(p.plan.path.waypoints) for p in planned if p.ok}
    trained = {waypoint_hash(tr.path.waypoints) for i in (0, 1) for tr in load_pool(pools, cell, 0, i).transfers}
    assert pool_hashes(pools) == trained and len(trained) >= 2  # the paths training reads back, both pools


@pytest.mark.slow
def test_heldout_transfers_never_appear_in_a_training_pool(cell: Cell, pools: Path, heldout: HeldOut) -> None:
    assert len(heldout.transfers) == 2 and heldout.refused == 0
    assert [waypoint_hash(tr.path.waypoints) for tr in heldout.transfers] == heldout.hashes
    assert not set(heldout.hashes) & pool_hashes(pools)
    assert all(tr.name.startswith("heldout-") for tr in heldout.transfers)


@pytest.mark.slow
def test_a_pool_holding_heldout_paths_gets_them_refused(
    cell: Cell, heldout: HeldOut, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """A training pool planned from the held-out stream's own seed holds the same paths: every one is
    refused and other paths are planned in their place."""
    run_dir = tmp_path_factory.mktemp("colliding")
    recipe = cell.recipe.model_copy(update={"seed": heldout_seed(cell.recipe.seed)})
    write_plans(run_dir / "pools" / "000", recipe, TransferPlanner(recipe, cell.plant).pool())
    taken = pool_hashes(run_dir)
    assert set(heldout.hashes) & taken  # the same seeded queries: the same paths (a timed-out query aside)
    again = cell.heldout_transfers(2, "eval.transfers", taken)
    assert again.refused >= 1 and not set(again.hashes) & taken and len(again.transfers) == 2


@pytest.mark.slow
def test_a_runs_heldout_queries_are_kept(cell: Cell, pools: Path, heldout: HeldOut, tmp_path: Path) -> None:
    """The queries a run planned are reused: a query that failed once (an RRT time-out on a loaded
    machine) stays failed for that run, so its evaluation and shift see the same paths."""
    run_dir = tmp_path / "run"
    shutil.copytree(pools, run_dir)
    first = run_heldout(cell, run_dir, 2, "eval.transfers")
    assert first.hashes == heldout.hashes and (run_dir / "heldout" / "queries.parquet").is_file()
    queries = heldout_queries(run_dir, cell)
    first_id = int(first.transfers[0].name.removeprefix("heldout-"))
    queries[first_id] = (queries[first_id][0], None)
    keep_heldout_queries(run_dir, cell, queries)
    again = run_heldout(cell, run_dir, 2, "eval.transfers")
    assert again.transfers[0].name == first.transfers[1].name and again.hashes[0] == first.hashes[1]
    assert first.transfers[0].name not in {tr.name for tr in again.transfers}
    assert not heldout_queries(run_dir, Cell.from_recipe(cell.recipe.model_copy(update={"seed": 5})))  # another seed


@pytest.mark.slow
def test_the_shift_draws_from_the_heldout_stream(cell: Cell, pools: Path, heldout: HeldOut) -> None:
    strut = cell.strut_plant()
    shift = shift_transfers(cell, strut, Payload(5.0), pools)
    names = [t.transfer.name for t in shift]
    assert len(names) == 2 and all(name.startswith("heldout-") for name in names)
    kept = {tr.name: waypoint_hash(tr.path.waypoints) for tr in heldout.transfers}
    for t in shift:  # the same query number gives the same path as in the evaluation's held-out set
        if t.transfer.name in kept:
            assert waypoint_hash(t.transfer.path.waypoints) == kept[t.transfer.name]


@pytest.mark.slow
def test_reach_agrees_with_executing_the_strongest_action(cell: Cell, heldout: HeldOut) -> None:
    """Where the known-mass override is below a method's strongest scale (unreachable), the strongest
    action violates; where it is not, it does not (``proposed``: every segment at -50 %; ``original``:
    the planned timing)."""
    strut, limit = cell.strut_plant(), cell.settings.violation_n
    seen = {True: 0, False: 0}
    for transfer in heldout.transfers:
        for mass in (1.0, 3.0, 5.0):
            payload = Payload(mass)
            needed = override_needed(speed_adjust(transfer, strut, payload, cell.settings))
            strongest = strongest_scale("proposed", PAPER_ACTIONS)
            halved = execute(
                RetimedTiming(transfer.retimer()),
                strut,
                payload,
                transfer.q_start,
                cell.settings,
                lambda k, o: strongest,
            )
            assert np.allclose(halved.scales, 0.5)
            assert (halved.peak_shear.max() <= limit) == reachable(needed, strongest), (transfer.name, mass, needed)
            seen[reachable(needed, strongest)] += 1
            planned = execute(FixedTiming(transfer.original()), strut, payload, transfer.q_start, cell.settings)
            can = reachable(needed, strongest_scale("original", PAPER_ACTIONS))
            assert (planned.peak_shear.max() <= limit) == can, (transfer.name, mass, needed)
    assert seen[True] and seen[False]  # both kinds of case were checked
