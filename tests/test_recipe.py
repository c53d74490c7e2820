"""Recipes: schema, overrides, and one-line errors naming the key (exit 2 from ``evoplan plan``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from evoplan_cli.baselines.methods import run_baseline
from evoplan_cli.cell import Cell
from evoplan_cli.cli import main
from evoplan_cli.data import read_meta
from evoplan_cli.errors import InputError
from evoplan_cli.plant import Payload
from evoplan_cli.recipe import load_recipe

RECIPES = Path(__file__).resolve().parent.parent / "recipes"


def run_cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:
    monkeypatch.setattr(sys, "argv", ["evoplan", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    out, err = capsys.readouterr()
    return exit_info.value.code, out, err


def recipe_file(tmp_path: Path, edit) -> Path:
    """A copy of quickstart.yaml with ``edit(data)`` applied."""
    data = yaml.safe_load((RECIPES / "quickstart.yaml").read_text())
    edit(data)
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("name", ["quickstart", "paper-ur5", "paper-rv7fl"])
def test_shipped_recipes_load_by_name_and_build_their_cell(name):
    recipe = load_recipe(RECIPES / f"{name}.yaml")
    assert load_recipe(name) == recipe  # a bare name is looked up in recipes/
    cell = Cell.from_recipe(recipe)
    assert cell.meander.original().duration > 0 and cell.plant.name == recipe.robot


def test_limit_overrides_change_what_the_executor_counts():
    """``--set limits.violation_n`` reaches the executor: the same 2 kg meander run violates at the waypoints
    whose segment's peak shear (recomputed from the ticks) exceeds the overridden limit, and at more of them
    under 5 N than under the default."""
    counts = {}
    for limit in (None, 5.0):
        recipe = load_recipe("quickstart", [] if limit is None else [f"limits.violation_n={limit}"])
        cell = Cell.from_recipe(recipe)
        episode = run_baseline(
            "original", cell.meander, cell.plant, cell.strut_plant(), Payload(2.0), cell.settings, cell.worst_case
        )
        shear = np.abs(episode.readings.force[:, :2]).max(axis=1)
        segment = np.searchsorted(episode.waypoint_times, episode.t, side="right") - 1
        peaks = np.array([shear[segment == k].max() for k in range(len(episode.segment_violated))])
        np.testing.assert_array_equal(episode.segment_violated, peaks > recipe.limits.violation_n)
        counts[limit] = int(episode.segment_violated.sum())
    assert counts[5.0] > counts[None]


def test_overrides_are_parsed_as_yaml():
    recipe = load_recipe("quickstart", ["planning.queries=3", "scene.obstacle_height_m=[0.2, 0.4]", "seed=9"])
    assert recipe.planning.queries == 3 and recipe.scene.obstacle_height_m == (0.2, 0.4) and recipe.seed == 9
    assert load_recipe("quickstart").planning.queries != 3  # the file itself is unchanged


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda d: d["planning"].update(bogus=1), "planning.bogus"),  # unknown key
        (lambda d: d.update(trian={}), "trian"),  # unknown section
        (lambda d: d["planning"].update(queries="many"), "planning.queries"),  # wrong type
        (lambda d: d["scene"].update(obstacle_height_m=[0.8, 0.2]), "scene.obstacle_height_m"),  # out of range
        (lambda d: d["timing"].update(velocity_scaling=1.5), "timing.velocity_scaling"),  # out of range
        (
            lambda d: d["scene"].update(pallet={"center_m": [0.4, 0.4, 0.1], "size_m": [0.4, 0.0, 0.1]}),
            "scene.pallet.size_m",
        ),
        (lambda d: d["planning"].update(planner="A*"), "planning.planner"),
        (lambda d: d["limits"].update(drop_n=10.0), "limits"),  # drop below violation
    ],
)
def test_bad_values_name_the_key(tmp_path, monkeypatch, capsys, edit, key):
    path = recipe_file(tmp_path, edit)
    with pytest.raises(InputError, match=rf"^{path}: {key}\b"):
        load_recipe(path)
    code, _, err = run_cli(monkeypatch, capsys, "plan", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    assert err.count("\n") == 1 and f"{path}: {key}" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "override, key",
    [
        ("planning.bogus=1", "planning.bogus"),
        ("planning.queries=0", "planning.queries"),
        ("seed.x=1", "seed"),
        ("planning", "--set planning"),
    ],
)
def test_bad_overrides_name_the_key(monkeypatch, capsys, override, key):
    code, _, err = run_cli(monkeypatch, capsys, "plan", "quickstart", "--set", override)
    assert code == 2 and err.count("\n") == 1 and key in err


def test_malformed_yaml_names_the_file_and_line(tmp_path, monkeypatch, capsys):
    path = tmp_path / "broken.yaml"
    path.write_text("seed: 1\nplanning: {queries: [1, 2\n")
    code, _, err = run_cli(monkeypatch, capsys, "plan", str(path))
    assert code == 2 and err.count("\n") == 1 and str(path) in err and "malformed YAML" in err


def test_missing_recipe_is_a_usage_error(tmp_path, monkeypatch, capsys):
    code, _, err = run_cli(monkeypatch, capsys, "plan", str(tmp_path / "none.yaml"))
    assert code == 2 and "no such file" in err


def test_seed_option_reaches_the_recipe_in_meta(tmp_path, monkeypatch, capsys):
    code, out, _ = run_cli(
        monkeypatch,
        capsys,
        "plan",
        "quickstart",
        "--out",
        str(tmp_path),
        "--seed",
        "7",
        "--set",
        "planning.queries=1",
        "--set",
        "scene.obstacle_height_m=[0.0, 0.0]",
    )
    assert code == 0 and "1 succeeded" in out
    meta = read_meta(tmp_path)
    assert meta["recipe"]["seed"] == 7 and meta["recipe"]["planning"]["queries"] == 1
    assert meta["schema_version"] >= 1
