"""Recipe keys documented at the source: `evoplan recipe keys` is generated from the models, and every
number of every input model is a finite, non-boolean number (issue 16 item 6, issue 15 item 8)."""

from __future__ import annotations

import json
import re
import typing
from pathlib import Path

import pytest
from evoplan_run import evoplan_main
from pydantic import BaseModel

from evoplan_cli.depalletize.registry import Registry
from evoplan_cli.inputs import NotBoolean
from evoplan_cli.plant.config import PayloadConfig, PlantConfig
from evoplan_cli.recipe import Recipe, load_recipe
from evoplan_cli.recipe_keys import SECTION, recipe_keys, unit_of

REPO = Path(__file__).resolve().parent.parent


def _models(model: type[BaseModel]) -> typing.Iterator[type[BaseModel]]:
    yield model
    for field in model.model_fields.values():
        for arg in _leaves(field.annotation):
            if isinstance(arg, type) and issubclass(arg, BaseModel):
                yield from _models(arg)


def _leaves(annotation: typing.Any) -> typing.Iterator[typing.Any]:
    yield annotation
    for arg in typing.get_args(annotation):
        yield from _leaves(arg)


def _loose_numbers(annotation: typing.Any, metadata: tuple = ()) -> list[str]:
    """Plain ``float``/``int`` inside ``annotation`` (they take booleans); those with the NotBoolean rule are fine."""
    if typing.get_origin(annotation) is typing.Annotated:
        inner, *extra = typing.get_args(annotation)
        return _loose_numbers(inner, (*metadata, *extra))
    if annotation in (float, int):
        return [] if any(isinstance(m, NotBoolean) for m in metadata) else [annotation.__name__]
    return [name for arg in typing.get_args(annotation) for name in _loose_numbers(arg)]


@pytest.mark.parametrize("root", [Recipe, PlantConfig, PayloadConfig, Registry])
def test_every_number_of_every_input_model_is_strict_and_finite(root: type[BaseModel]) -> None:
    for model in _models(root):
        assert model.model_config.get("allow_inf_nan") is False, model.__name__
        for name, field in model.model_fields.items():
            loose = _loose_numbers(field.annotation, tuple(field.metadata))
            assert not loose, f"{model.__name__}.{name}: plain {loose} accepts booleans; use inputs.Real/Integer"


def test_every_key_has_a_docstring_and_its_unit() -> None:
    keys = recipe_keys()
    assert len(keys) > 120
    for key in keys:
        assert len(key.doc) > 8, f"{key.path}: no docstring"
        if key.unit:
            assert re.search(rf"(?<![\w/^]){re.escape(key.unit)}(?![\w/^])", key.doc), f"{key.path}: no {key.unit}"
    assert {k.path: k.unit for k in keys if k.path.startswith("evaluation_path.")} == {
        "evaluation_path.points_xy_m": "m",
        "evaluation_path.height_m": "m",
        "evaluation_path.yaw_rad": "rad",
        "evaluation_path.velocity_limit_rad_s": "rad/s",
        "evaluation_path.acceleration_limit_rad_s2": "rad/s^2",
    }
    assert unit_of("n_step") == "" and unit_of("violation_n") == "N" and unit_of("time_limit_s") == "s"


def test_the_listing_is_what_the_loader_accepts(tmp_path: Path) -> None:
    """Each key of a section that may be given alone, set to its listed default, loads and reads back."""
    empty = tmp_path / "empty.yaml"
    empty.write_text("{}\n")
    keys = recipe_keys()
    optional = [k.path for k in keys if k.type.endswith("or null") and k.default is None and "section" in k.type]
    needs_all = {k.path.rpartition(".")[0] for k in keys if k.required}  # sections with required keys
    checked = 0
    for key in keys:
        section = key.path.rpartition(".")[0]
        if key.default == SECTION or section in needs_all or any(key.path.startswith(f"{o}.") for o in optional):
            continue
        recipe = load_recipe(empty, [f"{key.path}={json.dumps(key.default)}"])
        value = recipe.model_dump(mode="json")
        for part in key.path.split("."):
            value = value[part]
        assert value == key.default, key.path
        checked += 1
    assert checked > 80
    assert "train.lr" in {k.path for k in keys} and "scene.start.spread_m" in {k.path for k in keys}


def test_recipe_keys_command_text_json_and_sections() -> None:
    code, out, err = evoplan_main("recipe", "keys", "train", "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert all(r["path"] == "train" or r["path"].startswith("train.") for r in rows)
    lr = next(r for r in rows if r["path"] == "train.lr")
    assert lr == {
        "path": "train.lr",
        "type": "number > 0",
        "default": 0.001,
        "unit": "",
        "doc": "Adam learning rate.",
        "required": False,
    }
    masses = next(r for r in rows if r["path"] == "train.mass_range_kg")
    assert masses["type"] == "[number, number] 0 <= low <= high (kg)" and masses["unit"] == "kg"
    code, out, _ = evoplan_main("recipe", "keys")
    assert code == 0 and "scene.obstacle_height_m: [number, number] 0 <= low <= high (m) = [0.0, 1.0]  [m]" in out
    code, _, err = evoplan_main("recipe", "keys", "trian")
    assert code == 2 and err.count("\n") == 1 and "no recipe key 'trian'" in err


@pytest.mark.parametrize("name", ["quickstart", "paper-ur5"])
def test_recipe_check_passes_the_shipped_recipes(name: str) -> None:
    code, out, err = evoplan_main("recipe", "check", name)
    assert code == 0 and out.strip().endswith(f"{name}.yaml: ok"), err


def test_recipe_check_names_the_first_problem() -> None:
    code, _, err = evoplan_main("recipe", "check", "quickstart", "--set", "train.gamma=.nan")
    assert code == 2 and err.strip().endswith("quickstart.yaml: train.gamma: must be a finite number, got nan")
