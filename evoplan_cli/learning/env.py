"""The learning environment (paper III-D): one transfer of an unknown payload, one decision per waypoint.

An episode draws a payload and a transfer of the RRT pool (:class:`EpisodeSampler`), rests the arm at
the start and then, at each waypoint k, reads the observation and applies action a_k in {0..5}: the
acceleration of segment k -> k+1 is reduced by 10 a_k % (scale ``cell.actions.scale(a_k)``, through
the windowed retimer). Reward (paper eq. 1), per waypoint k:

    r_k = -violation_penalty  if |F_x| or |F_y| exceeded ``limits.violation_n`` during segment k,
    r_K += T_original / T_executed - 1   at the last waypoint,

and a drop ends the episode with r_k -= drop_penalty (no final time term: the transfer did not finish).
``time_reward: per_waypoint`` replaces the final term by -(tau_k - tau_k^original) / T_original per
segment (tau: segment durations), the first-order expansion of eq. 1 spread over the waypoints (charged
on every segment run, up to a drop). Each r_k depends only on segment k and whether the episode ended
there, so :class:`TransferEnv` gives it as soon as the segment has run (``rewards``, what the
Gymnasium adapter :mod:`~evoplan_cli.learning.gym_env` returns per step).

Observation (:class:`~evoplan_cli.simulation.observation.ObservationBuilder`, as in the evaluation):
the paper's 24 features (DESIGN.md order, masked groups zeroed) and, with ``train.plan_preview``, the
30 values of :mod:`~evoplan_cli.learning.preview` appended: the shear the plan predicts for the next
segments under each action, for the load read at rest, its excess over the limit, and each action's
time cost, from the current path velocity (the builder follows the path velocity the way the executor
does, by re-timing each segment at the chosen scale).

Many environments run in lock-step (:class:`VecEnv`): in this process, or spread over worker
processes that each hold some of them (``train.workers``); results do not depend on the split. With
``train.actors`` each process instead runs whole episodes of an :class:`ActingRound` on its own copy of
the network (:mod:`~evoplan_cli.learning.actor`), while the learner takes its gradient steps.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import weakref
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from evoplan_cli.cell import Cell
from evoplan_cli.errors import RunFailure
from evoplan_cli.fmu.plant import FmuStrutPlant
from evoplan_cli.learning.actor import ActorNetwork
from evoplan_cli.learning.budget import Shaping, ShearBudgetPlan
from evoplan_cli.learning.preview import PlanPreview, prefetch
from evoplan_cli.learning.transfers import TransferPool, slowest_shear_profile
from evoplan_cli.planning.pool import PlannedTransfer, TransferPlanner
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.processes import die_with_parent, sigint_ignored_by_children
from evoplan_cli.progress import Progress
from evoplan_cli.recipe import PlantRandomization, PlantSection, Recipe, TrainSection
from evoplan_cli.simulation.executor import Execution, Outcome, RetimedTiming, TimingSource
from evoplan_cli.simulation.observation import ObservationBuilder
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.actions import ActionSpace
from evoplan_cli.timing.retime import Retimer
from evoplan_cli.timing.transfer import Transfer

T = TypeVar("T")
#: added to a worker's niceness: where the learner and the workers want more cores than there are, the
#: learner's gradient steps, the serial part of a ``train.actors`` round, go first
WORKER_NICENESS = 5

#: FMU parameters (fmus/suction_gripper) each drawn factor multiplies
STIFFNESSES = ("stiffness_lateral", "stiffness_axial", "stiffness_tilt")
DAMPINGS = ("damping_lateral", "damping_axial", "damping_tilt")


def _within(bounds: tuple[float, float], u: float, log: bool = False) -> float:
    """The point at fraction ``u`` in [0, 1) of ``bounds``, uniform or (``log``) log-uniform."""
    low, high = (np.log(bounds[0]), np.log(bounds[1])) if log else bounds
    value = low + u * (high - low)
    return float(np.exp(value) if log else value)


@dataclass(frozen=True)
class PlantDraw:
    """One episode's draw of the training plant (``train.randomize``): the rigid strut, or the FMU
    with these factors on its nominal stiffnesses and dampings and these values."""

    rigid: bool
    stiffness_factor: float
    damping_factor: float
    friction_coefficient: float
    force_noise_std_n: float
    sensor_cutoff_hz: float

    @classmethod
    def sample(cls, ranges: PlantRandomization, rng: np.random.Generator) -> "PlantDraw":
        """Every value drawn (the factors log-uniformly), whether rigid or not: a fixed number of draws."""
        u = rng.random(6)
        return cls(
            rigid=bool(u[0] < ranges.rigid_share),
            stiffness_factor=_within(ranges.stiffness_factor, u[1], log=True),
            damping_factor=_within(ranges.damping_factor, u[2], log=True),
            friction_coefficient=_within(ranges.friction_coefficient, u[3]),
            force_noise_std_n=_within(ranges.force_noise_std_n, u[4]),
            sensor_cutoff_hz=_within(ranges.sensor_cutoff_hz, u[5]),
        )

    def fmu_parameters(self, plant: FmuStrutPlant) -> dict[str, float]:
        """The FMU parameter values of this draw; the torque noise keeps its ratio to the force noise."""
        values = {name: self.stiffness_factor * plant.nominal(name) for name in STIFFNESSES}
        values |= {name: self.damping_factor * plant.nominal(name) for name in DAMPINGS}
        noise_ratio = plant.nominal("torque_noise_std") / max(plant.nominal("force_noise_std"), 1e-12)
        return values | {
            "friction_coefficient": self.friction_coefficient,
            "force_noise_std": self.force_noise_std_n,
            "torque_noise_std": noise_ratio * self.force_noise_std_n,
            "sensor_cutoff": self.sensor_cutoff_hz,
        }


def training_seed(recipe: Recipe) -> int:
    """The seed of the training: ``train.seed``, default the recipe's ``seed``."""
    return recipe.train.seed if recipe.train.seed is not None else recipe.seed


@dataclass(frozen=True)
class EpisodeSpec:
    """What an episode is about: the transfer (index into the pool), the payload, the sensor-noise
    seed and, with ``train.randomize``, the plant's draw."""

    transfer: int
    payload: Payload
    seed: int
    plant: PlantDraw | None = None


class EpisodeSampler:
    """Draws episodes from one numpy generator (its state is checkpointed).

    Mass uniform in ``train.mass_range_kg``; centre-of-mass offset uniform in +-``com_offset_max_m``;
    transfer uniform among those on which the payload can avoid violations (see
    :mod:`~evoplan_cli.learning.transfers`; every transfer for ``shear-budget``, whose budgets reach
    them all); then the plant's draw (``train.randomize``).
    """

    def __init__(self, train: TrainSection, violation_n: float, seed: int) -> None:
        self.train = train
        self.feasible_limit_n = train.feasible_shear_fraction * violation_n
        self.rng = np.random.default_rng(seed)

    def sample(self, pool: TransferPool) -> EpisodeSpec:
        mass = float(self.rng.uniform(*self.train.mass_range_kg))
        offset = tuple(float(x) for x in self.rng.uniform(-1.0, 1.0, 3) * np.array(self.train.com_offset_max_m))
        reachable = pool.feasible(mass, self.feasible_limit_n) if self.train.method == "proposed" else pool.all
        transfer = int(self.rng.choice(reachable))
        seed = int(self.rng.integers(2**31 - 1))
        ranges = self.train.randomize
        draw = PlantDraw.sample(ranges, self.rng) if ranges is not None else None
        return EpisodeSpec(transfer, Payload(mass, offset), seed, draw)  # type: ignore[arg-type]


@dataclass
class EpisodeResult:
    """One finished episode: per waypoint decision k the observation, action, reward and violation."""

    spec: EpisodeSpec
    observations: np.ndarray  # (T, n_features) float32, raw (not normalised)
    actions: np.ndarray  # (T,) int64
    rewards: np.ndarray  # (T,) float32
    violated: np.ndarray  # (T,) bool
    waypoint_times: np.ndarray  # (T,) s, time of each decision from the motion start
    dropped: bool
    executed_time_s: float
    planned_time_s: float
    peak_shear_n: np.ndarray  # (2,) peak |F_x|, |F_y|

    @property
    def time_ratio(self) -> float:
        """T_original / T_executed (eq. 1 plus one); nan after a drop."""
        return float("nan") if self.dropped else self.planned_time_s / self.executed_time_s


@dataclass(frozen=True)
class ActingRound:
    """One round of actors (``train.actors``): per slot the episode and its exploration seed, epsilon, and
    the weights (``QNetwork.state_dict`` as numpy arrays) of the network they all act with."""

    specs: dict[int, EpisodeSpec]
    seeds: dict[int, int]
    epsilon: float
    weights: dict[str, np.ndarray]
    action_blocks: int

    def split(self, capacities: list[int]) -> list["ActingRound"]:
        """The round over processes of these numbers of environments: an episode goes to the process of
        its transfer (transfer i: process i mod their number) while it has room, else to the first with
        room, so that each process warms up its share of the transfers' retimers and previews; where an
        episode runs does not change it."""
        parts: list[list[int]] = [[] for _ in capacities]
        overflow = []
        for slot, spec in self.specs.items():
            home = spec.transfer % len(parts)
            (parts[home] if len(parts[home]) < capacities[home] else overflow).append(slot)
        for slot in overflow:
            next(part for part, room in zip(parts, capacities) if len(part) < room).append(slot)
        return [
            ActingRound(
                {s: self.specs[s] for s in part},
                {s: self.seeds[s] for s in part},
                self.epsilon,
                self.weights,
                self.action_blocks,
            )
            for part in parts
        ]


class _Lazy(Sequence[T]):
    """``make(i)`` for i in range(n), each made on first use and kept."""

    def __init__(self, n: int, make: Callable[[int], T]) -> None:
        self._items: list[T | None] = [None] * n
        self._make = make

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, i):  # type: ignore[no-untyped-def, override]
        item = self._items[i]
        if item is None:
            item = self._items[i] = self._make(i)
        return item


class PoolRuntime:
    """What every environment of one process shares about the pool: retimers, planned segment
    durations and, with the preview, one :class:`PlanPreview` per transfer; each made when an episode
    first needs it."""

    def __init__(
        self, transfers: list[Transfer], kinematics: Plant | None, limit_n: float, actions: ActionSpace
    ) -> None:
        self.transfers = transfers
        n = len(transfers)
        self.retimers: Sequence[Retimer] = _Lazy(n, lambda i: self.transfers[i].retimer())
        self.planned_segment_times: Sequence[np.ndarray] = _Lazy(
            n, lambda i: np.diff(self.retimers[i].original.t_grid[self.retimers[i].original.knot_index])
        )
        self.previews: Sequence[PlanPreview] | None = (
            _Lazy(n, lambda i: PlanPreview(kinematics, self.retimers[i], limit_n, actions))
            if kinematics is not None
            else None
        )


class TransferEnv:
    """One environment: a strut plant executing the pool's transfers one waypoint at a time."""

    def __init__(self, cell: Cell, runtime: PoolRuntime, plant: StrutPlant, rigid: StrutPlant | None = None) -> None:
        self.runtime, self.plant, self.rigid, self.kinematics = runtime, plant, rigid, cell.plant
        self.settings, self.train, self.actions = cell.settings, cell.recipe.train, cell.actions
        self.shaping = Shaping.of(cell)
        self.run: Execution | None = None
        self.spec: EpisodeSpec | None = None
        self.observer: ObservationBuilder | None = None
        self.actions_taken: list[int] = []
        self.observations: list[np.ndarray] = []
        self.rewards: list[float] = []  # r_k of each segment run so far
        self.violated: list[bool] = []  # whether each segment run so far exceeded the violation limit

    def observe(self) -> np.ndarray:
        """The observation at the current waypoint: 24 features (+ preview)."""
        assert self.run is not None and self.observer is not None
        return self.observer.observe(self.run.k, self.run.observation)

    def _plant(self, draw: PlantDraw | None) -> StrutPlant:
        """The plant of the episode's draw (the recipe's plant as it is without one)."""
        if draw is None:
            return self.plant
        if draw.rigid:
            assert self.rigid is not None
            return self.rigid
        assert isinstance(self.plant, FmuStrutPlant)
        self.plant.set_episode_parameters(draw.fmu_parameters(self.plant))
        return self.plant

    def reset(self, spec: EpisodeSpec) -> np.ndarray:
        transfer = self.runtime.transfers[spec.transfer]
        self.spec, self.actions_taken, self.rewards, self.violated = spec, [], [], []
        timing: TimingSource
        if self.train.method == "shear-budget":
            planned = self.runtime.planned_segment_times[spec.transfer]
            timing = ShearBudgetPlan(
                transfer,
                self.kinematics,
                self.settings.violation_n,
                self.actions,
                planned,
                self.shaping,
                dt=self.settings.dt,
            )
            self.observer = ObservationBuilder(self.settings.feature_mask, timing)
        else:
            timing = RetimedTiming(self.runtime.retimers[spec.transfer])
            previews = self.runtime.previews
            self.observer = ObservationBuilder(
                self.settings.feature_mask, previews[spec.transfer] if previews is not None else None
            )
        plant = self._plant(spec.plant)
        self.run = Execution(timing, plant, spec.payload, transfer.q_start, self.settings, spec.seed, keep_ticks=False)
        self.observations = [self.observe()]
        return self.observations[-1]

    def step(self, action: int) -> tuple[np.ndarray, EpisodeResult | None]:
        """Apply ``action`` at the current waypoint; the next observation, and the result when done
        (the segment's reward is ``rewards[-1]``)."""
        start_s = self.run_segment(action)
        return self.conclude(start_s)

    def run_segment(self, action: int) -> float:
        """The first half of :meth:`step`: run the segment of ``action``; the time it started at, s."""
        assert self.run is not None and self.observer is not None
        scale = self.actions.scale(action)
        start_s = self.run.time_s
        self.observer.advance(self.run.k, scale)
        self.violated.append(self.run.step(scale))
        self.actions_taken.append(int(action))
        return start_s

    def upcoming_plan(self) -> tuple[PlanPreview, int, float] | None:
        """Between the halves of :meth:`step`: the (preview, waypoint, path velocity) the next observation
        plans (None without a plan preview or at the end), for :func:`~evoplan_cli.learning.preview.prefetch`."""
        assert self.run is not None and self.observer is not None
        preview = self.observer.preview
        if self.run.done or not isinstance(preview, PlanPreview):
            return None
        return preview, self.run.k, self.observer.sdot

    def conclude(self, start_s: float) -> tuple[np.ndarray, EpisodeResult | None]:
        """The second half of :meth:`step` (the segment started at ``start_s``, s): reward, next observation."""
        assert self.run is not None
        violated = self.violated[-1]
        if not self.run.done:
            self.rewards.append(self.reward(violated, self.run.time_s - start_s, None))
            self.observations.append(self.observe())
            return self.observations[-1], None
        outcome = self.run.outcome()
        self.rewards.append(self.reward(violated, outcome.executed_time_s - start_s, outcome))
        return self.observations[-1], self.result(outcome)

    def reward(self, violated: bool, segment_s: float, end: Outcome | None) -> float:
        """r_k of the segment just run (module docstring): ``segment_s`` its duration (s), ``end`` the
        episode if it ended there."""
        assert self.spec is not None
        train, planned = self.train, self.runtime.planned_segment_times[self.spec.transfer]
        planned_s = float(planned.sum())
        reward = -train.violation_penalty * float(violated)
        if train.time_reward == "per_waypoint":
            reward -= (segment_s - float(planned[len(self.rewards)])) / planned_s
        if end is not None and end.dropped:
            reward -= train.drop_penalty
        elif end is not None and train.time_reward == "final":
            reward += planned_s / end.executed_time_s - 1.0
        return reward

    def result(self, outcome: Outcome) -> EpisodeResult:
        assert self.spec is not None
        planned = self.runtime.planned_segment_times[self.spec.transfer]
        return EpisodeResult(
            spec=self.spec,
            observations=np.array(self.observations, dtype=np.float32),
            actions=np.array(self.actions_taken, dtype=np.int64),
            rewards=np.array(self.rewards, dtype=np.float32),
            violated=outcome.segment_violated.copy(),
            waypoint_times=outcome.waypoint_times.copy(),
            dropped=outcome.dropped,
            executed_time_s=outcome.executed_time_s,
            planned_time_s=float(planned.sum()),
            peak_shear_n=outcome.peak_shear,
        )


class EnvGroup:
    """Some environment slots, all in one process, sharing one :class:`PoolRuntime`; each slot has
    its own strut plant from the cell."""

    def __init__(self, slots: list[int], cell: Cell) -> None:
        self.cell = cell
        cfg = cell.recipe.train
        self.kinematics = cell.plant if cfg.plan_preview and cfg.method == "proposed" else None
        self.plants = {slot: cell.strut_plant() for slot in slots}
        rigid = cfg.randomize is not None and cfg.randomize.rigid_share > 0
        self.rigid = {slot: cell.strut_plant(PlantSection()) if rigid else None for slot in slots}
        self.envs: dict[int, TransferEnv] = {}

    def load(self, job: tuple[list[Transfer], list[int]]) -> dict[int, np.ndarray]:
        """Use the transfers ``job[0]`` from now on; the shear profiles at the largest reduction of those
        numbered ``job[1]`` (:class:`~evoplan_cli.learning.transfers.TransferPool`), from this process's retimers."""
        transfers, profiled = job
        runtime = PoolRuntime(transfers, self.kinematics, self.cell.settings.violation_n, self.cell.actions)
        self.envs = {
            slot: TransferEnv(self.cell, runtime, plant, self.rigid[slot]) for slot, plant in self.plants.items()
        }
        return {i: slowest_shear_profile(self.cell, runtime.retimers[i]) for i in profiled}

    def reset(self, specs: dict[int, EpisodeSpec]) -> dict[int, np.ndarray]:
        return {slot: self.envs[slot].reset(spec) for slot, spec in specs.items()}

    def step(self, actions: dict[int, int]) -> dict[int, tuple[np.ndarray, EpisodeResult | None]]:
        return _step_together(self.envs, actions)

    def plan(self, job: tuple[Recipe, list[int]]) -> list[PlannedTransfer]:
        """The pool queries ``job[1]`` of the planning recipe ``job[0]`` (:meth:`VecEnv.plan_pool`)."""
        recipe, plan_ids = job
        return TransferPlanner(recipe, self.cell.plant).queries(plan_ids)

    def run_episodes(self, job: ActingRound) -> dict[int, EpisodeResult]:
        """The round's episodes, stepped together, each slot epsilon-greedy on the round's network with
        its own generator (two draws per decision: whether to explore, and the random action)."""
        n_actions = len(self.cell.actions)
        network = ActorNetwork(job.weights, n_actions, job.action_blocks)
        rngs = {slot: np.random.default_rng(seed) for slot, seed in job.seeds.items()}
        envs = dict(zip(job.specs, self.envs.values()))  # any environment of this process runs any slot
        observations = {slot: envs[slot].reset(spec) for slot, spec in job.specs.items()}
        states = {slot: network.initial_state() for slot in job.specs}
        results: dict[int, EpisodeResult] = {}
        while len(results) < len(job.specs):
            chosen = {}
            for slot in job.specs:
                if slot in results:
                    continue
                q, states[slot] = network.step(observations[slot], states[slot])
                explore, random_action = rngs[slot].random() < job.epsilon, int(rngs[slot].integers(n_actions))
                chosen[slot] = random_action if explore else int(np.argmax(q))
            for slot, (observation, result) in _step_together(envs, chosen).items():
                observations[slot] = observation
                if result is not None:
                    results[slot] = result
        return results


def _step_together(
    envs: dict[int, TransferEnv], actions: dict[int, int]
) -> dict[int, tuple[np.ndarray, EpisodeResult | None]]:
    """:meth:`TransferEnv.step` in the environment of every slot of ``actions``, the plan previews of the
    next observations computed together (:func:`~evoplan_cli.learning.preview.prefetch`)."""
    started = {slot: envs[slot].run_segment(action) for slot, action in actions.items()}
    prefetch([plan for slot in started if (plan := envs[slot].upcoming_plan()) is not None])
    return {slot: envs[slot].conclude(start_s) for slot, start_s in started.items()}


def _worker(connection, slots: list[int], cell: Cell, parent_pid: int) -> None:
    """A simulation process: runs commands on its :class:`EnvGroup` until told to close (the cell
    arrives as its recipe and is rebuilt here). Replies ``("ok", value)``, or ``("error", exception)``
    once and ends: the parent raises it (an exception that does not pickle as a :class:`RunFailure`)."""
    die_with_parent(parent_pid)
    os.nice(WORKER_NICENESS)
    try:
        group = EnvGroup(slots, cell)
        while True:
            command, argument = connection.recv()
            if command == "close":
                return
            connection.send(("ok", getattr(group, command)(argument)))
    except EOFError:  # the parent closed its end: nothing to report to
        return
    except Exception as e:
        try:
            pickle.loads(pickle.dumps(e))
        except Exception:
            e = RunFailure(f"a training environment worker failed: {type(e).__name__}: {e}")
        connection.send(("error", e))


def _stop_workers(connections: list, processes: list) -> None:
    """Tell every worker to close; kill those still running a second later."""
    for connection in connections:
        try:
            connection.send(("close", None))
        except OSError:  # a dead worker
            pass
    for connection, process in zip(connections, processes):
        process.join(timeout=1)
        if process.is_alive():
            process.kill()
            process.join()
        connection.close()


class VecEnv:
    """``n_envs`` environments stepped in lock-step, in this process (``workers`` = 0) or in worker
    processes (slot i in worker i mod workers). Every call takes and returns dicts keyed by slot.

    An exception in a worker is raised here as itself (the same one line and exit code as with
    ``workers`` = 0); a worker that dies is a :class:`RunFailure`; either way the others are stopped.
    The workers stop at :meth:`close`, or when this object is collected (an exception on the way)."""

    def __init__(self, n_envs: int, cell: Cell, workers: int = 0) -> None:
        self.n_envs = n_envs
        self.workers = min(workers, n_envs)
        self._jobs: deque[ActingRound] = deque()  # in-process: the rounds started and not yet finished
        self._planning: tuple[Recipe, Progress] | None = None  # the pool the workers are planning
        if self.workers == 0:
            self.local = EnvGroup(list(range(n_envs)), cell)
            return
        context = multiprocessing.get_context("spawn")  # fresh interpreters: no forked torch state
        self.connections, self.processes = [], []
        for w in range(self.workers):
            ours, theirs = context.Pipe()
            slots = list(range(w, n_envs, self.workers))
            process = context.Process(target=_worker, args=(theirs, slots, cell, os.getpid()), daemon=True)
            with sigint_ignored_by_children():
                process.start()
            theirs.close()  # the worker's end lives in the worker only: its death ends our recv()
            self.connections.append(ours)
            self.processes.append(process)
        self._stop = weakref.finalize(self, _stop_workers, self.connections, self.processes)

    def _gather(self) -> list:
        """Every worker's reply, in worker order; the first failure raised after stopping the workers."""
        replies = []
        for connection, process in zip(self.connections, self.processes):
            try:
                replies.append(connection.recv())
            except (EOFError, OSError):
                process.join(timeout=1)
                replies.append(("died", process.exitcode))
        for status, value in replies:
            if status != "ok":
                self.close()
                if status == "error":
                    raise value
                raise RunFailure(
                    f"a training environment worker process died (exit code {value}: killed, or out of memory);"
                    " rerun, or with --set train.workers=0 (in-process)"
                )
        return [value for _, value in replies]

    def _send(self, messages: list[tuple[str, object]]) -> None:
        for connection, message in zip(self.connections, messages):
            try:
                connection.send(message)
            except OSError:  # a dead worker: _gather reports it
                pass

    def _call(self, command: str, argument: dict) -> dict:
        if self.workers == 0:
            return getattr(self.local, command)(argument)
        self._send(
            [(command, {s: v for s, v in argument.items() if s % self.workers == w}) for w in range(self.workers)]
        )
        merged: dict = {}
        for part in self._gather():
            merged |= part
        return merged

    def start_planning(self, recipe: Recipe) -> None:
        """Start planning the pool of the planning recipe in the workers (query i in worker i mod
        ``workers``) and return at once, e.g. to import torch meanwhile; :meth:`plan_pool` gathers it.
        In-process nothing starts."""
        if self.workers == 0:
            return
        ids = list(range(recipe.planning.queries))
        self._send([("plan", (recipe, ids[w :: self.workers])) for w in range(self.workers)])
        self._planning = (recipe, Progress("plan", recipe.planning.queries, "queries"))

    def plan_pool(self, recipe: Recipe) -> list[PlannedTransfer]:
        """Every query of the planning recipe, in plan_id order, planned in the workers (started by
        :meth:`start_planning` or now; in-process one after the other): the same plans either way."""
        if self.workers == 0:
            return TransferPlanner(recipe, self.local.cell.plant).pool()
        if self._planning is None or self._planning[0] != recipe:
            self.start_planning(recipe)
        assert self._planning is not None
        bar, self._planning = self._planning[1], None
        planned = sorted((tr for part in self._gather() for tr in part), key=lambda tr: tr.plan_id)
        bar.update(len(planned))
        bar.close()
        return planned

    def load(self, transfers: list[Transfer]) -> TransferPool:
        """Use these transfers from now on (every episode's ``spec.transfer`` indexes them); their pool, whose
        shear profiles the workers compute (transfer i in worker i mod ``workers``, the one its episodes run in)."""
        numbers = list(range(len(transfers)))
        if self.workers == 0:
            profiles = self.local.load((transfers, numbers))
        else:
            self._send([("load", (transfers, numbers[w :: self.workers])) for w in range(self.workers)])
            profiles = {i: profile for part in self._gather() for i, profile in part.items()}
        return TransferPool(transfers, [profiles[i] for i in numbers])

    def reset(self, specs: dict[int, EpisodeSpec]) -> dict[int, np.ndarray]:
        return self._call("reset", specs)

    def step(self, actions: dict[int, int]) -> dict[int, tuple[np.ndarray, EpisodeResult | None]]:
        return self._call("step", actions)

    def start_episodes(self, job: ActingRound) -> None:
        """Start the round's episodes in the workers (:meth:`EnvGroup.run_episodes`) and return at once; a
        worker still busy with an earlier round runs it next. In-process they run in :meth:`finish_episodes`."""
        if self.workers == 0:
            self._jobs.append(job)
            return
        capacities = [len(range(w, self.n_envs, self.workers)) for w in range(self.workers)]
        self._send([("run_episodes", part) for part in job.split(capacities)])

    def finish_episodes(self) -> dict[int, EpisodeResult]:
        """The episodes of the earliest round started and not yet finished, by slot."""
        if self.workers == 0:
            return self.local.run_episodes(self._jobs.popleft())
        merged: dict = {}
        for part in self._gather():
            merged |= part
        return merged

    def close(self) -> None:
        """Stop the workers (those that do not end within a second are killed); idempotent."""
        if self.workers:
            self._stop()
