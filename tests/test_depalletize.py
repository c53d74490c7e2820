"""`evoplan depalletize`: a shift of mixed picks; its totals are the sums over its picks."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from evoplan_run import evoplan

from evoplan_cli.depalletize.registry import load_registry
from evoplan_cli.depalletize.shift import STRATEGIES, shift_picks
from evoplan_cli.errors import InputError
from evoplan_cli.recipe import load_recipe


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
    mixed = picks[picks.strategy == "registry+proposed"]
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
