"""The frozen benchmark suite (`evoplan suite build`): N RRT transfers x M masses, each case with its limit.

A suite folder, published whole (:func:`~evoplan_cli.data.publish`) with ``meta/manifest.json``, which
every reader checks (:func:`read_suite`: a changed, missing or unlisted file is one
:class:`~evoplan_cli.errors.InputError` line):

- ``transfers.parquet`` (:data:`TRANSFERS_SCHEMA`): ``transfer`` (0..N-1), ``name``, the obstacle
  height (m), the waypoints (rad) and their :func:`~evoplan_cli.planning.pool.waypoint_hash`;
- ``cases.parquet`` (:data:`CASES_SCHEMA`): ``case`` (0..N*M-1, transfer-major), its transfer, object
  mass (kg), centre-of-mass offset (m, sensor frame, from the object's centre), sensor-noise seed, and
  the limit: the rigid ``oracle``'s executed time, peak shear and drop on the recipe's ``plant`` and,
  where that plant is the FMU, ``oracle-compliant``'s (the compliant cup's limit); ``limit_time_s`` is
  the limit's time (NaN where the limit itself dropped);
- ``suite.json`` (:class:`SuiteInfo`): the format, the recipe as validated (JSON, so the suite needs no
  recipe file to be scored) and its SHA-256, the seeds, the counts, the mass range and bin width;
- ``meta/info.json`` as every dataset folder has it.

Transfers are the held-out stream of :meth:`~evoplan_cli.cell.Cell.heldout_transfers` in a namespace of
their own, :data:`SUITE_STREAM`, planned from ``--seed`` (default the recipe's): none is a training
pool's path (whose seeds derive from two words, the held-out ones from three) nor one of the
evaluation's held-out transfers (another namespace). A transfer on which gravity alone pushes the
heaviest payload past the limit is skipped (no timing can carry it). RRT runs under a time limit, so a
build on a loaded machine may plan other paths than one on an idle machine: that is what freezing is for.

Cases: one generator (``SeedSequence([seed, SUITE_STREAM, 1])``) draws, in case order, each mass
stratified (case j of a transfer uniformly in the j-th of M equal parts of the payload definition's
mass range), the centre-of-mass offset uniformly in a cylinder of ``com_fraction`` times the object's
radius and half height (so inside the object), and the noise seed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
from pydantic import ValidationError

from evoplan_cli import __version__
from evoplan_cli.cell import Cell, heldout_seed
from evoplan_cli.data import atomic_write, read_table, verify_manifest, write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.runner import EpisodeRunner, Run, Trial, carried_at_rest
from evoplan_cli.evaluation.schema import Schema
from evoplan_cli.inputs import read_text
from evoplan_cli.planning.pool import waypoint_hash
from evoplan_cli.plant import Payload
from evoplan_cli.progress import Progress
from evoplan_cli.recipe import Recipe
from evoplan_cli.suite.executor import map_transfers
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.transfer import Transfer

SUITE_STREAM = 0x73756974  # "suit": the seed-derivation namespace of the suite's transfers and cases
SUITE_FORMAT = "evoplan-suite/1"
SUITE_VERSION = 1  # of the folder's layout (suite.json ``version``)
SUITE_FILE, TRANSFERS_FILE, CASES_FILE = "suite.json", "transfers.parquet", "cases.parquet"
FILES = (SUITE_FILE, TRANSFERS_FILE, CASES_FILE)

TRANSFERS_SCHEMA = pa.schema(
    [
        ("transfer", pa.int64()),
        ("name", pa.string()),  # suite-<planning query>
        ("obstacle_height_m", pa.float64()),
        ("waypoint_hash", pa.string()),
        ("waypoints", pa.list_(pa.list_(pa.float64()))),  # (K, nq) rad
    ]
)
CASES_SCHEMA = pa.schema(
    [
        ("case", pa.int64()),
        ("transfer", pa.int64()),
        ("mass_kg", pa.float64()),
        ("com_offset_m", pa.list_(pa.float64())),  # (3,) m, sensor frame, from the object's centre
        ("seed", pa.int64()),  # sensor-noise seed
        ("oracle_time_s", pa.float64()),  # the rigid oracle executed on the recipe's plant
        ("oracle_peak_shear_n", pa.float64()),
        ("oracle_dropped", pa.bool_()),
        ("compliant_time_s", pa.float64()),  # oracle-compliant (NaN on the rigid strut)
        ("compliant_peak_shear_n", pa.float64()),
        ("compliant_dropped", pa.bool_()),
        ("limit_time_s", pa.float64()),  # the limit's time: oracle, or oracle-compliant on the FMU; NaN if it dropped
    ]
)


class SuiteInfo(Schema):
    """``suite.json``."""

    format: str
    version: int
    code_version: str
    recipe_source: str
    recipe_hash: str  # SHA-256 of ``recipe`` as sorted JSON
    recipe: dict
    seed: int
    planning_seed: int
    transfers: int
    masses: int
    cases: int
    refused_transfers: int  # planned paths skipped: gravity alone pushes the heaviest payload past the limit
    mass_range_kg: tuple[float, float]
    bin_width_kg: float
    com_fraction: float
    plant: str  # "pinocchio" or "fmu"
    limit: str  # "oracle" or "oracle-compliant"


@dataclass
class Suite:
    """A suite read back: its folder, ``suite.json``, the cell of its recipe, the transfers and the cases."""

    folder: Path
    info: SuiteInfo
    cell: Cell
    transfers: list[Transfer]
    cases: pd.DataFrame

    def trials(self, transfer: int) -> list[Trial]:
        """The cases on ``transfer`` as evaluation trials (index = case number)."""
        rows = self.cases[self.cases.transfer == transfer]
        return [case_trial(row) for row in rows.itertuples()]


def case_trial(row: tuple) -> Trial:
    """One case (an ``itertuples`` row of ``cases.parquet``) as a :class:`~evoplan_cli.evaluation.runner.Trial`."""
    offset = tuple(float(x) for x in row.com_offset_m)
    return Trial(int(row.case), float(row.mass_kg), int(row.seed), com_offset_m=offset)  # type: ignore[arg-type]


def recipe_hash(recipe: Recipe) -> str:
    """SHA-256 of the validated recipe as sorted JSON."""
    return hashlib.sha256(json.dumps(recipe.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()


def draw_cases(cell: Cell, transfers: int, masses: int, seed: int, com_fraction: float) -> list[tuple[int, Trial]]:
    """(transfer, trial) of every case, transfer-major (module docstring)."""
    payload = cell.plant.payload_config
    low, high = payload.mass_range_kg
    radius, half_height = 0.5 * payload.object.diameter_m, 0.5 * payload.object.height_m
    rng = np.random.default_rng(np.random.SeedSequence([seed, SUITE_STREAM, 1]))
    cases = []
    for transfer in range(transfers):
        for j in range(masses):
            u = rng.random(4)
            mass = low + (j + u[0]) * (high - low) / masses
            r, angle = com_fraction * radius * np.sqrt(u[1]), 2 * np.pi * u[2]
            offset = (
                float(r * np.cos(angle)),
                float(r * np.sin(angle)),
                float(com_fraction * half_height * (2 * u[3] - 1)),
            )
            noise = int(rng.integers(2**31 - 1))
            cases.append((transfer, Trial(len(cases), float(mass), noise, com_offset_m=offset)))
    return cases


_runners: dict[str, EpisodeRunner] = {}  # per process: the baselines' runner on each recipe's plant, by recipe hash


def recipe_runner(recipe: Recipe) -> EpisodeRunner:
    """This process's :class:`~evoplan_cli.evaluation.runner.EpisodeRunner` of the baselines on ``recipe``'s
    ``plant`` (built on first use)."""
    key = recipe_hash(recipe)
    if key not in _runners:
        cell = Cell.from_recipe(recipe)
        _runners[key] = EpisodeRunner(cell, None, cell.recipe.plant)
    return _runners[key]


def limit_rows(recipe: Recipe, transfer: Transfer, trials: list[Trial]) -> list[dict]:
    """The limit of each case on ``transfer``: ``oracle`` (and, on the FMU, ``oracle-compliant``) executed
    on the recipe's plant (module docstring)."""
    runner, compliant = recipe_runner(recipe), recipe.plant.kind == "fmu"
    rows = []
    for trial in trials:
        row: dict = {"case": trial.index}
        for method, prefix in (("oracle", "oracle"), ("oracle-compliant", "compliant")):
            if method == "oracle-compliant" and not compliant:
                row |= {
                    f"{prefix}_time_s": float("nan"),
                    f"{prefix}_peak_shear_n": float("nan"),
                    f"{prefix}_dropped": False,
                }
                continue
            episode, _ = runner.episode(method, Run(trial, transfer), trial.index)
            row |= {
                f"{prefix}_time_s": episode["executed_time_s"],
                f"{prefix}_peak_shear_n": max(episode["peak_fx_n"], episode["peak_fy_n"]),
                f"{prefix}_dropped": episode["dropped"],
            }
        limit = "compliant" if compliant else "oracle"
        row["limit_time_s"] = float("nan") if row[f"{limit}_dropped"] else row[f"{limit}_time_s"]
        rows.append(row)
    return rows


def build_suite(
    cell: Cell, transfers: int, masses: int, seed: int, com_fraction: float, staging: Path, workers: int
) -> dict:
    """Plan the transfers, draw the cases, run their limits (``workers`` processes) and write the suite
    into ``staging``; returns ``suite.json``'s content."""
    recipe = cell.recipe
    heaviest = Payload(cell.plant.payload_config.mass_range_kg[1])
    bar = Progress("suite plan", transfers, "transfers")

    def keep(transfer: Transfer) -> bool:
        kept = carried_at_rest(cell, transfer, heaviest)
        bar.update(bar.done + kept)
        return kept

    seeded = cell if seed == recipe.seed else Cell.from_recipe(recipe.model_copy(update={"seed": seed}))
    planned = seeded.heldout_transfers(transfers, "--transfers", (), keep, stream=SUITE_STREAM, prefix="suite")
    bar.close()
    drawn = draw_cases(cell, transfers, masses, seed, com_fraction)
    by_transfer = [[t for i, t in drawn if i == k] for k in range(transfers)]
    calls = [(recipe, tr, trials) for tr, trials in zip(planned.transfers, by_transfer)]
    limits = [row for rows in map_transfers(limit_rows, calls, "suite build", len(drawn), workers) for row in rows]
    write_table(
        staging / TRANSFERS_FILE,
        [
            {
                "transfer": k,
                "name": tr.name,
                "obstacle_height_m": tr.obstacle_height_m,
                "waypoint_hash": fingerprint,
                "waypoints": tr.path.waypoints.tolist(),
            }
            for k, (tr, fingerprint) in enumerate(zip(planned.transfers, planned.hashes))
        ],
        TRANSFERS_SCHEMA,
    )
    rows = [
        {
            "case": trial.index,
            "transfer": k,
            "mass_kg": trial.mass_kg,
            "com_offset_m": list(trial.com_offset_m),
            "seed": trial.seed,
        }
        | limit
        for (k, trial), limit in zip(drawn, limits)
    ]
    write_table(staging / CASES_FILE, rows, CASES_SCHEMA)
    info = SuiteInfo(
        format=SUITE_FORMAT,
        version=SUITE_VERSION,
        code_version=__version__,
        recipe_source=str(recipe.source),
        recipe_hash=recipe_hash(recipe),
        recipe=recipe.model_dump(mode="json"),
        seed=seed,
        planning_seed=heldout_seed(seed, SUITE_STREAM),
        transfers=transfers,
        masses=masses,
        cases=len(rows),
        refused_transfers=planned.refused,
        mass_range_kg=cell.plant.payload_config.mass_range_kg,
        bin_width_kg=recipe.eval.bin_width_kg,
        com_fraction=com_fraction,
        plant=recipe.plant.kind,
        limit="oracle-compliant" if recipe.plant.kind == "fmu" else "oracle",
    ).model_dump(mode="json")
    text = json.dumps(info, indent=2).encode()
    atomic_write(staging / SUITE_FILE, lambda file: file.write(text))
    write_meta(staging, recipe, tables=[TRANSFERS_FILE, CASES_FILE])
    return info


def read_suite(folder: str | Path) -> Suite:
    """The suite in ``folder``, checked against its manifest (every file listed, present and unchanged)
    and the waypoint hashes of its transfers; any problem is one :class:`InputError` line."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such suite folder (build one with: evoplan suite build RECIPE)")
    remedy = "build the suite again (evoplan suite build)"
    verify_manifest(folder, FILES, remedy=remedy)
    path = folder / SUITE_FILE
    try:
        info = SuiteInfo.model_validate_json(read_text(path))
    except ValidationError as e:
        raise InputError(
            f"{path}: not an evoplan suite ({e.error_count()} problems, first at {e.errors()[0]['loc']}): {remedy}"
        ) from None
    if (info.format, info.version) != (SUITE_FORMAT, SUITE_VERSION):
        raise InputError(
            f"{path}: suite {info.format} version {info.version}, this code reads {SUITE_FORMAT} version {SUITE_VERSION}: {remedy}"
        )
    try:
        recipe = Recipe.model_validate({**info.recipe, "source": folder / SUITE_FILE})
    except ValueError as e:
        raise InputError(f"{folder / SUITE_FILE}: recipe: not a recipe this code reads ({type(e).__name__})") from None
    cell = Cell.from_recipe(recipe)
    table = read_table(folder / TRANSFERS_FILE).to_pandas().sort_values("transfer")
    transfers = []
    for row in table.itertuples():
        path = JointPath(np.array([np.asarray(q, dtype=float) for q in row.waypoints]))
        if waypoint_hash(path.waypoints) != row.waypoint_hash:
            raise InputError(f"{folder / TRANSFERS_FILE}: transfer {row.transfer}: waypoints do not match their hash")
        transfers.append(cell.rrt_transfer(str(row.name), path, float(row.obstacle_height_m)))
    cases = read_table(folder / CASES_FILE).to_pandas().sort_values("case").reset_index(drop=True)
    return Suite(folder, info, cell, transfers, cases)
