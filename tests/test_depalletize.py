"""`evoplan depalletize`: a shift of mixed picks; its totals are the sums over its picks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan, evoplan_main

from evoplan_cli.cell import Cell
from evoplan_cli.depalletize.registry import load_registry
from evoplan_cli.depalletize.shift import STRATEGIES, heaviest_object, shift_picks, shift_transfers
from evoplan_cli.errors import InputError
from evoplan_cli.fmu import build_fmu
from evoplan_cli.plant import Payload, mount_motion, wrench_from_motion
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.parameterize import Trajectory


@pytest.fixture(scope="module")
def shift(tiny_recipe: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("shift")
    train = evoplan("train", str(tiny_recipe), "--out", str(root / "run"))
    assert train.returncode == 0, train.stderr
    proc = evoplan(
        "depalletize",
        str(tiny_recipe),
        "--registry",
        "recipes/registry.yaml",
        "--model",
        str(root / "run"),
        "--out",
        str(root / "shift"),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    return root / "shift"


def test_totals_equal_the_sum_over_picks(shift: Path) -> None:
    report = json.loads((shift / "depalletize.json").read_text())
    picks = pd.read_parquet(shift / "shift.parquet")
    for strategy in STRATEGIES:
        rows = picks[picks.strategy == strategy]
        totals = report[strategy]
        assert totals["picks"] == len(rows) == 6
        assert totals["drops"] == rows.dropped.sum() and totals["completed"] == (~rows.dropped).sum()
        assert totals["violations"] == rows.violations.sum()
        assert totals["transfer_time_s"] == pytest.approx(rows.executed_time_s.sum())
        cycle = (rows.executed_time_s + rows.return_time_s + rows.handling_time_s).sum()
        assert totals["cycle_time_s"] == pytest.approx(cycle)
        assert totals["picks_per_hour"] == pytest.approx(3600 * totals["completed"] / cycle)
    mixed = picks[picks.strategy == "registry+learned"]
    assert set(mixed[mixed.registered].timing) == {"hand-tuned"} and set(mixed[~mixed.registered].timing) == {
        "proposed"
    }
    # every strategy moves the same objects along the same transfers
    for column in ("object", "mass_kg", "transfer", "return_time_s"):
        assert (picks[picks.strategy == "oracle"][column].to_numpy() == mixed[column].to_numpy()).all()


def test_oracle_and_worst_case_keep_every_object(shift: Path) -> None:
    picks = pd.read_parquet(shift / "shift.parquet")
    for strategy in ("oracle", "worst-case"):
        rows = picks[picks.strategy == strategy]
        assert not rows.dropped.any() and rows.violations.sum() == 0


def dense_peak(cell: Cell, trajectory: Trajectory, payload: Payload) -> float:
    """Peak |F_x|, |F_y| (N) of ``payload`` along ``trajectory`` re-checked at 1 kHz from the trajectory
    itself (the strut wrench of the sampled motion, not the executor)."""
    times = np.append(np.arange(0.0, trajectory.duration, 1e-3), trajectory.duration)
    q, qd, qdd = trajectory.sample(times)
    shear = wrench_from_motion(cell.plant.payload_body(payload), mount_motion(cell.plant, q, qd, qdd)).shear
    return float(np.abs(shear).max())


@pytest.mark.slow
def test_tuned_registry_keeps_every_shift_transfer_under_the_limit(
    tiny_recipe: Path, shift: Path, tmp_path: Path
) -> None:
    run_dir, tuned_file = shift.parent / "run", tmp_path / "tuned.yaml"
    code, _, err = evoplan_main(
        "registry",
        "tune",
        str(tiny_recipe),
        "--registry",
        "recipes/registry.yaml",
        "--model",
        str(run_dir),
        "--out",
        str(tuned_file),
    )
    assert code == 0, err
    text, tuned = tuned_file.read_text(), load_registry(tuned_file)
    assert text.startswith("#") and "evoplan registry tune" in text
    assert [o.name for o in tuned.objects] == [o.name for o in load_registry("recipes/registry.yaml").objects]
    cell = Cell.from_recipe(load_recipe(tiny_recipe))
    limit = cell.settings.violation_n
    heaviest = heaviest_object(cell.recipe, tuned)
    transfers = [t.transfer for t in shift_transfers(cell, cell.strut_plant(), heaviest, run_dir)]
    assert len(transfers) == 2
    for obj in tuned.objects:
        c = obj.acceleration_override
        assert max(dense_peak(cell, tr.scaled(c), obj.payload) for tr in transfers) <= limit, obj.name
        if c < 0.99:  # the slowest transfer needs it: 0.01 faster violates there
            assert max(dense_peak(cell, tr.scaled(c + 0.01), obj.payload) for tr in transfers) > limit, obj.name
    # the shift with registered objects only: no violation
    proc = evoplan(
        "depalletize",
        str(tiny_recipe),
        "--registry",
        str(tuned_file),
        "--model",
        str(run_dir),
        "--out",
        str(tmp_path / "shift"),
        "--set",
        "depalletize.unknown_share=0.0",
    )
    assert proc.returncode == 0, proc.stderr
    picks = pd.read_parquet(tmp_path / "shift" / "shift.parquet")
    registered = picks[picks.strategy == "registry+learned"]
    assert registered.registered.all() and registered.violations.sum() == 0
    assert registered[["peak_fx_n", "peak_fy_n"]].to_numpy().max() <= limit


def test_shift_mix_follows_the_unknown_share() -> None:
    registry = load_registry("recipes/registry.yaml")
    recipe = load_recipe("recipes/quickstart.yaml", ["depalletize.picks=400", "depalletize.unknown_share=0.25"])
    picks = shift_picks(recipe, registry, n_transfers=3)
    unknown = sum(not p.registered for p in picks) / len(picks)
    assert unknown == pytest.approx(0.25, abs=0.06)
    assert {p.transfer for p in picks} == {0, 1, 2}
    assert {p.name for p in picks if p.registered} == {o.name for o in registry.objects}


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("objects: []\n", "objects"),
        ("objects:\n  - {name: a, mass_kg: 1.0, acceleration_override: 1.5}\n", "objects.0.acceleration_override"),
        ("objects:\n  - {name: a, mass_kg: 1.0, acceleration_override: 0.5, colour: red}\n", "unknown key"),
    ],
)
def test_bad_registry_is_one_line(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "registry.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=fragment):
        load_registry(path)
    proc = evoplan("depalletize", "recipes/quickstart.yaml", "--registry", str(path), "--model", str(tmp_path))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "registry.yaml" in proc.stderr


def test_a_shear_budget_model_times_the_unknown_picks_and_the_oracle_is_the_plants_limit(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """With a ``shear-budget`` model on the FMU plant, unknown picks run its budget plan and the oracle
    strategy is the compliant cup's limit (``oracle-compliant``); the FMU keeps every pick on the gripper."""
    root = tmp_path_factory.mktemp("budget-shift")
    fmu = build_fmu("fmus/suction_gripper", root / "suction_gripper.fmu")
    small = [f"plant.fmu={fmu}", "train.episodes=8", "train.learning_starts=4", "planning.queries=2"]
    sets = [a for s in small for a in ("--set", s)]
    train = evoplan("train", "recipes/robust-quick.yaml", *sets, "--out", str(root / "run"))
    assert train.returncode == 0, train.stderr
    shift_sets = [*sets, "--set", "depalletize.picks=4", "--set", "depalletize.transfers=1"]
    shift_sets += ["--set", "depalletize.unknown_share=1.0"]
    args = ["--registry", "recipes/registry.yaml", "--model", str(root / "run"), "--out", str(root / "shift")]
    proc = evoplan("depalletize", "recipes/robust-quick.yaml", *shift_sets, *args)
    assert proc.returncode == 0, proc.stderr
    picks = pd.read_parquet(root / "shift" / "shift.parquet")
    assert set(picks[picks.strategy == "registry+learned"].timing) == {"shear-budget"}
    assert set(picks[picks.strategy == "oracle"].timing) == {"oracle-compliant"}
    assert not picks[picks.strategy == "oracle"].dropped.any()
    # the same model's shift on the rigid strut (depalletize.plant): the oracle is the rigid one, and the
    # worst-case picks' peaks are the rigid strut's, re-checked from their trajectories at 1 kHz
    rigid_sets = [*shift_sets, "--set", "depalletize.plant.kind=pinocchio"]
    args[-1] = str(root / "rigid")
    proc = evoplan("depalletize", "recipes/robust-quick.yaml", *rigid_sets, *args)
    assert proc.returncode == 0, proc.stderr
    rigid = pd.read_parquet(root / "rigid" / "shift.parquet")
    assert set(rigid[rigid.strategy == "registry+learned"].timing) == {"shear-budget"}
    assert set(rigid[rigid.strategy == "oracle"].timing) == {"oracle"}
    cell = Cell.from_recipe(load_recipe("recipes/robust-quick.yaml", rigid_sets[1::2]))
    assert cell.shift_plant.kind == "pinocchio"
    heaviest = heaviest_object(cell.recipe, load_registry("recipes/registry.yaml"))
    (transfer,) = shift_transfers(cell, cell.strut_plant(cell.shift_plant), heaviest, root / "run")
    for pick in rigid[rigid.strategy == "worst-case"].itertuples():
        expected = dense_peak(cell, transfer.worst_case.trajectory, Payload(pick.mass_kg))
        assert max(pick.peak_fx_n, pick.peak_fy_n) == pytest.approx(expected, abs=0.05)
