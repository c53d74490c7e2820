"""Scoring a policy on a frozen suite (`evoplan suite score`): every case once, ``score.json`` and the cases.

What is scored (:class:`Entrant`):

- ``method``: a built-in baseline (``original``, ``speed-adjust``, ``oracle``, ...), through the
  evaluation's :class:`~evoplan_cli.evaluation.runner.EpisodeRunner`;
- ``model``: a trained run folder, the learned method it is (``proposed`` or ``shear-budget``), the same way;
- ``policy``: an external ``module:callable`` through the Gymnasium environment
  (:class:`~evoplan_cli.learning.gym_env.StrutTransferEnv`, reset to each case): it is called with each
  observation (float32, the recipe's features and preview, raw units) and returns an action of the
  environment's ``Discrete`` space; if it has a ``reset`` attribute, ``reset(case)`` is called before
  each episode with the case number (a stochastic or recurrent policy can seed itself and clear its
  state: the score is then deterministic). The module is imported from the working directory.

Every case runs on the suite recipe's ``plant`` with its mass, centre-of-mass offset and noise seed.
A policy that raises is a :class:`~evoplan_cli.errors.RunFailure` (exit 1), one that returns anything
but an action of the space an :class:`~evoplan_cli.errors.InputError` (exit 2); either way nothing is
written.

``score.json`` (:class:`Score`): over all cases and per mass bin of the suite's width, the mean over the
completed cases of T / T_limit (the suite's ``limit_time_s``: the rigid oracle, or ``oracle-compliant``
on the FMU), violating-run and drop rates with 95 % Wilson intervals; ``throughput`` (wall time,
episodes/s) is the only part that depends on the machine. ``cases.parquet`` (:data:`SCORED_SCHEMA`): one
row per case; ``meta/info.json``.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import pyarrow as pa

from evoplan_cli.baselines.methods import BASELINES
from evoplan_cli.data import atomic_write, read_manifest, write_meta, write_table
from evoplan_cli.errors import InputError, RunFailure, shown
from evoplan_cli.evaluation.runner import EpisodeRunner, Run, check_model
from evoplan_cli.evaluation.schema import Number, Rate, Schema, number, rate
from evoplan_cli.evaluation.summary import bin_edges, bin_index
from evoplan_cli.learning.transfers import TransferPool, pool_hashes
from evoplan_cli.planning.pool import waypoint_hash
from evoplan_cli.processes import cores
from evoplan_cli.suite.executor import map_transfers
from evoplan_cli.suite.frozen import FILES, Suite, SuiteInfo, read_suite

SCORE_FILE, SCORED_FILE = "score.json", "cases.parquet"
SCORE_VERSION = 1
SCORED_SCHEMA = pa.schema(
    [
        ("case", pa.int64()),
        ("transfer", pa.int64()),
        ("method", pa.string()),
        ("mass_kg", pa.float64()),
        ("executed_time_s", pa.float64()),  # to the end, or to the drop
        ("limit_time_s", pa.float64()),
        ("time_ratio", pa.float64()),  # executed / limit; NaN where either dropped
        ("violations", pa.int64()),  # violating waypoints
        ("dropped", pa.bool_()),
        ("peak_fx_n", pa.float64()),
        ("peak_fy_n", pa.float64()),
        ("actions", pa.list_(pa.int64())),  # the action at each waypoint (learned and external policies)
    ]
)


#: what each episode gives (the rest of a row comes from the suite's case)
MEASURED = ("executed_time_s", "violations", "dropped", "peak_fx_n", "peak_fy_n", "actions")


@dataclass(frozen=True)
class Entrant:
    """What is scored (module docstring): ``kind`` and its ``value`` (a method name, a run folder, or
    ``module:callable``); ``directory``: where ``module`` is imported from."""

    kind: Literal["method", "model", "policy"]
    value: str
    directory: str = "."

    @property
    def option(self) -> str:
        return f"--{self.kind} {self.value}"


def load_callable(entrant: Entrant) -> Any:
    """The ``module:callable`` of a ``policy`` entrant, imported (its directory first on ``sys.path``)."""
    module_name, sep, attribute = entrant.value.partition(":")
    if not sep or not module_name or not attribute:
        raise InputError(f"{entrant.option}: expected module:callable (e.g. my_agents:policy)")
    if entrant.directory not in sys.path:
        sys.path.insert(0, entrant.directory)
    try:
        module = importlib.import_module(module_name)
    except Exception as e:
        raise InputError(f"{entrant.option}: cannot import {module_name} ({type(e).__name__}: {e})") from None
    target: Any = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise InputError(f"{entrant.option}: {module_name} has no attribute {attribute}")
        target = getattr(target, part)
    if not callable(target):
        raise InputError(f"{entrant.option}: {attribute} is not callable")
    return target


class PolicyRunner:
    """An external policy through the Gymnasium environment, reset to each case (module docstring)."""

    def __init__(self, suite: Suite, entrant: Entrant) -> None:
        try:
            from evoplan_cli.learning.gym_env import StrutTransferEnv, shared_runtime
        except ImportError:
            raise InputError(f"{entrant.option}: needs gymnasium: pip install 'evoplan[rl]'") from None
        self.suite, self.entrant = suite, entrant
        self.policy = load_callable(entrant)
        self.env_of, self.runtime_of = StrutTransferEnv, shared_runtime

    def rows(self, transfer: int) -> list[dict]:
        from evoplan_cli.learning.env import EpisodeSpec

        cell = self.suite.cell
        pool = TransferPool.of(cell, [self.suite.transfers[transfer]])
        env = self.env_of(cell, shared=(pool, self.runtime_of(cell, pool)))
        rows = []
        for trial in self.suite.trials(transfer):
            observation, _ = env.reset(options={"episode": EpisodeSpec(0, trial.payload, trial.seed)})
            if hasattr(self.policy, "reset"):
                self.call(self.policy.reset, trial.index, trial.index, 0)
            done, info = False, {}
            while not done:
                action = self.call(self.policy, observation, trial.index, info.get("waypoint", 0))
                if isinstance(action, (bool, np.bool_)) or not env.action_space.contains(action):
                    raise InputError(
                        f"{self.entrant.option}: returned {shown(action)} at case {trial.index}, not an action of "
                        f"{env.action_space} (an integer 0..{env.action_space.n - 1})"
                    )
                observation, _, done, _, info = env.step(action)
            result = info["result"]
            rows.append(
                {
                    "case": trial.index,
                    "executed_time_s": result.executed_time_s,
                    "violations": int(result.violated.sum()),
                    "dropped": bool(result.dropped),
                    "peak_fx_n": float(result.peak_shear_n[0]),
                    "peak_fy_n": float(result.peak_shear_n[1]),
                    "actions": result.actions.tolist(),
                }
            )
        return rows

    def call(self, function: Any, argument: Any, case: int, waypoint: int) -> Any:
        """``function(argument)``; an exception of the policy's is one :class:`RunFailure` line."""
        try:
            return function(argument)
        except Exception as e:
            message = str(e).splitlines()[0] if str(e) else ""
            raise RunFailure(
                f"{self.entrant.option}: raised {type(e).__name__}: {message} (case {case}, waypoint {waypoint})"
            ) from None


class BuiltinRunner:
    """A baseline or a trained model through the evaluation's :class:`EpisodeRunner`."""

    def __init__(self, suite: Suite, entrant: Entrant) -> None:
        self.suite = suite
        model = Path(entrant.value) if entrant.kind == "model" else None
        self.runner = EpisodeRunner(suite.cell, model, suite.cell.recipe.plant)
        self.method = next(iter(self.runner.policies)) if model is not None else entrant.value

    def rows(self, transfer: int) -> list[dict]:
        rows = []
        for trial in self.suite.trials(transfer):
            row, _ = self.runner.episode(self.method, Run(trial, self.suite.transfers[transfer]), trial.index)
            rows.append({"case": trial.index} | {k: row[k] for k in MEASURED})
        return rows


_scorers: dict[tuple[str, str, Entrant], PolicyRunner | BuiltinRunner] = {}  # per process


def score_transfer(folder: str, identity: str, entrant: Entrant, transfer: int) -> list[dict]:
    """The entrant's rows of every case on ``transfer`` (a task: the suite and runner built once per process
    for the suite of this :func:`suite_id`)."""
    key = (folder, identity, entrant)
    if key not in _scorers:
        suite = read_suite(folder)
        _scorers[key] = PolicyRunner(suite, entrant) if entrant.kind == "policy" else BuiltinRunner(suite, entrant)
    return _scorers[key].rows(transfer)


class ScoreBin(Schema):
    mass_lo_kg: float
    mass_hi_kg: float
    cases: int
    completed: int
    time_ratio: Number
    violating: Rate
    drops: Rate


class Throughput(Schema):
    executor: str
    workers: int
    wall_s: float
    episodes_per_s: float


class Score(Schema):
    """``score.json`` (module docstring); ``suite_id``: SHA-256 of the suite files' SHA-256s."""

    schema_version: int
    suite: str
    suite_id: str
    recipe_hash: str
    entrant: dict[str, str]
    method: str
    limit: str
    cases: int
    completed: int
    time_ratio: Number
    violations: int
    violating: Rate
    drops: Rate
    by_mass: list[ScoreBin]
    transfers_in_training_pools: int | None
    throughput: Throughput


def suite_id(folder: Path) -> str:
    """SHA-256 over the content hashes of the suite's files (as its manifest lists them)."""
    files = read_manifest(folder) or {}
    return hashlib.sha256(json.dumps({name: files[name]["sha256"] for name in FILES}).encode()).hexdigest()


def stats(rows: pd.DataFrame) -> tuple[int, int, Number, Rate, Rate]:
    """(cases, completed, mean time ratio, violating runs, drops) of some cases."""
    ratio = rows.time_ratio[rows.time_ratio.notna()]
    completed = int((~rows.dropped.astype(bool)).sum())
    return (
        len(rows),
        completed,
        number(ratio.mean()) if len(ratio) else None,
        rate(rows.violations > 0),
        rate(rows.dropped),
    )


def summarize_score(rows: pd.DataFrame, info: SuiteInfo, edges: np.ndarray) -> dict:
    """The deterministic part of ``score.json`` from the scored cases."""
    bins = bin_index(rows.mass_kg, edges)
    by_mass = []
    for b in range(len(edges) - 1):
        cases, completed, ratio, violating, drops = stats(rows[bins == b])
        by_mass.append(
            ScoreBin(
                mass_lo_kg=float(edges[b]),
                mass_hi_kg=float(edges[b + 1]),
                cases=cases,
                completed=completed,
                time_ratio=ratio,
                violating=violating,
                drops=drops,
            )
        )
    cases, completed, ratio, violating, drops = stats(rows)
    return {
        "limit": info.limit,
        "cases": cases,
        "completed": completed,
        "time_ratio": ratio,
        "violations": int(rows.violations.sum()),
        "violating": violating,
        "drops": drops,
        "by_mass": by_mass,
    }


def check_entrant(suite: Suite, entrant: Entrant) -> tuple[str, int | None]:
    """Everything about the entrant that can be checked before any episode runs: the method's label and,
    for a model, how many suite transfers its training pools hold."""
    recipe = suite.cell.recipe
    if entrant.kind == "method":
        if entrant.value not in BASELINES:
            raise InputError(f"--method: unknown method '{entrant.value}' (known: {', '.join(BASELINES)})")
        return entrant.value, None
    if entrant.kind == "model":
        policy = check_model(recipe, Path(entrant.value))
        hashes = {waypoint_hash(tr.path.waypoints) for tr in suite.transfers}
        return policy.method, len(hashes & pool_hashes(Path(entrant.value)))
    load_callable(entrant)
    return entrant.value, None


def score_suite(suite: Suite, entrant: Entrant, staging: Path, executor: str, workers: int) -> dict:
    """Score ``entrant`` (checked first) on ``suite``, writing ``score.json`` and ``cases.parquet`` into
    ``staging``; returns ``score.json``'s content. ``workers``: 0 = one per core."""
    method, in_pools = check_entrant(suite, entrant)
    folder = suite.folder
    workers = workers or cores()
    started = time.perf_counter()
    identity = suite_id(folder)
    calls = [(str(folder), identity, entrant, k) for k in range(len(suite.transfers))]
    found = map_transfers(score_transfer, calls, "suite score", len(suite.cases), workers, executor)
    wall = time.perf_counter() - started
    scored = pd.DataFrame([row for rows in found for row in rows]).sort_values("case").reset_index(drop=True)
    cases = suite.cases.set_index("case").loc[scored.case]
    scored["transfer"] = cases.transfer.to_numpy()
    scored["mass_kg"] = cases.mass_kg.to_numpy()
    scored["limit_time_s"] = cases.limit_time_s.to_numpy()
    scored["method"] = method
    scored["time_ratio"] = np.where(scored.dropped, np.nan, scored.executed_time_s / scored.limit_time_s)
    info = suite.info
    edges = bin_edges(*info.mass_range_kg, info.bin_width_kg)
    score = Score(
        schema_version=SCORE_VERSION,
        suite=str(folder),
        suite_id=identity,
        recipe_hash=info.recipe_hash,
        entrant={"kind": entrant.kind, "value": entrant.value},
        method=method,
        **summarize_score(scored, info, edges),
        transfers_in_training_pools=in_pools,
        throughput=Throughput(
            executor=executor, workers=workers, wall_s=wall, episodes_per_s=len(scored) / max(wall, 1e-9)
        ),
    ).model_dump(mode="json")
    write_table(staging / SCORED_FILE, scored[SCORED_SCHEMA.names].to_dict("records"), SCORED_SCHEMA)
    text = json.dumps(score, indent=2).encode()
    atomic_write(staging / SCORE_FILE, lambda file: file.write(text))
    write_meta(staging, suite.cell.recipe, tables=[SCORED_FILE], suite=str(folder), entrant=score["entrant"])
    return score


def default_label(entrant: Entrant) -> str:
    """A folder name for the entrant's score: ``method-oracle``, ``model-<run folder>``, ``policy-<module.callable>``."""
    value = Path(entrant.value).resolve().name if entrant.kind == "model" else entrant.value
    return f"{entrant.kind}-" + re.sub(r"[^A-Za-z0-9_.-]", "-", value)
