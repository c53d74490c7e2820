"""The evaluation (`evoplan eval`): every method on the evaluation meander (paper IV-A), the same trials for each.

Trials: ``eval.trials`` object masses drawn uniformly from ``eval.mass_range_kg`` (seeded with
``eval.seed``, default the recipe's seed), then the paper's case ``eval.case_mass_kg`` (Fig. 9) as one
more trial. Every method runs every trial with the same sensor-noise seed, so methods are compared on
identical conditions. The centre of mass stays at its nominal place (paper: "fixed"). The episodes
run on the evaluation plant, ``eval.plant`` (default: the recipe's ``plant``, the training plant);
the meander, the settings and the plants come from the :class:`~evoplan_cli.cell.Cell`.

Episodes are independent and seeded, so they run in a process pool and are gathered in task order:
the output does not depend on the number of workers.

Writes into the output folder: ``episodes.parquet`` (:data:`EVAL_EPISODES_SCHEMA`), ``ticks.parquet``
(:data:`~evoplan_cli.simulation.dataset.TICKS_SCHEMA`, every tick of every episode), ``summary.json``
(:mod:`evoplan_cli.evaluation.summary`) and ``meta/info.json``.
"""

from __future__ import annotations

import json
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import get_args

import numpy as np
import pandas as pd
import pyarrow as pa
import torch

from evoplan_cli.baselines.methods import baseline_timing
from evoplan_cli.cell import Cell
from evoplan_cli.data import atomic_write, write_meta, write_table
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.evaluation.summary import SUMMARY_FILE, summarize
from evoplan_cli.learning.policy import LEARNED_METHODS, LearnedPolicy
from evoplan_cli.plant import FEATURE_NAMES, Payload
from evoplan_cli.processes import WorkerPool, cores
from evoplan_cli.recipe import EvalMethod, PlantSection, Recipe
from evoplan_cli.simulation.dataset import EPISODES_SCHEMA, EpisodeInfo, episode_row, ticks_table
from evoplan_cli.simulation.executor import Controller, Episode, RetimedTiming, TimingSource, execute, full_speed

#: The methods of the evaluation, in table order: the paper's three, the worst-case override, the two oracles;
#: of the two learned methods (``proposed``, ``shear-budget``) the one the model is runs.
METHODS: tuple[str, ...] = get_args(EvalMethod)

EVAL_EPISODES_SCHEMA = pa.schema(
    [
        *EPISODES_SCHEMA,
        ("trial", pa.int64()),  # trial number; the same trial (mass, noise seed) for every method
        ("case", pa.bool_()),  # the paper's 4.89 kg case (Fig. 9), not one of the random trials
        ("peak_ax_mps2", pa.float64()),
        ("peak_ay_mps2", pa.float64()),  # peak |A_x|, |A_y| of the accelerometer
        ("actions", pa.list_(pa.int64())),  # the policy's action at each waypoint (proposed; empty for fixed timings)
        ("override", pa.float64()),  # speed-adjust acceleration override (NaN for other methods)
        ("identified_mass_kg", pa.float64()),  # identify-oracle's mass estimate (NaN for other methods)
    ]
)


@dataclass(frozen=True)
class Trial:
    """One evaluation condition: object mass (kg) and sensor-noise seed."""

    index: int
    mass_kg: float
    seed: int
    case: bool = False


def eval_trials(recipe: Recipe) -> list[Trial]:
    """The recipe's random trials, then the paper's case mass as the last trial."""
    ev = recipe.eval
    rng = np.random.default_rng(recipe.seed if ev.seed is None else ev.seed)
    masses = rng.uniform(*ev.mass_range_kg, size=ev.trials)
    seeds = rng.integers(0, 2**31 - 1, size=ev.trials + 1)
    trials = [Trial(i, float(m), int(s)) for i, (m, s) in enumerate(zip(masses, seeds[:-1]))]
    return [*trials, Trial(ev.trials, ev.case_mass_kg, int(seeds[-1]), case=True)]


def load_policy(model_dir: Path) -> LearnedPolicy:
    """The trained policy of a run folder (an :class:`InputError` naming the file if it is unusable).

    Torch runs on one thread: the policy takes one LSTM step per waypoint, where starting a thread
    team costs ~50 times the step itself, and evaluation parallelises over episodes instead.
    """
    torch.set_num_threads(1)
    return LearnedPolicy.load(model_dir)


class MeanderRunner:
    """Runs any method on the cell's meander for one trial, on ``section`` (default the evaluation
    plant): everything one process needs, built once."""

    def __init__(self, cell: Cell, model_dir: Path | None, section: PlantSection | None = None) -> None:
        self.cell = cell
        self.transfer = cell.meander
        section = section if section is not None else cell.evaluation_plant
        self.strut_plant = cell.strut_plant(section)
        self.cup = cell.cup_model(section)
        self.planned_time_s = self.transfer.original().duration
        self.policy = load_policy(model_dir) if model_dir is not None else None
        self._retimer = self.transfer.retimer()
        self._once: dict[str, tuple[TimingSource, dict]] = {}  # the methods whose timing ignores the trial

    def timing(self, method: str, payload: Payload, seed: int) -> tuple[TimingSource, Controller, dict]:
        """The timing source, controller and findings of ``method`` for ``payload``."""
        if method in LEARNED_METHODS:
            if self.policy is None or self.policy.method != method:
                raise InputError(f"--model: method '{method}' needs a model trained with train.method: {method}")
            if method == "proposed":
                return RetimedTiming(self._retimer), self.policy.controller(self.transfer, self.cell.plant), {}
            return *self.policy.episode(self.transfer, self.cell.plant), {}
        if method in ("speed-adjust-worst-case", "jerk-limited"):  # timed once (for the heaviest object)
            if method not in self._once:
                self._once[method] = self._baseline(method, self.cell.worst_case, seed)
            timing, found = self._once[method]
        else:
            timing, found = self._baseline(method, payload, seed)
        return timing, full_speed, found

    def _baseline(self, method: str, payload: Payload, seed: int) -> tuple[TimingSource, dict]:
        cell = self.cell
        return baseline_timing(
            method, self.transfer, cell.plant, self.strut_plant, payload, cell.settings, cell.worst_case, seed, self.cup
        )

    def run(self, method: str, trial: Trial, episode_index: int) -> tuple[dict, pa.Table]:
        """Execute one episode; its row of ``episodes.parquet`` and its ticks."""
        payload = Payload(trial.mass_kg)
        timing, controller, found = self.timing(method, payload, trial.seed)
        episode = execute(
            timing, self.strut_plant, payload, self.transfer.q_start, self.cell.settings, controller, trial.seed
        )
        return self.row(method, trial, episode_index, episode, found), ticks_table([(episode_index, episode)])

    def row(self, method: str, trial: Trial, episode_index: int, episode: Episode, found: dict) -> dict:
        info = EpisodeInfo(
            episode_index,
            self.cell.plant.name,
            method,
            self.transfer.name,
            Payload(trial.mass_kg),
            self.transfer.obstacle_height_m,
            trial.seed,
            self.planned_time_s,
        )
        accel = np.abs(episode.readings.measured_accel[:, :2]).max(axis=0) if len(episode.t) else np.zeros(2)
        return episode_row(info, episode) | {
            "trial": trial.index,
            "case": trial.case,
            "peak_ax_mps2": float(accel[0]),
            "peak_ay_mps2": float(accel[1]),
            "actions": self.policy.actions.index(episode.scales).tolist() if method in LEARNED_METHODS else [],
            "override": found.get("override", float("nan")),
            "identified_mass_kg": found.get("identified_mass_kg", float("nan")),
        }


_runner: MeanderRunner | None = None  # one per worker process


def _start_worker(cell: Cell, model_dir: Path | None, section: PlantSection | None) -> None:
    global _runner
    _runner = MeanderRunner(cell, model_dir, section)


def _run_task(task: tuple[str, Trial, int]) -> tuple[dict, pa.Table]:
    assert _runner is not None, "worker not started"
    return _runner.run(*task)


def run_episodes(
    cell: Cell,
    model_dir: Path | None,
    methods: tuple[str, ...],
    trials: list[Trial],
    section: PlantSection | None = None,
) -> tuple[list[dict], pa.Table]:
    """Every method on every trial on ``section`` (default the evaluation plant): (episode rows, all
    ticks); episode_index numbers method-major."""
    tasks = [(method, trial, i * len(trials) + trial.index) for i, method in enumerate(methods) for trial in trials]
    workers = min(cell.recipe.eval.workers or cores(), len(tasks))
    if workers == 1:
        runner = MeanderRunner(cell, model_dir, section)
        results = [runner.run(*task) for task in tasks]
    else:  # fresh interpreters (no forked torch / CasADi state) that die with this one; each rebuilds the cell
        try:
            with WorkerPool(workers, _start_worker, (cell, model_dir, section)) as pool:
                results = list(pool.map(_run_task, tasks))
        except BrokenProcessPool:
            raise RunFailure(
                "an evaluation worker process died (killed, or out of memory); rerun, or with "
                "--set eval.workers=1 (one process)"
            ) from None
    rows, ticks = zip(*results)
    return list(rows), pa.concat_tables(ticks)


def check_model(recipe: Recipe, model_dir: Path) -> LearnedPolicy:
    """The model must exist and observe what the recipe's executor gives it (same feature mask)."""
    policy = load_policy(model_dir)
    if policy.robot != recipe.robot:
        raise InputError(
            f"--model {model_dir}: trained on robot '{policy.robot}', but {recipe.source}: robot is '{recipe.robot}'"
        )
    if set(policy.feature_mask) != set(recipe.execution.feature_mask):
        raise InputError(
            f"--model {model_dir}: trained with feature mask {sorted(policy.feature_mask)}, but "
            f"{recipe.source}: execution.feature_mask is {sorted(recipe.execution.feature_mask)}"
        )
    return policy


def run_eval(cell: Cell, model_dir: Path, folder: Path, methods: tuple[str, ...] = METHODS) -> dict:
    """Run ``methods`` on the meander and write the evaluation into ``folder``; returns the summary
    (see :mod:`evoplan_cli.evaluation.summary`) with ``out``."""
    recipe = cell.recipe
    unknown = [m for m in methods if m not in METHODS]
    if not methods:
        raise InputError(f"--method: no method given (known: {', '.join(METHODS)})")
    if unknown:
        raise InputError(f"--method: unknown method '{unknown[0]}' (known: {', '.join(METHODS)})")
    model_dir, folder = Path(model_dir), Path(folder)
    cell.check_evaluation_plant()
    learned = "proposed"
    if any(m in LEARNED_METHODS for m in methods):  # the learned method the model is, in place of the other
        learned = check_model(recipe, model_dir).method
        methods = tuple(m for m in methods if m not in LEARNED_METHODS or m == learned)
    uses_model = learned in methods
    rows, ticks = run_episodes(cell, model_dir if uses_model else None, methods, eval_trials(recipe))
    summary = summarize(pd.DataFrame(rows), recipe, model_dir, len(cell.actions), learned)
    write_evaluation(
        folder,
        recipe,
        rows,
        ticks,
        EVAL_EPISODES_SCHEMA,
        SUMMARY_FILE,
        summary,
        model=str(model_dir),
        methods=list(methods),
    )
    return {**summary, "out": str(folder)}


def write_evaluation(
    folder: Path,
    recipe: Recipe,
    rows: list[dict],
    ticks: pa.Table,
    schema: pa.Schema,
    contract_file: str,
    contract: dict,
    **meta: object,
) -> None:
    """An evaluation folder: ``episodes.parquet`` (``rows`` in ``schema``), ``ticks.parquet``, the JSON
    ``contract`` (``summary.json`` or ``transfer_study.json``) and ``meta/info.json`` with ``meta``."""
    write_table(folder / "episodes.parquet", rows, schema)
    write_table(folder / "ticks.parquet", ticks)
    text = json.dumps(contract, indent=2).encode()
    atomic_write(folder / contract_file, lambda file: file.write(text))
    write_meta(folder, recipe, FEATURE_NAMES, tables=["episodes.parquet", "ticks.parquet"], **meta)
