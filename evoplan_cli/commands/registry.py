"""`evoplan registry tune`: tune every registered object's acceleration override on the cell's shift
transfers (:mod:`evoplan_cli.depalletize.tune`) and write the tuned registry file."""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import check_output_folder, preflight
from evoplan_cli.data import atomic_write
from evoplan_cli.depalletize.registry import load_registry
from evoplan_cli.depalletize.tune import OVERRIDE_STEP, tune_registry
from evoplan_cli.errors import InputError
from evoplan_cli.recipe import load_recipe


class _Dumper(yaml.SafeDumper):
    """YAML with vectors (lists of numbers) on one line: ``com_offset_m: [0.0, 0.01, 0.0]``."""


def _sequence(dumper: yaml.SafeDumper, value: list) -> yaml.Node:
    flow = all(isinstance(x, (int, float)) for x in value)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", value, flow_style=flow)


_Dumper.add_representer(list, _sequence)


def default_out(registry_file: Path) -> Path:
    """``REGISTRY`` with the suffix ``.tuned.yaml`` (``registry.yaml`` -> ``registry.tuned.yaml``)."""
    return registry_file.with_suffix(".tuned.yaml")


def run(
    recipe_path: str, overrides: list[str], registry_file: Path, model_dir: Path | None, out: Path | None
) -> tuple[dict, str]:
    recipe, registry = load_recipe(recipe_path, overrides), load_registry(registry_file)
    target = Path(out) if out is not None else default_out(Path(registry_file))
    if target.is_dir():
        raise InputError(f"--out: {target}: is a folder, not a file")
    check_output_folder(target.parent)
    if model_dir is not None and not Path(model_dir).is_dir():
        raise InputError(f"--model: {model_dir}: no such folder")
    cell = Cell.from_recipe(recipe)
    preflight(cell, registry_file=registry_file)
    tuned_registry, tuned, transfers = tune_registry(cell, registry, model_dir)
    command = ["evoplan", "registry", "tune", recipe_path, "--registry", str(registry_file)]
    command += [f"--set={o}" for o in overrides] + (["--model", str(model_dir)] if model_dir is not None else [])
    header = (
        "# Objects of the depalletizing cell whose weight is known (paper Fig. 1: the database of registered objects).\n"
        f"# acceleration_override: tuned on the shift's {len(transfers)} held-out RRT transfers by\n"
        f"#   {shlex.join(command)}\n"
        "# the slowest uniform override any of them needs (speed-adjust bisection), rounded down to "
        f"{OVERRIDE_STEP:g}\n# and re-checked at the executor's rate on every transfer.\n"
    )
    body = yaml.dump(tuned_registry.model_dump(mode="json", exclude_defaults=True), Dumper=_Dumper, sort_keys=False)
    text = (header + body).encode()
    atomic_write(target, lambda file: file.write(text))
    result = {
        "out": str(target),
        "transfers": transfers,
        "objects": [t.__dict__ for t in tuned],
    }
    lines = [f"{'object':<20}{'mass kg':>8}{'before':>8}{'tuned':>8}  slowest transfer  peak N"]
    lines += [
        f"{t.name:<20}{t.mass_kg:>8.2f}{t.previous:>8.3f}{t.override:>8.3f}  {t.slowest_transfer:<16}  {t.peak_shear_n:.2f}"
        for t in tuned
    ]
    lines.append(f"tuned on {len(transfers)} held-out transfers; wrote {target}")
    return result, "\n".join(lines)
