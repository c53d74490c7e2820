"""Checks before any work: the whole recipe, every file it names and every command-line input.

Each command calls one of these at its top, so that bad input is one
:class:`~evoplan_cli.errors.InputError` line (exit 2) before the first stage runs, not a traceback or
an error after minutes of planning and training:

- :func:`preflight`: a cell built from a recipe against everything a run reads: the plant YAML, its
  URDF and meshes, the payload definition, the planning box and the level-tool set (the cell's
  planner), the FMU plants and their mapping, the evaluation meander (reachable by IK), every mass
  against the payload definition; and, where the command has them, the trained model, the registry,
  the ``--mass`` values and ``--out``;
- :func:`check_output_folder`: an output folder that is not a file and can be created and written;
  :func:`claim_output` checks it and gives its exclusive lock, held for the whole command;
- :func:`check_sweep`: every run of a sweep's grid, each loaded and checked.

They build the objects the stages use (the cell's planner and meander, cached on the cell): a check
cannot drift from what the stage needs.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.data import FolderLock
from evoplan_cli.errors import InputError
from evoplan_cli.plant.checks import check_com_offset, check_mass
from evoplan_cli.recipe import PlantSection, Recipe, load_recipe
from evoplan_cli.sweep.grid import RunSpec


def check_output_folder(path: str | Path, option: str = "--out") -> None:
    """``path`` is, or can become, a folder this process writes into (nothing is left behind)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option}: {path}: is a file, not a folder")
    existing = path
    while not existing.exists():
        if existing.is_symlink():
            raise InputError(f"{option}: {path}: {existing} is a broken symbolic link")
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option}: {path}: {existing} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as e:
        raise InputError(f"{option}: {path}: cannot write in {existing} ({e.strerror or type(e).__name__})") from None


def claim_output(path: str | Path, option: str = "--out") -> FolderLock:
    """``path`` checked as an output folder, and its exclusive lock (a context manager), to hold for the
    whole command: a second command on the folder is refused at once, naming this one."""
    check_output_folder(path, option)
    return FolderLock(path)


def _check_fmu_plant(recipe: Recipe, section: PlantSection, key: str, builds_fmus: bool) -> None:
    """An FMU plant opens and its mapping resolves (or, with ``builds_fmus``, its source folder will build it)."""
    from evoplan_cli.fmu.archive import open_fmu
    from evoplan_cli.fmu.build import stale
    from evoplan_cli.fmu.plant import resolve_channels

    fmu = Path(section.fmu)  # type: ignore[arg-type]
    source = fmu.with_suffix("")
    if builds_fmus and (source / "modelDescription.xml").is_file() and stale(fmu, source):
        return  # `evoplan run` builds it first and checks it then
    try:
        resolve_channels(open_fmu(fmu), section.mapping, section.parameters)
    except InputError as e:
        raise InputError(f"{recipe.source}: {key}: {e}") from None


def preflight(
    cell: Cell,
    *,
    out: str | Path | None = None,
    evaluation_path: bool = False,
    model_dir: str | Path | None = None,
    registry_file: str | Path | None = None,
    masses_kg: Sequence[float] = (),
    builds_fmus: bool = False,
) -> None:
    """Check ``cell`` (its recipe) and a command's other inputs against everything the command will read.

    ``evaluation_path``: the command runs the evaluation meander (``eval``, ``run``, ``simulate``);
    ``model_dir``: a run folder whose ``model.pt`` the command loads; ``registry_file``: the
    registry of a depalletizing cell (its masses within the payload's); ``masses_kg``: the ``--mass`` values;
    ``builds_fmus``: the command builds stale FMUs from their source folders first (``run``).
    """
    from evoplan_cli.planning.ik import IKError

    recipe = cell.recipe
    if out is not None:
        check_output_folder(out)
    cell.planner
    payload = cell.plant.payload_config
    masses = {
        "train.mass_range_kg": recipe.train.mass_range_kg,
        "eval.mass_range_kg": recipe.eval.mass_range_kg,
        "eval.case_mass_kg": [recipe.eval.case_mass_kg],
        "eval.weights.masses_kg": recipe.eval.weights.masses_kg if recipe.eval.weights is not None else [],
        "depalletize.unknown_mass_range_kg": recipe.depalletize.unknown_mass_range_kg,
    }
    for key, values in masses.items():
        for mass in values:
            check_mass(f"{recipe.source}: {key}", mass, payload)
    for mass in masses_kg:
        check_mass("--mass", mass, payload)
    check_com_offset(f"{recipe.source}: train.com_offset_max_m", recipe.train.com_offset_max_m, payload)
    sections = (
        ("plant", recipe.plant),
        ("eval.plant", recipe.eval.plant),
        ("depalletize.plant", recipe.depalletize.plant),
    )
    for key, section in sections:
        if section is not None and section.kind == "fmu":
            _check_fmu_plant(recipe, section, key, builds_fmus)
    if evaluation_path:
        if recipe.evaluation_path is None:
            raise InputError(f"{recipe.source}: evaluation_path: the recipe defines no evaluation path")
        try:
            cell.meander
        except IKError as e:
            raise InputError(f"{recipe.source}: evaluation_path: {e}") from None
    if registry_file is not None:
        from evoplan_cli.depalletize.registry import load_registry

        for i, obj in enumerate(load_registry(registry_file).objects):
            check_mass(f"{registry_file}: objects.{i}.mass_kg", obj.mass_kg, payload)
            check_com_offset(f"{registry_file}: objects.{i}.com_offset_m", obj.com_offset_m, payload)
    if model_dir is not None:
        from evoplan_cli.learning.policy import LearnedPolicy

        LearnedPolicy.load(model_dir)


def check_sweep(recipe_path: str | Path, specs: Sequence[RunSpec], out: str | Path | None = None) -> None:
    """Every run of a sweep (:class:`~evoplan_cli.sweep.grid.RunSpec`) loads and passes :func:`preflight`
    (once per combination of settings: the seeds change nothing the checks read)."""
    if out is not None:
        check_output_folder(out)
    checked: set[tuple] = set()
    for spec in specs:
        if spec.settings not in checked:
            preflight(Cell.from_recipe(load_recipe(recipe_path, spec.overrides())), evaluation_path=True)
            checked.add(spec.settings)
