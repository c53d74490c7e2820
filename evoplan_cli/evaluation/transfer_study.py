"""Paper Section V: the policy learned in simulation, run on "the real machine" with weights on the tool.

The recipe's ``eval.weights`` fixes the study: the evaluation meander at each mass of ``masses_kg``
(the paper's 1.25 kg plus 0.5 kg weights, up to 5.0 kg), ``repeats`` runs per mass with different
sensor-noise seeds, ``methods`` (``original``, the learned method of the model: ``proposed`` or
``shear-budget``, and any others). Every run is made on each plant of the study, with the same mass and seed:

- ``simulator``: the recipe's ``plant``, the one the policy was trained on (paper-rv7fl.yaml: the rigid
  Pinocchio strut), where it differs from ``eval.plant``;
- ``machine``: ``eval.plant``, standing in for the paper's real RV-7FL (the vendor FMU: compliant
  suction cup, F/T sensor dynamics, seal failure).

Per plant and mass (:class:`WeightRow`, the table of paper Fig. 11): the force reduction of the learned
method L against ``original``, 100 (1 - mean peak |F| L / mean peak |F| original) for F_x and F_y
(peaks of the physical strut shear over all runs, a dropped run's up to its drop), and the time
increase, 100 (T L / T original - 1) with T the mean transport time of the completed runs (the
original's planned duration when every original run dropped). The gap between the plants
is the same figures side by side. Writes into the output folder (default ``MODEL/eval``):
``episodes.parquet`` (:data:`STUDY_EPISODES_SCHEMA`, both plants), ``ticks.parquet``,
``transfer_study.json`` (:class:`TransferStudy`) and ``meta/info.json``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.runner import (
    EVAL_EPISODES_SCHEMA,
    Run,
    Trial,
    check_model,
    run_episodes,
    shifted,
    write_evaluation,
)
from evoplan_cli.evaluation.schema import MethodStats, Number, Schema, method_stats, number, read_contract
from evoplan_cli.recipe import LEARNED_METHODS, PlantSection, Recipe, WeightsSection

SCHEMA_VERSION = 2  # 2: the compared learned method (``learned``, ``learned_drops``)
STUDY_FILE = "transfer_study.json"
HEAVY_FROM_KG = 2.25  # paper V-B: the two methods differ "when the weight ... is 2.25 kg or more"
LIGHT_UP_TO_KG = 2.0  # paper V-B: "2.0 kg or less", time increase "5 % or less"

STUDY_EPISODES_SCHEMA = pa.schema(
    [
        *(f for f in EVAL_EPISODES_SCHEMA if f.name != "plant"),  # the study names its plants by role:
        ("plant", pa.string()),  # "simulator" (the training plant) or "machine" (eval.plant)
        ("repeat", pa.int64()),  # run number at this mass, 0 .. repeats - 1
        ("n_weights", pa.float64()),  # (mass - lightest mass) / weight_kg: the paper's "number of weights"
    ]
)


class PlantInfo(Schema):
    kind: str
    fmu: str | None
    parameters: dict[str, float]


class MassStats(Schema):
    """One method at one mass over its runs: times of the completed runs, peaks over all runs (N)."""

    mass_kg: float
    n_weights: float
    runs: int
    completed: int
    mean_time_s: Number
    mean_peak_fx_n: float
    mean_peak_fy_n: float
    max_peak_fx_n: float
    max_peak_fy_n: float
    violations: int  # violating waypoints, summed over the runs
    violating_runs: int
    drops: int


class WeightRow(Schema):
    """Paper Fig. 11 at one mass: the learned method against ``original`` (percentages, see the module docstring)."""

    mass_kg: float
    n_weights: float
    force_reduction_x_pct: Number
    force_reduction_y_pct: Number
    time_increase_pct: Number
    original_time_s: float  # the reference time of the increase
    original_drops: int
    learned_drops: int


class PlantStudy(Schema):
    plant: PlantInfo
    methods: dict[str, MethodStats]  # over every run of the plant
    by_mass: dict[str, list[MassStats]]
    table: list[WeightRow]


class Comparison(Schema):
    """One figure of the paper's Section V-B, measured on each plant."""

    id: str
    quantity: str
    paper: str
    masses_kg: list[float]
    measured: dict[str, Number]


class TransferStudy(Schema):
    schema_version: int
    robot: str
    path: str
    recipe: str
    model: str
    planned_time_s: float
    violation_n: float
    drop_n: float
    masses_kg: list[float]
    repeats: int
    weight_kg: float
    learned: str  # the learned method compared with ``original`` (``proposed`` or ``shear-budget``)
    methods: dict[str, MethodStats]  # = plants[last].methods: what `evoplan sweep` collects
    plants: dict[str, PlantStudy]
    comparisons: list[Comparison]


def weights_section(recipe: Recipe) -> WeightsSection:
    if recipe.eval.weights is None:
        raise InputError(f"{recipe.source}: eval.weights: not set (the recipe defines no weights study)")
    return recipe.eval.weights


def learned_method(weights: WeightsSection) -> str:
    """The learned method of the study (the recipe lists exactly one)."""
    return next(m for m in weights.methods if m in LEARNED_METHODS)


def study_plants(cell: Cell) -> dict[str, PlantSection]:
    """The plants of the study by role: the training plant if it differs from the evaluation plant, then
    the evaluation plant."""
    plants = {"simulator": cell.recipe.plant} if cell.evaluation_plant != cell.recipe.plant else {}
    return plants | {"machine": cell.evaluation_plant}


def weight_trials(recipe: Recipe) -> list[Trial]:
    """``repeats`` trials per mass, mass-major; each its own sensor-noise seed (from ``eval.seed``)."""
    weights = weights_section(recipe)
    rng = np.random.default_rng(recipe.seed if recipe.eval.seed is None else recipe.eval.seed)
    seeds = rng.integers(0, 2**31 - 1, size=len(weights.masses_kg) * weights.repeats)
    masses = np.repeat(weights.masses_kg, weights.repeats)
    return [Trial(i, float(m), int(s)) for i, (m, s) in enumerate(zip(masses, seeds))]


def n_weights(mass_kg: float | np.ndarray, weights: WeightsSection) -> float | np.ndarray:
    """The paper's number of weights of a mass: (mass - lightest) / weight."""
    return (mass_kg - weights.masses_kg[0]) / weights.weight_kg


def run_plants(cell: Cell, model_dir: Path) -> tuple[list[dict], pa.Table]:
    """Every method on every trial on every plant of the study: (episode rows, ticks), plant-major."""
    weights = weights_section(cell.recipe)
    trials, methods = weight_trials(cell.recipe), tuple(weights.methods)
    rows, ticks = [], []
    for p, (role, section) in enumerate(study_plants(cell).items()):
        offset = p * len(methods) * len(trials)
        plant_rows, plant_ticks = run_episodes(cell, model_dir, methods, [Run(t) for t in trials], section, reach=False)
        plant_rows, plant_ticks = shifted(plant_rows, plant_ticks, offset, plant=role)
        rows += [
            row | {"repeat": row["trial"] % weights.repeats, "n_weights": float(n_weights(row["mass_kg"], weights))}
            for row in plant_rows
        ]
        ticks.append(plant_ticks)
    return rows, pa.concat_tables(ticks)


def mass_stats(runs: pd.DataFrame) -> MassStats:
    done = runs[~runs.dropped]
    return MassStats(
        mass_kg=float(runs.mass_kg.iloc[0]),
        n_weights=float(runs.n_weights.iloc[0]),
        runs=len(runs),
        completed=len(done),
        mean_time_s=number(done.executed_time_s.mean()),
        mean_peak_fx_n=float(runs.peak_fx_n.mean()),
        mean_peak_fy_n=float(runs.peak_fy_n.mean()),
        max_peak_fx_n=float(runs.peak_fx_n.max()),
        max_peak_fy_n=float(runs.peak_fy_n.max()),
        violations=int(runs.violations.sum()),
        violating_runs=int((runs.violations > 0).sum()),
        drops=int(runs.dropped.sum()),
    )


def reduction_pct(learned: float, original: float) -> Number:
    """How much lower ``learned`` is than ``original``, %."""
    return number(100.0 * (1.0 - learned / original)) if original > 0 else None


def weight_row(original: MassStats, learned: MassStats, planned_time_s: float) -> WeightRow:
    reference = original.mean_time_s if original.mean_time_s is not None else planned_time_s
    increase = None if learned.mean_time_s is None else 100.0 * (learned.mean_time_s / reference - 1.0)
    return WeightRow(
        mass_kg=original.mass_kg,
        n_weights=original.n_weights,
        force_reduction_x_pct=reduction_pct(learned.mean_peak_fx_n, original.mean_peak_fx_n),
        force_reduction_y_pct=reduction_pct(learned.mean_peak_fy_n, original.mean_peak_fy_n),
        time_increase_pct=number(increase),
        original_time_s=reference,
        original_drops=original.drops,
        learned_drops=learned.drops,
    )


def plant_study(episodes: pd.DataFrame, section: PlantSection, planned_time_s: float, learned: str) -> PlantStudy:
    """The figures of one plant's episodes, ``learned`` against ``original``."""
    by_mass = {
        method: [mass_stats(runs) for _, runs in group.groupby("mass_kg")]
        for method, group in episodes.groupby("method", sort=False)
    }
    info = PlantInfo(
        kind=section.kind, fmu=None if section.fmu is None else str(section.fmu), parameters=dict(section.parameters)
    )
    return PlantStudy(
        plant=info,
        methods={m: method_stats(group) for m, group in episodes.groupby("method", sort=False)},
        by_mass=by_mass,
        table=[weight_row(o, p, planned_time_s) for o, p in zip(by_mass["original"], by_mass[learned])],
    )


def _over(rows: list[WeightRow], column: str, statistic: Callable[[list[float]], float]) -> Number:
    """``statistic`` of ``column`` over the rows that have a value."""
    values = [getattr(r, column) for r in rows if getattr(r, column) is not None]
    return number(float(statistic(values))) if values else None


def comparisons(plants: dict[str, PlantStudy]) -> list[Comparison]:
    """The paper's Section V-B figures (real RV-7FL) against each plant's table."""
    any_table = next(iter(plants.values())).table
    heavy = [r.mass_kg for r in any_table if r.mass_kg >= HEAVY_FROM_KG]
    light = [r.mass_kg for r in any_table if r.mass_kg <= LIGHT_UP_TO_KG]
    figures = [  # id, quantity, paper, masses, column, statistic
        (
            "force-x-heavy",
            f"largest force reduction on X at >= {HEAVY_FROM_KG:g} kg (%)",
            "up to 30 %",
            heavy,
            "force_reduction_x_pct",
            max,
        ),
        (
            "force-y-heavy",
            f"largest force reduction on Y at >= {HEAVY_FROM_KG:g} kg (%)",
            "(not stated)",
            heavy,
            "force_reduction_y_pct",
            max,
        ),
        (
            "time-heavy",
            f"mean time increase at >= {HEAVY_FROM_KG:g} kg (%)",
            "about 15 %",
            heavy,
            "time_increase_pct",
            np.mean,
        ),
        (
            "time-light",
            f"largest time increase at <= {LIGHT_UP_TO_KG:g} kg (%)",
            "at most 5 %",
            light,
            "time_increase_pct",
            max,
        ),
    ]
    return [
        Comparison(
            id=id_,
            quantity=quantity,
            paper=paper,
            masses_kg=masses,
            measured={
                role: _over([r for r in study.table if r.mass_kg in masses], column, statistic)
                for role, study in plants.items()
            },
        )
        for id_, quantity, paper, masses, column, statistic in figures
    ]


def summarize_study(episodes: pd.DataFrame, cell: Cell, model_dir: Path) -> dict:
    """``transfer_study.json`` from the rows of ``episodes.parquet``."""
    recipe = cell.recipe
    weights = weights_section(recipe)
    planned = float(episodes.planned_time_s.iloc[0])
    plants = {
        role: plant_study(episodes[episodes.plant == role], section, planned, learned_method(weights))
        for role, section in study_plants(cell).items()
    }
    study = TransferStudy(
        schema_version=SCHEMA_VERSION,
        robot=str(episodes.robot.iloc[0]),
        path=str(episodes.path.iloc[0]),
        recipe=str(recipe.source),
        model=str(model_dir),
        planned_time_s=planned,
        violation_n=recipe.limits.violation_n,
        drop_n=recipe.limits.drop_n,
        masses_kg=list(weights.masses_kg),
        repeats=weights.repeats,
        weight_kg=weights.weight_kg,
        learned=learned_method(weights),
        methods=list(plants.values())[-1].methods,
        plants=plants,
        comparisons=comparisons(plants),
    )
    return study.model_dump(mode="json")


def run_transfer_study(cell: Cell, model_dir: Path, folder: Path) -> dict:
    """Run the weights study on both plants and write the evaluation into ``folder``; returns
    ``transfer_study.json``'s content with ``out``."""
    recipe = cell.recipe
    weights = weights_section(recipe)
    model_dir, folder = Path(model_dir), Path(folder)
    cell.check_evaluation_plant()
    learned, trained = learned_method(weights), check_model(recipe, model_dir).method
    if trained != learned:
        raise InputError(
            f"--model {model_dir}: trained as '{trained}', but {recipe.source}: eval.weights.methods compares '{learned}'"
        )
    rows, ticks = run_plants(cell, model_dir)
    study = summarize_study(pd.DataFrame(rows), cell, model_dir)
    meta = {"model": str(model_dir), "methods": list(weights.methods), "plants": list(study["plants"])}
    write_evaluation(folder, recipe, rows, ticks, STUDY_EPISODES_SCHEMA, STUDY_FILE, study, **meta)
    return {**study, "out": str(folder)}


def read_study(folder: Path) -> dict:
    """``folder/transfer_study.json``, validated (one :class:`InputError` line for a bad or older file)."""
    return read_contract(folder / STUDY_FILE, TransferStudy, SCHEMA_VERSION)


def _pct(x: Number) -> str:
    return "–" if x is None else f"{x:+.1f} %"


def study_text(study: dict) -> str:
    """Terminal lines: per plant the Fig. 11 table, then the paper's figures beside the measured ones."""
    lines = [
        f"{study['robot']} on the {study['path']}, {len(study['masses_kg'])} masses x {study['repeats']} runs "
        f"(original timing {study['planned_time_s']:.3f} s):"
    ]
    for role, plant in study["plants"].items():
        lines.append(
            f"  {role} ({plant['plant']['kind']}): mass, force reduction X / Y, time increase, "
            f"drops original/{study['learned']}"
        )
        for r in plant["table"]:
            lines.append(
                f"    {r['mass_kg']:5.2f} kg  {_pct(r['force_reduction_x_pct']):>9} {_pct(r['force_reduction_y_pct']):>9}"
                f"  {_pct(r['time_increase_pct']):>9}  {r['original_drops']}/{r['learned_drops']}"
            )
    for c in study["comparisons"]:
        measured = ", ".join(f"{role} {_pct(v)}" for role, v in c["measured"].items())
        lines.append(f"  {c['quantity']}: paper {c['paper']}; {measured}")
    return "\n".join(lines)
