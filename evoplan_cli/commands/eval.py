"""`evoplan eval`: evaluate a trained policy on the meander (paper IV), or the weights study (paper V)."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.pipeline import evaluate
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.recipe import load_recipe

MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def default_out(model_dir: Path) -> Path:
    """``MODEL/eval``."""
    return Path(model_dir) / "eval"


def parse_models(values: Sequence[str]) -> tuple[Path, dict[str, Path]]:
    """The ``--model`` values: one ``RUN`` (or ``proposed=RUN``), the method ``proposed``, and any
    ``NAME=RUN``, each a method of that name beside it. A value that is an existing folder is a ``RUN``
    whatever it contains (a sweep's run folder, ``runs/seed=0,...``, has a ``=`` in its name)."""
    proposed: list[Path] = []
    named: dict[str, Path] = {}
    for value in values:
        name, sep, folder = value.partition("=")
        if not sep or Path(value).is_dir():
            proposed.append(Path(value))
            continue
        if name == "proposed":
            proposed.append(Path(folder))
            continue
        if not MODEL_NAME.fullmatch(name) or not folder:
            raise InputError(f"--model {value}: expected RUN or NAME=RUN (NAME: letters, digits, _ . -)")
        if name in named:
            raise InputError(f"--model {value}: the name '{name}' is given twice")
        named[name] = Path(folder)
    if len(proposed) != 1:
        raise InputError(
            f"--model: give the model evaluated as 'proposed' exactly once as --model RUN (got {len(proposed)})"
        )
    return proposed[0], named


def run(recipe_path: str, overrides: list[str], models: Sequence[str], out: Path | None) -> tuple[dict, str]:
    model_dir, named = parse_models(models)
    recipe = load_recipe(recipe_path, overrides)
    folder = Path(out) if out is not None else default_out(model_dir)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder, evaluation_path=True, model_dir=model_dir)
        for other in named.values():
            LearnedPolicy.load(other)
        result, text = evaluate(cell, model_dir, folder, named)
    return result, f"{text}\nwrote {result['out']}"
