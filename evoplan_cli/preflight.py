"""Checks before any work: the whole recipe, every file it names and every command-line input.

Each command calls one of these at its top, so that bad input is one
:class:`~evoplan_cli.errors.InputError` line (exit 2) before the first stage runs, not a traceback or
an error after minutes of planning and training:

- :func:`preflight`: a loaded recipe against everything a run reads: the plant YAML, its URDF and
  meshes, the payload definition, the planning box and the level-tool set, the FMU plants and their
  mapping, the evaluation meander (reachable by IK), every mass against the payload definition; and,
  where the command has them, the trained model, the registry, the ``--mass`` values and ``--out``;
- :func:`check_output_folder`: an output folder that is not a file and can be created and written;
- :func:`check_sweep`: every run of a sweep's grid, each loaded and checked.

They build the same objects the stages build (a :class:`~evoplan_cli.planning.pool.TransferPlanner`,
the meander's waypoints) and throw them away: a check cannot drift from what the stage needs.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from evoplan_cli.errors import InputError
from evoplan_cli.recipe import PlantSection, Recipe, load_recipe

if TYPE_CHECKING:
    from evoplan_cli.plant import Plant
    from evoplan_cli.plant.config import PayloadConfig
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


def check_mass(where: str, mass_kg: float, payload: PayloadConfig) -> None:
    """A mass (kg) within the payload definition's ``mass_range_kg``."""
    low, high = payload.mass_range_kg
    if not math.isfinite(mass_kg) or not low <= mass_kg <= high:
        raise InputError(
            f"{where}: must be within the payload's mass range {low:g}-{high:g} kg ({payload.source}), got {mass_kg:g}"
        )


def check_com_offset(where: str, offset_m: Sequence[float], payload: PayloadConfig) -> None:
    """A centre-of-mass offset (m, sensor frame, from the object's centre) inside the object: a mass
    centre lies within its body, here the payload's cylinder (radius in x-y, half the height in z)."""
    x, y, z = offset_m
    radius, half_height = 0.5 * payload.object.diameter_m, 0.5 * payload.object.height_m
    if not all(math.isfinite(c) for c in offset_m) or math.hypot(x, y) > radius + 1e-12 or abs(z) > half_height + 1e-12:
        raise InputError(
            f"{where}: must lie inside the object (|(x, y)| <= {radius:g} m, |z| <= {half_height:g} m, "
            f"{payload.source}), got [{x:g}, {y:g}, {z:g}]"
        )


def check_wrench_state(
    plant: Plant,
    mass_kg: float,
    com_offset_m: Sequence[float],
    q: Sequence[float],
    v: Sequence[float],
    a: Sequence[float],
) -> None:
    """The state ``plant wrench`` evaluates: a payload the plant's payload definition allows (``--mass``,
    ``--com``), joint angles (rad) within the position limits, velocities (rad/s) and accelerations
    (rad/s^2) within the plant's limits (``--q``, ``--v``, ``--a``)."""
    check_mass("--mass", mass_kg, plant.payload_config)
    check_com_offset("--com", com_offset_m, plant.payload_config)
    rows = (
        ("--q", q, plant.lower, plant.upper, "rad"),
        ("--v", v, -plant.velocity_limit, plant.velocity_limit, "rad/s"),
        ("--a", a, -plant.acceleration_limit, plant.acceleration_limit, "rad/s^2"),
    )
    for option, values, lower, upper, unit in rows:
        for name, value, lo, hi in zip(plant.joint_names, values, lower, upper):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise InputError(
                    f"{option}: {name} must be within [{lo:g}, {hi:g}] {unit} ({plant.config.source}), got {value:g}"
                )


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
    recipe: Recipe,
    *,
    out: str | Path | None = None,
    evaluation_path: bool = False,
    model_dir: str | Path | None = None,
    registry_file: str | Path | None = None,
    masses_kg: Sequence[float] = (),
    builds_fmus: bool = False,
) -> None:
    """Check ``recipe`` and a command's other inputs against everything the command will read.

    ``evaluation_path``: the command runs the evaluation meander (``eval``, ``run``, ``simulate``);
    ``model_dir``: a run folder whose ``model.pt`` the command loads; ``registry_file``: the
    registry of a depalletizing cell (its masses within the payload's); ``masses_kg``: the ``--mass`` values;
    ``builds_fmus``: the command builds stale FMUs from their source folders first (``run``).
    """
    from evoplan_cli.planning.ik import IKError
    from evoplan_cli.planning.meander import meander_waypoints
    from evoplan_cli.planning.pool import TransferPlanner

    if out is not None:
        check_output_folder(out)
    planner = TransferPlanner(recipe)  # plant, URDF, meshes, payload, planning box, level-tool set, scene
    payload = planner.plant.payload_config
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
    for key, section in (("plant", recipe.plant), ("eval.plant", recipe.eval.plant)):
        if section is not None and section.kind == "fmu":
            _check_fmu_plant(recipe, section, key, builds_fmus)
    if evaluation_path:
        if recipe.evaluation_path is None:
            raise InputError(f"{recipe.source}: evaluation_path: the recipe defines no evaluation path")
        try:
            meander_waypoints(planner.plant, recipe.evaluation_path)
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
        recipe = load_recipe(recipe_path, spec.overrides())
        if spec.settings not in checked:
            preflight(recipe, evaluation_path=True)
            checked.add(spec.settings)
