"""The evaluation (`evoplan eval`): every method on the evaluation meander (paper IV-A) and on a held-out
set of RRT transfers, the same trials for each.

Trials: ``eval.trials`` object masses drawn uniformly from ``eval.mass_range_kg`` (seeded with
``eval.seed``, default the recipe's seed), then the paper's case ``eval.case_mass_kg`` (Fig. 9) as one
more trial. Every method runs every trial with the same sensor-noise seed, so methods are compared on
identical conditions. The centre of mass stays at its nominal place (paper: "fixed"). The episodes
run on the evaluation plant, ``eval.plant`` (default: the recipe's ``plant``, the training plant);
the meander, the settings and the plants come from the :class:`~evoplan_cli.cell.Cell`.

Held-out transfers (path set ``heldout``): ``eval.transfers`` RRT transfers of the cell's held-out
stream (:meth:`~evoplan_cli.cell.Cell.heldout_transfers`), none of them in a transfer pool of the
model's run folder (waypoint hashes; such a path is refused and the next one planned), each run with
every random trial's mass (not the case). A transfer on which gravity alone pushes the heaviest
evaluation mass past the limit (a tilted tool, ``planning.tool_orientation: free``) is skipped: no
timing could carry it; where fewer than ``eval.transfers`` are found in ``HELDOUT_ATTEMPTS`` queries
per transfer, the evaluation runs those found (``summary.json`` says how many of how many). Held-out
episodes have rows in ``episodes.parquet`` but no ticks.

Reach: for every (path, trial) the known-mass uniform acceleration override that keeps the payload
under the violation limit (``override_needed``, the bisection of
:func:`~evoplan_cli.baselines.speed_adjust.speed_adjust`; NaN where none down to ``MIN_OVERRIDE`` does)
is compared with each method's strongest uniform scale (:func:`strongest_scale`): ``reachable`` says
whether the method's actions can meet the limit there at all (the ``speed-adjust`` method times the
run with that same adjustment). Reach is computed where the held-out claims need it or it costs nothing
more: with held-out transfers, or ``speed-adjust`` among the methods; else its columns are null (the
bisection executes the run a dozen times, a cost on the FMU).

Episodes are independent and seeded, so they run in a process pool and are gathered in task order:
the output does not depend on the number of workers.

Writes into the output folder: ``episodes.parquet`` (:data:`EVAL_EPISODES_SCHEMA`), ``ticks.parquet``
(:data:`~evoplan_cli.simulation.dataset.TICKS_SCHEMA`, every tick of every meander episode),
``summary.json`` (:mod:`evoplan_cli.evaluation.summary`) and ``meta/info.json``.
"""

from __future__ import annotations

import json
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import get_args

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import torch

from evoplan_cli.baselines.methods import baseline_timing
from evoplan_cli.baselines.oracle import PLANNING_MARGIN
from evoplan_cli.baselines.speed_adjust import MIN_OVERRIDE, SpeedAdjustment, speed_adjust
from evoplan_cli.cell import Cell, HeldOut, heldout_seed
from evoplan_cli.data import atomic_write, write_meta, write_table
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.evaluation.summary import HELDOUT, MEANDER, SUMMARY_FILE, evaluation_plants, plant_name, summarize
from evoplan_cli.learning.budget import ShearBudgetPlan
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.learning.transfers import run_heldout
from evoplan_cli.plant import FEATURE_NAMES, Payload
from evoplan_cli.processes import WorkerPool, cores
from evoplan_cli.progress import tracked
from evoplan_cli.recipe import LEARNED_METHODS, MODEL_METHODS, SHIELDED, EvalMethod, PlantSection, Recipe
from evoplan_cli.simulation.dataset import EPISODES_SCHEMA, EpisodeInfo, episode_row, ticks_table
from evoplan_cli.simulation.executor import Controller, Episode, RetimedTiming, TimingSource, execute, full_speed
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.parameterize import path_grid
from evoplan_cli.timing.retime import Retimer
from evoplan_cli.timing.shear import ShearConstraint
from evoplan_cli.timing.transfer import Transfer

#: The methods of the evaluation, in table order: the paper's three, the worst-case override, the two oracles;
#: of the two learned methods (``proposed``, ``shear-budget``) the one the model is runs, and
#: ``proposed-shielded`` where the model is a ``proposed`` one with the plan preview.
METHODS: tuple[str, ...] = get_args(EvalMethod)
#: Without ``eval.methods``: every method but ``proposed-shielded``, which is asked for by name (its meander
#: ticks would take the paper-ur5 run's peak memory from 1.93 to 2.14 GiB).
DEFAULT_METHODS: tuple[str, ...] = tuple(m for m in METHODS if m != SHIELDED)


EVAL_EPISODES_SCHEMA = pa.schema(
    [
        *EPISODES_SCHEMA,
        ("trial", pa.int64()),  # trial number; the same trial (mass, noise seed) for every method
        ("case", pa.bool_()),  # the paper's 4.89 kg case (Fig. 9), not one of the random trials
        ("peak_ax_mps2", pa.float64()),
        ("peak_ay_mps2", pa.float64()),  # peak |A_x|, |A_y| of the accelerometer
        ("actions", pa.list_(pa.int64())),  # the policy's action at each waypoint (proposed; empty for fixed timings)
        ("override", pa.float64()),  # speed-adjust acceleration override (NaN for other methods)
        ("identified_mass_kg", pa.float64()),  # identify-oracle's or shear-budget's mass estimate (else NaN)
        ("stiff_strut", pa.bool_()),  # shear-budget's stiffness test verdict (null where the test did not run)
        ("path_set", pa.string()),  # "meander" or "heldout" (the held-out RRT transfers)
        ("plant", pa.string()),  # "rigid" or "fmu": the plant the episode ran on (summary.evaluation_plants)
        ("override_needed", pa.float64()),  # known-mass uniform override meeting the limit (NaN: none; module doc)
        ("strongest_scale", pa.float64()),  # the method's strongest uniform acceleration scale
        ("reachable", pa.bool_()),  # override_needed >= strongest_scale (null where reach was not computed)
    ]
)


@dataclass(frozen=True)
class Trial:
    """One evaluation condition: object mass (kg), sensor-noise seed and centre-of-mass offset (m, sensor
    frame; the evaluation's trials keep it at the nominal place, the benchmark suite's cases draw it)."""

    index: int
    mass_kg: float
    seed: int
    case: bool = False
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def payload(self) -> Payload:
        return Payload(self.mass_kg, self.com_offset_m)


@dataclass(frozen=True)
class Run:
    """One condition of the evaluation: a trial on a path, ``transfer`` (None: the cell's meander)."""

    trial: Trial
    transfer: Transfer | None = None

    @property
    def path_set(self) -> str:
        return MEANDER if self.transfer is None else HELDOUT


def strongest_scale(method: str, actions: ActionSpace) -> float:
    """The smallest uniform acceleration scale ``method`` can apply to a whole transfer: ``proposed``
    its strongest action (of ``actions``), ``original`` 1, the override and oracle methods
    ``MIN_OVERRIDE`` (any uniform override down to it; every such timing is in the oracle's feasible set)."""
    if method == "proposed":
        return float(actions.scales.min())
    return 1.0 if method == "original" else MIN_OVERRIDE


def override_needed(adjusted: SpeedAdjustment) -> float:
    """The known-mass override of a speed adjustment, NaN where even ``MIN_OVERRIDE`` violates."""
    return adjusted.override if adjusted.feasible else float("nan")


def reachable(needed: float, strongest: float) -> bool:
    """Whether a method whose strongest uniform scale is ``strongest`` can meet the limit that needs ``needed``."""
    return bool(needed >= strongest)  # False for NaN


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


#: methods timed once per path for the heaviest object and used for every trial on it
ONCE_PER_PATH = ("speed-adjust-worst-case", "jerk-limited")


@dataclass
class PathTimings:
    """What every run on one path shares: its retimer, planned duration and the timings of the methods
    that do not depend on the trial (:data:`ONCE_PER_PATH`)."""

    transfer: Transfer
    retimer: Retimer
    planned_time_s: float
    once: dict[str, tuple[TimingSource, dict]] = field(default_factory=dict)  # ONCE_PER_PATH methods' timings
    oracle: tuple[Payload, tuple[TimingSource, dict]] | None = None  # the last payload's rigid oracle timing


class EpisodeRunner:
    """Runs any method on the meander or a held-out transfer, on ``section`` (default the evaluation
    plant): everything one process needs, built once; per-path timings cached by transfer name.
    ``models``: further trained models, each run as a method of its own name, beside ``proposed``
    (``model_dir``)."""

    def __init__(
        self,
        cell: Cell,
        model_dir: Path | None,
        section: PlantSection | None = None,
        models: dict[str, Path] | None = None,
    ) -> None:
        self.cell = cell
        section = section if section is not None else cell.evaluation_plant
        self.plant_name = plant_name(section)
        self.strut_plant = cell.strut_plant(section)
        self.cup = cell.cup_model(section)
        self.policies = {name: load_policy(folder) for name, folder in (models or {}).items()}
        if model_dir is not None:  # the model of ``proposed`` or ``shear-budget``, as it was trained
            main = load_policy(model_dir)
            self.policies[main.method] = main
            if can_shield(main):
                self.policies[SHIELDED] = main
        self._paths: dict[str, PathTimings] = {}

    def path(self, transfer: Transfer | None) -> PathTimings:
        """The timings of ``transfer`` (None: the meander)."""
        transfer = self.cell.meander if transfer is None else transfer
        if transfer.name not in self._paths:
            self._paths[transfer.name] = PathTimings(transfer, transfer.retimer(), transfer.original().duration)
        return self._paths[transfer.name]

    def adjust(self, run: Run) -> SpeedAdjustment:
        """The known-mass speed adjustment of ``run`` (its reach, and the ``speed-adjust`` method's timing)."""
        transfer = self.path(run.transfer).transfer
        return speed_adjust(transfer, self.strut_plant, run.trial.payload, self.cell.settings)

    def timing(
        self, method: str, path: PathTimings, payload: Payload, seed: int, adjusted: SpeedAdjustment | None = None
    ) -> tuple[TimingSource, Controller, dict]:
        """The timing source, controller and findings of ``method`` for ``payload`` on ``path``."""
        policy = self.policies.get(method)
        if policy is not None and policy.method == "proposed":  # the windowed retimer, cached per path
            controller = policy.controller(path.transfer, self.cell.plant, shielded=method == SHIELDED)
            return RetimedTiming(path.retimer), controller, {}
        if policy is not None:
            return *policy.episode(path.transfer, self.cell.plant, self.cell.settings.dt), {}
        if method in MODEL_METHODS:
            learned = "proposed" if method == SHIELDED else method
            raise InputError(f"--model: method '{method}' needs a model trained with train.method: {learned}")
        if method in ONCE_PER_PATH:  # timed once per path (for the heaviest object), used for every trial
            if method not in path.once:
                path.once[method] = self._baseline(method, path.transfer, self.cell.worst_case, seed)
            timing, found = path.once[method]
        elif method == "oracle" or (method == "oracle-compliant" and self.cup is None):  # the same on the rigid strut
            if path.oracle is None or path.oracle[0] != payload:
                path.oracle = (payload, self._baseline("oracle", path.transfer, payload, seed))
            timing, found = path.oracle[1]
        else:
            timing, found = self._baseline(method, path.transfer, payload, seed, adjusted)
        return timing, full_speed, found

    def _baseline(
        self, method: str, transfer: Transfer, payload: Payload, seed: int, adjusted: SpeedAdjustment | None = None
    ) -> tuple[TimingSource, dict]:
        cell = self.cell
        return baseline_timing(
            method,
            transfer,
            cell.plant,
            self.strut_plant,
            payload,
            cell.settings,
            cell.worst_case,
            seed,
            cup=self.cup,
            adjusted=adjusted,
        )

    def run(
        self, methods: tuple[str, ...], run: Run, unit: int, n_units: int, reach: bool = True
    ) -> list[tuple[dict, pa.Table]]:
        """Every method on ``run`` (the ``unit``-th of ``n_units``; episode_index numbers method-major):
        each episode's row of ``episodes.parquet`` and its ticks (none off the meander). ``reach``:
        find the known-mass override first (module docstring)."""
        adjusted = self.adjust(run) if reach else None
        return [self.episode(m, run, i * n_units + unit, adjusted) for i, m in enumerate(methods)]

    def episode(
        self, method: str, run: Run, episode_index: int, adjusted: SpeedAdjustment | None = None
    ) -> tuple[dict, pa.Table]:
        """Execute one episode (``adjusted``: the run's known-mass speed adjustment, where found); its row
        of ``episodes.parquet`` and its ticks."""
        trial, path = run.trial, self.path(run.transfer)
        payload = trial.payload
        timing, controller, found = self.timing(method, path, payload, trial.seed, adjusted)
        episode = execute(
            timing, self.strut_plant, payload, path.transfer.q_start, self.cell.settings, controller, trial.seed
        )
        if isinstance(timing, ShearBudgetPlan):
            found = found | timing.findings()
        row = self.row(method, run, path, episode_index, episode, found)
        if adjusted is not None:
            needed, strongest = override_needed(adjusted), self.strongest(method)
            row |= {"override_needed": needed, "strongest_scale": strongest, "reachable": reachable(needed, strongest)}
        ticks = ticks_table([(episode_index, episode)] if run.transfer is None else [])
        return row, ticks

    def strongest(self, method: str) -> float:
        """The smallest uniform acceleration scale ``method`` can apply (:func:`strongest_scale`)."""
        policy = self.policies.get(method)
        if policy is None or policy.method == "shear-budget":  # a budget on the identified load reaches the oracle's
            return strongest_scale("oracle" if policy is not None else method, self.cell.actions)
        return float(policy.actions.scales.min())  # a learned acceleration reduction: its strongest action

    def row(self, method: str, run: Run, path: PathTimings, episode_index: int, episode: Episode, found: dict) -> dict:
        trial = run.trial
        info = EpisodeInfo(
            episode_index,
            self.cell.plant.name,
            method,
            path.transfer.name,
            trial.payload,
            path.transfer.obstacle_height_m,
            trial.seed,
            path.planned_time_s,
        )
        accel = np.abs(episode.readings.measured_accel[:, :2]).max(axis=0) if len(episode.t) else np.zeros(2)
        return episode_row(info, episode) | {
            "trial": trial.index,
            "case": trial.case,
            "peak_ax_mps2": float(accel[0]),
            "peak_ay_mps2": float(accel[1]),
            "actions": self.policies[method].actions.index(episode.scales).tolist() if method in self.policies else [],
            "override": found.get("override", float("nan")),
            "identified_mass_kg": found.get("identified_mass_kg", float("nan")),
            "stiff_strut": found.get("stiff_strut"),
            "path_set": run.path_set,
            "plant": self.plant_name,
            "override_needed": float("nan"),
            "strongest_scale": self.strongest(method),
            "reachable": None,
        }


_runner: EpisodeRunner | None = None  # one per worker process


def _start_worker(
    cell: Cell, model_dir: Path | None, section: PlantSection | None, models: dict[str, Path] | None
) -> None:
    global _runner
    _runner = EpisodeRunner(cell, model_dir, section, models)


def _run_task(task: tuple[tuple[str, ...], Run, int, int, bool]) -> list[tuple[dict, pa.Table]]:
    assert _runner is not None, "worker not started"
    return _runner.run(*task)


def run_episodes(
    cell: Cell,
    model_dir: Path | None,
    methods: tuple[str, ...],
    runs: list[Run],
    section: PlantSection | None = None,
    reach: bool = True,
    models: dict[str, Path] | None = None,
) -> tuple[list[dict], pa.Table]:
    """Every method on every run on ``section`` (default the evaluation plant), one task per run:
    (episode rows, all ticks), in episode_index order (method-major). ``reach``: record each run's
    reach (module docstring); ``models``: further trained models, methods of their names."""
    tasks = [(methods, run, unit, len(runs), reach) for unit, run in enumerate(runs)]
    workers = min(cell.recipe.eval.workers or cores(), len(tasks))
    if workers == 1:
        runner = EpisodeRunner(cell, model_dir, section, models)
        results = [runner.run(*task) for task in tracked(tasks, "eval", len(tasks), "runs")]
    else:  # fresh interpreters (no forked torch / CasADi state) that die with this one; each rebuilds the cell
        try:
            with WorkerPool(workers, _start_worker, (cell, model_dir, section, models)) as pool:
                results = list(tracked(pool.map(_run_task, tasks), "eval", len(tasks), "runs"))
        except BrokenProcessPool:
            raise RunFailure(
                "an evaluation worker process died (killed, or out of memory); rerun, or with "
                "--set eval.workers=1 (one process)"
            ) from None
    episodes = sorted((pair for unit in results for pair in unit), key=lambda pair: pair[0]["episode_index"])
    rows, ticks = zip(*episodes)
    return list(rows), pa.concat_tables(ticks)


def shifted(rows: list[dict], ticks: pa.Table, offset: int, **columns: object) -> tuple[list[dict], pa.Table]:
    """Episodes of a further :func:`run_episodes` call numbered from ``offset`` on (rows and ticks), each
    row with ``columns`` set."""
    index = ticks.schema.get_field_index("episode_index")
    ticks = ticks.set_column(index, "episode_index", pc.add(ticks["episode_index"], offset))
    return [row | {"episode_index": row["episode_index"] + offset} | columns for row in rows], ticks


def can_shield(policy: LearnedPolicy) -> bool:
    """Whether ``proposed-shielded`` can run this model: a ``proposed`` one with the plan preview."""
    return policy.method == "proposed" and policy.plan_preview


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


def carried_at_rest(cell: Cell, transfer: Transfer, payload: Payload) -> bool:
    """Whether gravity alone keeps ``payload``'s shear under the oracle's planning limit,
    ``(1 - PLANNING_MARGIN) * limits.violation_n``, at every grid point of ``transfer`` (else no timing can)."""
    shear = ShearConstraint.on_grid(
        cell.plant, path_grid(transfer.path, transfer.grid_per_segment), cell.plant.payload_body(payload)
    )
    return bool(np.abs(shear.c).max() < (1.0 - PLANNING_MARGIN) * cell.settings.violation_n)


def heldout_set(cell: Cell, model_dir: Path) -> HeldOut:
    """The evaluation's ``eval.transfers`` held-out transfers, disjoint from the pools of ``model_dir``,
    each carrying the heaviest evaluation mass at rest (module docstring)."""
    count = cell.recipe.eval.transfers
    if count == 0:
        return HeldOut([], [], 0)
    heaviest = Payload(cell.recipe.eval.mass_range_kg[1])
    keep = lambda tr: carried_at_rest(cell, tr, heaviest)
    return run_heldout(cell, model_dir, count, "eval.transfers", keep, strict=False)


def run_eval(
    cell: Cell,
    model_dir: Path,
    folder: Path,
    methods: tuple[str, ...] | None = None,
    models: dict[str, Path] | None = None,
) -> dict:
    """Run ``methods`` (default ``eval.methods``, else every method) on the meander and the held-out
    transfers on the evaluation plant, and with ``eval.both_plants`` on the meander on the training plant
    too, and write the evaluation into ``folder``; returns the summary (see
    :mod:`evoplan_cli.evaluation.summary`) with ``out``. ``models``: further trained models (name -> run
    folder), each evaluated as a method of that name after ``methods``."""
    recipe = cell.recipe
    methods = tuple(recipe.eval.methods or DEFAULT_METHODS) if methods is None else methods
    unknown = [m for m in methods if m not in METHODS]
    if not methods:
        raise InputError(f"--method: no method given (known: {', '.join(METHODS)})")
    if unknown:
        raise InputError(f"--method: unknown method '{unknown[0]}' (known: {', '.join(METHODS)})")
    model_dir, folder = Path(model_dir), Path(folder)
    cell.check_evaluation_plant()
    models = models or {}
    clashing = [name for name in models if name in METHODS]
    if clashing:
        raise InputError(f"--model {clashing[0]}=...: the name of a built-in method; name the model otherwise")
    learned = "proposed"
    if any(m in MODEL_METHODS for m in methods):  # the learned method the model is, not the other
        policy = check_model(recipe, model_dir)
        learned = policy.method
        methods = tuple(m for m in methods if m not in LEARNED_METHODS or m == learned)
        methods = tuple(m for m in methods if m != SHIELDED or can_shield(policy))
    uses_model = learned in methods or SHIELDED in methods
    for folder_of_model in models.values():
        check_model(recipe, folder_of_model)
    trials, heldout = eval_trials(recipe), heldout_set(cell, model_dir)
    runs = [Run(t) for t in trials] + [Run(t, tr) for tr in heldout.transfers for t in trials if not t.case]
    methods = (*methods, *models)
    model, reach = model_dir if uses_model else None, bool(heldout.transfers) or "speed-adjust" in methods
    rows, ticks = run_episodes(cell, model, methods, runs, reach=reach, models=models)
    for section in list(evaluation_plants(recipe).values())[1:]:  # the training plant: the meander trials
        more, more_ticks = run_episodes(cell, model, methods, [Run(t) for t in trials], section, reach, models)
        more, more_ticks = shifted(more, more_ticks, len(rows))
        rows, ticks = rows + more, pa.concat_tables([ticks, more_ticks])
    actions = load_policy(model_dir).actions if uses_model else cell.actions
    summary = summarize(pd.DataFrame(rows), recipe, model_dir, actions, learned)
    write_evaluation(
        folder,
        recipe,
        rows,
        ticks,
        EVAL_EPISODES_SCHEMA,
        SUMMARY_FILE,
        summary,
        model=str(model_dir),
        models={name: str(path) for name, path in models.items()},
        methods=list(methods),
        heldout={
            "seed": heldout_seed(recipe.seed),
            "transfers": [tr.name for tr in heldout.transfers],
            "waypoint_hashes": heldout.hashes,
            "refused_in_training_pools": heldout.refused,
        },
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
