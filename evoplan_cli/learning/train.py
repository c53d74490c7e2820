"""The learning stage (`evoplan train`), top to bottom: a recurrent DQN on waypoint-level episodes.

1. Seeds: torch, the episode sampler and the action/replay generator all derive from the training
   seed; torch runs deterministic algorithms on a fixed number of CPU threads.
2. The :class:`TrainingState`: the online and target Q-networks (:mod:`~evoplan_cli.learning.agent`),
   Adam, the episode replay, the counters and every generator. With ``--resume`` all of it comes from
   the last checkpoint (:meth:`TrainingState.load_state_dict`), so the run ends with the weights an
   uninterrupted run has.
3. The RRT pool, planned once and cached in ``<run>/pools`` (:mod:`~evoplan_cli.learning.transfers`),
   and ``n_envs`` environments (:mod:`~evoplan_cli.learning.env`), in this process or in workers.
   A fresh run fixes the observation normaliser from ``normalizer_episodes`` random-policy episodes.
4. Rounds until ``train.episodes``: :func:`collect` one episode in each environment, stepped in
   lock-step with one batched forward pass per waypoint (epsilon-greedy); :func:`update` adds them
   to the replay and takes the gradient steps that ``updates_per_episode`` allows (double DQN,
   gradient clipping), the target network copied every ``target_update_every`` steps; the episodes
   go to the :class:`TrainingLog` (log and steps datasets); :func:`checkpoint` (datasets and state,
   into ``checkpoints/``) once ``checkpoint_every`` more episodes are done. With ``train.actors`` the
   environments run the round's whole episodes on a numpy copy of the network (:func:`acting_round`)
   while this process takes the previous round's gradient steps, then starts the next round at once
   (:func:`may_start_ahead`), so the actors do not wait for this process and act with weights one round
   old; before a checkpoint the round's own steps are taken at once and no round is started ahead, so a
   checkpoint holds no step still due (a resumed run continues exactly).
5. Outputs in the run folder, published together at the end (:func:`~evoplan_cli.data.publish`, with
   ``meta/manifest.json``; until then the previous run's stay as they were): ``model.pt`` (weights with
   the normaliser, feature names and mask, recipe, code version), ``train_log.parquet`` (one row per
   episode), ``steps.parquet`` (one row per decision, LeRobot columns), ``meta/info.json``; beside
   them ``checkpoints/`` (the states and the datasets as of the last one) and ``pools/``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch

from evoplan_cli import __version__
from evoplan_cli.cell import Cell
from evoplan_cli.data import atomic_write, publish, table_from_columns, write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.learning.agent import EpisodeReplay, QNetwork, epsilon_at, td_loss
from evoplan_cli.learning.budget import Shaping, observation_layout
from evoplan_cli.learning.env import ActingRound, EpisodeResult, EpisodeSampler, PlantDraw, VecEnv, training_seed
from evoplan_cli.learning.policy import MODEL_FILE, MODEL_FORMAT, model_metadata, rl_missing
from evoplan_cli.learning.transfers import TransferPool, pool_transfers
from evoplan_cli.progress import Progress
from evoplan_cli.recipe import Recipe, TrainSection
from evoplan_cli.timing.actions import ActionSpace

CHECKPOINTS = "checkpoints"
KEEP_CHECKPOINTS = 2
TRAIN_LOG_SCHEMA = pa.schema(
    [
        ("episode_index", pa.int64()),
        ("pool", pa.int64()),
        ("transfer", pa.string()),
        ("obstacle_height_m", pa.float64()),
        ("mass_kg", pa.float64()),
        ("com_offset_m", pa.list_(pa.float64())),
        ("return", pa.float64()),
        ("violations", pa.int64()),
        ("dropped", pa.bool_()),
        ("time_ratio", pa.float64()),
        ("executed_time_s", pa.float64()),
        ("planned_time_s", pa.float64()),
        ("peak_fx_n", pa.float64()),
        ("peak_fy_n", pa.float64()),
        ("mean_scale", pa.float64()),
        ("plant_rigid", pa.bool_()),  # train.randomize draws (null without): the rigid strut instead of the FMU
        ("stiffness_factor", pa.float64()),
        ("damping_factor", pa.float64()),
        ("friction_coefficient", pa.float64()),
        ("force_noise_std_n", pa.float64()),
        ("sensor_cutoff_hz", pa.float64()),
        ("epsilon", pa.float64()),
        ("loss", pa.float64()),
        ("wall_time_s", pa.float64()),
    ]
)
STEPS_SCHEMA = pa.schema(
    [
        ("index", pa.int64()),
        ("episode_index", pa.int64()),
        ("frame_index", pa.int64()),
        ("timestamp", pa.float32()),
        ("observation.state", pa.list_(pa.float32())),
        ("action", pa.int64()),
        ("next.reward", pa.float32()),
        ("next.done", pa.bool_()),
    ]
)

RoundCallback = Callable[[int], None]


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def _set_rng_state(rng: np.random.Generator, text: str) -> None:
    rng.bit_generator.state = json.loads(text)


# --- the training state --------------------------------------------------------------------------


class TrainingState:
    """Everything a checkpoint restores: networks, optimiser, replay, counters and every generator
    (the episode sampler's, the epsilon-greedy and replay generator, torch's)."""

    def __init__(self, cell: Cell, names: tuple[str, ...], seed: int) -> None:
        cfg = cell.recipe.train
        blocks = observation_layout(cfg.method, cfg.plan_preview, cell.actions, cfg.stiffness_test)[1]
        self.online, self.target = (QNetwork(len(names), cfg.hidden_size, cell.actions, blocks) for _ in range(2))
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=cfg.lr, fused=True)  # one kernel per step
        self.replay = EpisodeReplay(cfg.replay_episodes)
        self.sampler = EpisodeSampler(cfg, cell.settings.violation_n, seed)
        self.rng = np.random.default_rng([seed, 1])  # epsilon-greedy and replay sampling
        self.actions = cell.actions
        self.episodes = self.updates = self.pool_index = 0
        self.wall_time_s = 0.0  # training time so far, over every resumed part of the run

    def state_dict(self) -> dict:
        return {
            "episodes": self.episodes,
            "updates": self.updates,
            "pool_index": self.pool_index,
            "wall_time_s": self.wall_time_s,
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "replay": self.replay.state_dict(),
            "sampler_rng": _rng_state(self.sampler.rng),
            "rng": _rng_state(self.rng),
            "torch_rng": torch.get_rng_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a :meth:`state_dict`; KeyError if a key is missing, RuntimeError or ValueError if
        the weights do not fit the networks."""
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.replay.load_state_dict(state["replay"])
        self.episodes, self.updates = int(state["episodes"]), int(state["updates"])
        self.pool_index, self.wall_time_s = int(state["pool_index"]), float(state["wall_time_s"])
        _set_rng_state(self.sampler.rng, state["sampler_rng"])
        _set_rng_state(self.rng, state["rng"])
        torch.set_rng_state(state["torch_rng"])


# --- collect and update --------------------------------------------------------------------------


def collect(
    envs: VecEnv,
    online: QNetwork,
    sampler: EpisodeSampler,
    pool: TransferPool,
    n: int,
    epsilon: float,
    rng: np.random.Generator,
    actions: ActionSpace,
) -> list[EpisodeResult]:
    """One episode in each of the first ``n`` environments, one batched forward pass per waypoint.

    Environments that are done keep their slot (their actions are ignored), so every step draws the
    same random numbers whatever the episode lengths.
    """
    observations = envs.reset({slot: sampler.sample(pool) for slot in range(n)})
    batch = np.stack([observations[slot] for slot in range(n)]).astype(np.float32)
    state, results = None, {}
    while len(results) < n:
        with torch.no_grad():
            q, state = online(torch.from_numpy(batch)[:, None, :], state)
        greedy = q[:, 0].argmax(dim=1).numpy()
        explore = rng.random(n) < epsilon
        chosen = np.where(explore, rng.integers(len(actions), size=n), greedy)
        stepped = envs.step({slot: int(chosen[slot]) for slot in range(n) if slot not in results})
        for slot, (observation, result) in stepped.items():
            batch[slot] = observation
            if result is not None:
                results[slot] = result
    return [results[slot] for slot in range(n)]


def actor_weights(network: QNetwork) -> dict[str, np.ndarray]:
    """The network's ``state_dict`` as numpy arrays, for :class:`~evoplan_cli.learning.actor.ActorNetwork`."""
    return {key: value.detach().numpy().copy() for key, value in network.state_dict().items()}


def acting_round(state: TrainingState, pool: TransferPool, n: int, epsilon: float) -> ActingRound:
    """The next ``n`` episodes (the sampler's draws, in slot order), one exploration seed per slot (from
    ``state.rng``) and the online network's current weights."""
    specs = {slot: state.sampler.sample(pool) for slot in range(n)}
    seeds = state.rng.integers(2**63 - 1, size=n)
    seeds_by_slot = {slot: int(seed) for slot, seed in enumerate(seeds)}
    return ActingRound(specs, seeds_by_slot, epsilon, actor_weights(state.online), state.online.action_blocks)


def fix_normalizer(
    state: TrainingState, envs: VecEnv, pool: TransferPool, cfg: TrainSection, actions: ActionSpace
) -> None:
    """The observation normaliser from ``normalizer_episodes`` random-policy episodes; the target
    network starts as a copy of the online one."""
    rounds: list[list[EpisodeResult]] = []
    while sum(len(r) for r in rounds) < cfg.normalizer_episodes:
        n = min(cfg.n_envs, cfg.normalizer_episodes - sum(len(r) for r in rounds))
        if cfg.actors:
            envs.start_episodes(acting_round(state, pool, n, 1.0))
            rounds.append([r for _, r in sorted(envs.finish_episodes().items())])
        else:
            rounds.append(collect(envs, state.online, state.sampler, pool, n, 1.0, state.rng, actions))
    state.online.set_normalizer(np.concatenate([r.observations for batch in rounds for r in batch]))
    state.target.load_state_dict(state.online.state_dict())


def update(state: TrainingState, results: list[EpisodeResult], cfg: TrainSection, episodes: int) -> list[float]:
    """Add a round's episodes to the replay, then take the gradient steps that ``updates_per_episode``
    allows once ``episodes`` (these included) count (double DQN, gradient clipping, target copies); the
    loss of each step."""
    for result in results:
        state.replay.add(result.observations, result.actions, result.rewards)
    due = int(cfg.updates_per_episode * max(0, episodes - cfg.learning_starts)) - state.updates
    losses = []
    for _ in range(max(0, due)):
        loss = td_loss(
            state.online, state.target, state.replay.sample(state.rng, cfg.batch_size), cfg.gamma, cfg.n_step
        )
        state.optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(state.online.parameters(), cfg.grad_clip, foreach=True)
        state.optimizer.step()
        state.updates += 1
        if state.updates % cfg.target_update_every == 0:
            state.target.load_state_dict(state.online.state_dict())
        losses.append(loss.item())
    return losses


# --- datasets ------------------------------------------------------------------------------------


def log_row(
    index: int,
    result: EpisodeResult,
    pool_index: int,
    pool: TransferPool,
    epsilon: float,
    loss: float,
    wall_time_s: float,
    actions: ActionSpace,
) -> dict:
    """The episode's row of ``train_log.parquet``."""
    transfer = pool.transfers[result.spec.transfer]
    return {
        "episode_index": index,
        "pool": pool_index,
        "transfer": transfer.name,
        "obstacle_height_m": transfer.obstacle_height_m,
        "mass_kg": result.spec.payload.mass_kg,
        "com_offset_m": list(result.spec.payload.com_offset_m),
        "return": float(result.rewards.sum()),
        "violations": int(result.violated.sum()),
        "dropped": result.dropped,
        "time_ratio": result.time_ratio,
        "executed_time_s": result.executed_time_s,
        "planned_time_s": result.planned_time_s,
        "peak_fx_n": float(result.peak_shear_n[0]),
        "peak_fy_n": float(result.peak_shear_n[1]),
        "mean_scale": float(actions.scales[result.actions].mean()),
        **draw_columns(result.spec.plant),
        "epsilon": epsilon,
        "loss": loss,
        "wall_time_s": wall_time_s,
    }


def draw_columns(draw: PlantDraw | None) -> dict:
    """The plant-draw columns of a ``train_log.parquet`` row (None without ``train.randomize``)."""
    names = [field.name for field in dataclasses.fields(PlantDraw)]
    if draw is None:
        return {f"plant_{n}" if n == "rigid" else n: None for n in names}
    return {f"plant_{n}" if n == "rigid" else n: getattr(draw, n) for n in names}


def steps_table(first_index: int, first_episode: int, results: list[EpisodeResult]) -> pa.Table:
    """The decisions of consecutive episodes as ``steps.parquet`` rows (LeRobot columns)."""
    lengths = [len(r.actions) for r in results]
    done = [np.arange(n) == n - 1 for n in lengths]
    columns = {
        "index": first_index + np.arange(sum(lengths)),
        "episode_index": np.repeat(first_episode + np.arange(len(results)), lengths),
        "frame_index": np.concatenate([np.arange(n) for n in lengths]),
        "timestamp": np.concatenate([r.waypoint_times for r in results]).astype(np.float32),
        "observation.state": np.concatenate([r.observations for r in results]).astype(np.float32),
        "action": np.concatenate([r.actions for r in results]),
        "next.reward": np.concatenate([r.rewards for r in results]).astype(np.float32),
        "next.done": np.concatenate(done),
    }
    return table_from_columns(columns, STEPS_SCHEMA)


def _read_prefix(path: Path, schema: pa.Schema, episodes: int) -> pa.Table:
    """The rows of the first ``episodes`` episodes of a dataset written before a checkpoint."""
    try:
        table = pq.read_table(path, schema=schema)
    except (OSError, pa.ArrowException) as e:
        raise InputError(f"{path}: cannot resume, unreadable ({type(e).__name__})") from None
    kept = table.filter(pc.less(table["episode_index"], episodes))
    if len(kept) and kept["episode_index"][-1].as_py() != episodes - 1:
        raise InputError(f"{path}: cannot resume, it holds fewer episodes than the checkpoint ({episodes})")
    return kept


class TrainingLog:
    """The run's datasets as they grow: ``train_log.parquet`` (one row per episode) and
    ``steps.parquet`` (one row per decision), written into ``checkpoints/`` with every checkpoint and
    into the run folder's result at the end."""

    def __init__(self, rows: list[dict] | None = None, steps: list[pa.Table] | None = None) -> None:
        self.rows, self.steps = rows or [], steps or []

    @classmethod
    def resumed(cls, run_dir: Path, episodes: int) -> "TrainingLog":
        """The datasets of the first ``episodes`` episodes, as the last checkpoint wrote them."""
        folder = run_dir / CHECKPOINTS
        rows = _read_prefix(folder / "train_log.parquet", TRAIN_LOG_SCHEMA, episodes).to_pylist()
        return cls(rows, [_read_prefix(folder / "steps.parquet", STEPS_SCHEMA, episodes)])

    def record(
        self, state: TrainingState, results: list[EpisodeResult], pool: TransferPool, epsilon: float, loss: float
    ) -> None:
        """A round's episodes, numbered from ``state.episodes`` (the episodes before the round)."""
        first, actions = state.episodes, state.actions
        self.steps.append(steps_table(sum(len(t) for t in self.steps), first, results))
        self.rows.extend(
            log_row(first + i, r, state.pool_index, pool, epsilon, loss, state.wall_time_s, actions)
            for i, r in enumerate(results)
        )

    def write(self, folder: Path) -> None:
        self.steps = [pa.concat_tables(self.steps)]
        write_table(folder / "train_log.parquet", self.rows, TRAIN_LOG_SCHEMA)
        write_table(folder / "steps.parquet", self.steps[0])


# --- checkpoints ---------------------------------------------------------------------------------


def _recipe_json(recipe: Recipe) -> str:
    return json.dumps(recipe.model_dump(mode="json"), sort_keys=True)


def _first_difference(old: object, new: object, where: str = "") -> str | None:
    """The dotted key of the first difference between two recipe dumps (None if equal)."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            found = _first_difference(old.get(key), new.get(key), f"{where}.{key}" if where else key)
            if found:
                return found
        return None
    return None if old == new else where


def latest_checkpoint(run_dir: Path) -> Path | None:
    paths = sorted((run_dir / CHECKPOINTS).glob("episode-*.pt"))
    return paths[-1] if paths else None


def restore(state: TrainingState, path: Path, recipe: Recipe, names: tuple[str, ...]) -> None:
    """Restore ``state`` from the checkpoint ``path`` of a run of this recipe (``train.episodes`` may
    differ: a run can be extended) whose networks observe ``names``."""
    corrupt = f"{path}: corrupt checkpoint ({{}}); delete it or train without --resume"
    try:
        contents = torch.load(path, weights_only=True)
        stored, stored_names = json.loads(contents["recipe"]), tuple(contents["feature_names"])
    except Exception as e:
        raise InputError(corrupt.format(type(e).__name__)) from None
    current = json.loads(_recipe_json(recipe))
    for dump in (stored, current):  # a run can be extended; its TensorBoard logging changes nothing learned
        dump["train"].pop("episodes")
        dump["train"].pop("tensorboard", None)
    key = _first_difference(stored, current)
    if key is not None:
        raise InputError(f"{recipe.source}: {key}: differs from the run being resumed ({path})")
    if stored_names != names:
        raise InputError(
            f"{path}: the checkpoint observes {len(stored_names)} features, this code gives {len(names)}: "
            "train without --resume"
        )
    try:
        state.load_state_dict(contents)
    except KeyError:
        raise InputError(corrupt.format("KeyError")) from None
    except (RuntimeError, ValueError) as e:
        raise InputError(f"{path}: does not fit this network ({str(e).splitlines()[0]})") from None


def clear_checkpoints(run_dir: Path) -> None:
    """Remove the checkpoints of an earlier run in ``run_dir`` (a fresh run starts here)."""
    for stale in (run_dir / CHECKPOINTS).glob("episode-*.pt"):
        stale.unlink()


def checkpoint(run_dir: Path, state: TrainingState, log: TrainingLog, recipe: Recipe, names: tuple[str, ...]) -> Path:
    """Write the datasets into ``checkpoints/``, then save ``state`` there with the run's recipe and
    feature names; keep the last ``KEEP_CHECKPOINTS``."""
    log.write(run_dir / CHECKPOINTS)
    contents = {
        **state.state_dict(),
        "recipe": _recipe_json(recipe),
        "feature_names": list(names),
        "code_version": __version__,
    }
    path = run_dir / CHECKPOINTS / f"episode-{state.episodes:07d}.pt"
    atomic_write(path, lambda file: torch.save(contents, file))
    for old in sorted((run_dir / CHECKPOINTS).glob("episode-*.pt"))[:-KEEP_CHECKPOINTS]:
        old.unlink()
    return path


def write_model(run_dir: Path, state: TrainingState, cell: Cell, names: tuple[str, ...]) -> None:
    """``model.pt`` and ``meta/info.json`` of the finished run (into ``run_dir``: the staging folder)."""
    contents = model_contents(state.online, cell, names)
    atomic_write(run_dir / MODEL_FILE, lambda file: torch.save(contents, file))
    write_meta(
        run_dir,
        cell.recipe,
        names,
        tables=["train_log.parquet", "steps.parquet"],
        model=MODEL_FILE,
        episodes=state.episodes,
        updates=state.updates,
        action_scales=cell.actions.scales.tolist(),
    )


def model_contents(online: QNetwork, cell: Cell, names: tuple[str, ...]) -> dict:
    """What ``model.pt`` holds (read back by :class:`~evoplan_cli.learning.policy.LearnedPolicy`)."""
    return {
        **model_metadata(cell, names),
        "format": MODEL_FORMAT,
        "algorithm": "lstm-dqn",
        "state_dict": online.state_dict(),
        "hidden_size": cell.recipe.train.hidden_size,
        "method": cell.recipe.train.method,
        "shaping": Shaping.of(cell).to_dict(),
    }


# --- TensorBoard ---------------------------------------------------------------------------------


TENSORBOARD = "tensorboard"


def tensorboard_writer(run_dir: Path, first_step: int):
    """A TensorBoard ``SummaryWriter`` on ``<run>/tensorboard``; events after ``first_step`` (a resumed run's
    checkpoint) from an earlier run are dropped."""
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(run_dir / TENSORBOARD), purge_step=first_step or None)


def log_round(writer, episodes: int, rows: list[dict]) -> None:
    """A round's scalars at step ``episodes`` (episodes done): its mean return, violating and dropped
    fractions, time ratio, epsilon and TD loss."""
    finished = [r["time_ratio"] for r in rows if not r["dropped"]]
    scalars = {
        "episode/return": np.mean([r["return"] for r in rows]),
        "episode/violating": np.mean([r["violations"] > 0 for r in rows]),
        "episode/dropped": np.mean([r["dropped"] for r in rows]),
        "train/epsilon": rows[-1]["epsilon"],
        "train/loss": rows[-1]["loss"],
    }
    if finished:
        scalars["episode/time_ratio"] = np.mean(finished)
    for tag, value in scalars.items():
        writer.add_scalar(tag, float(value), episodes)


# --- the training run ----------------------------------------------------------------------------


def may_start_ahead(after: int, cfg: TrainSection, next_checkpoint: int, pool_index: int) -> bool:
    """Whether the actors may start the round after the one under way, which ends with ``after`` episodes,
    before its results are in: not past the end, a checkpoint or a re-planning of the pool (the checkpoint
    then holds every round it started, and each round draws from its own pool)."""
    same_pool = not cfg.replan_every_episodes or after // cfg.replan_every_episodes == pool_index
    return after < min(cfg.episodes, next_checkpoint) and same_pool


def out_of_time(wall_time_s: float, cfg: TrainSection) -> bool:
    """Whether the run has spent its ``train.time_budget_s`` (s of training wall time; none: never)."""
    return cfg.time_budget_s is not None and wall_time_s >= cfg.time_budget_s


def train(
    cell: Cell,
    run_dir: Path,
    resume: bool = False,
    progress: bool | None = None,
    on_round: RoundCallback | None = None,
    envs: VecEnv | None = None,
) -> dict:
    """Train the cell's policy into ``run_dir``; returns the summary.

    ``progress``: False for none at all, else :class:`~evoplan_cli.progress.Progress` (a bar on a terminal,
    a summary line otherwise); ``on_round(episodes_done)`` is called after every round (after its
    checkpoint, if any). Scalars go to ``<run>/tensorboard`` with ``train.tensorboard``. ``envs``: the
    ``lstm-dqn`` environments (``train.n_envs`` of them, in ``train.workers`` processes), started by the
    caller before it imported torch so that the workers start meanwhile (default: started here); closed
    at the end.
    """
    if cell.recipe.train.algorithm != "lstm-dqn":  # a Stable-Baselines3 peer on the same environment
        try:
            from evoplan_cli.learning.sb3 import train_sb3
        except ImportError:
            raise InputError(f"{cell.recipe.source}: {rl_missing(cell.recipe.train.algorithm)}") from None
        return train_sb3(cell, Path(run_dir), resume=resume, on_round=on_round)
    recipe, cfg, actions = cell.recipe, cell.recipe.train, cell.actions
    run_dir, started = Path(run_dir), time.perf_counter()

    # 1. seeds and determinism; the environment workers start first (they build their plants meanwhile)
    envs = envs if envs is not None else VecEnv(cfg.n_envs, cell, cfg.workers)
    seed = training_seed(recipe)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(cfg.threads)

    # 2. the training state: fresh, or restored from the last checkpoint
    names = observation_layout(cfg.method, cfg.plan_preview, actions, cfg.stiffness_test)[0]
    state = TrainingState(cell, names, seed)
    resumed_from = latest_checkpoint(run_dir) if resume else None
    if resumed_from is not None:
        restore(state, resumed_from, recipe, names)
    wall_before = state.wall_time_s

    # 3. the transfer pool and the environments; a fresh run fixes the observation normaliser
    pool = envs.load(pool_transfers(run_dir, cell, seed, state.pool_index, envs.plan_pool))
    if resumed_from is not None:
        log = TrainingLog.resumed(run_dir, state.episodes)
    else:
        clear_checkpoints(run_dir)
        log = TrainingLog()
        fix_normalizer(state, envs, pool, cfg, actions)

    # 4. rounds: collect, update, log; a checkpoint every checkpoint_every episodes and at the end
    bar = Progress("train", cfg.episodes, "episodes", quiet=progress is False)
    bar.update(state.episodes)
    board = tensorboard_writer(run_dir, state.episodes) if cfg.tensorboard else None
    next_checkpoint = (state.episodes // cfg.checkpoint_every + 1) * cfg.checkpoint_every
    pending: list[EpisodeResult] = []  # actors: the last round's episodes, not yet learned from
    ahead = False  # actors: this round was started during the last one
    while state.episodes < cfg.episodes and not out_of_time(state.wall_time_s, cfg):
        if cfg.replan_every_episodes and state.episodes // cfg.replan_every_episodes != state.pool_index:
            state.pool_index = state.episodes // cfg.replan_every_episodes
            pool = envs.load(pool_transfers(run_dir, cell, seed, state.pool_index, envs.plan_pool))
        n, epsilon = min(cfg.n_envs, cfg.episodes - state.episodes), epsilon_at(state.episodes, cfg)
        if cfg.actors:  # the last round's gradient steps while the actors run this one
            if not ahead:
                envs.start_episodes(acting_round(state, pool, n, epsilon))
            losses = update(state, pending, cfg, state.episodes)
            after = state.episodes + n
            ahead = may_start_ahead(after, cfg, next_checkpoint, state.pool_index)
            if ahead:  # the actors go on to the next round without waiting for this process
                envs.start_episodes(
                    acting_round(state, pool, min(cfg.n_envs, cfg.episodes - after), epsilon_at(after, cfg))
                )
            pending = results = [r for _, r in sorted(envs.finish_episodes().items())]
        else:
            results = collect(envs, state.online, state.sampler, pool, n, epsilon, state.rng, actions)
            losses = update(state, results, cfg, state.episodes + n)
        state.wall_time_s = wall_before + time.perf_counter() - started
        last = state.episodes + n == cfg.episodes or out_of_time(state.wall_time_s, cfg)
        checkpointing = state.episodes + n >= next_checkpoint or last
        if pending and checkpointing:  # a checkpoint holds no step still due
            losses += update(state, pending, cfg, state.episodes + n)
            pending = []
        if ahead and last:  # out of time: the round started ahead is not part of the run
            envs.finish_episodes()
        loss = float(np.mean(losses)) if losses else float("nan")  # of the steps taken this round
        log.record(state, results, pool, epsilon, loss)
        state.episodes += n
        recent = log.rows[-100:]
        bar.update(state.episodes, ret=f"{np.mean([r['return'] for r in recent]):+.3f}", eps=f"{epsilon:.2f}")
        if board is not None:
            log_round(board, state.episodes, log.rows[-n:])
        if checkpointing:
            next_checkpoint = (state.episodes // cfg.checkpoint_every + 1) * cfg.checkpoint_every
            checkpoint(run_dir, state, log, recipe, names)
        if on_round is not None:
            on_round(state.episodes)
    envs.close()
    bar.close()
    if board is not None:
        board.close()

    # 5. outputs, published together: the previous run's stay until all of these are written
    with publish(run_dir) as staging:
        log.write(staging)
        write_model(staging, state, cell, names)
    wall = wall_before + time.perf_counter() - started
    return summarize(run_dir, log.rows, state.updates, wall, resumed_from is not None)


def summarize(run_dir: Path, logs: list[dict], updates: int, wall_time_s: float, resumed: bool) -> dict:
    """The run's summary; the figures are over the last tenth of the episodes (still epsilon-greedy)."""
    window = logs[-max(1, len(logs) // 10) :]
    finished = [r["time_ratio"] for r in window if not r["dropped"]]
    return {
        "run_dir": str(run_dir),
        "episodes": len(logs),
        "updates": updates,
        "resumed": resumed,
        "wall_time_s": wall_time_s,
        "episodes_per_s": len(logs) / max(wall_time_s, 1e-9),
        "window_episodes": len(window),
        "mean_return": float(np.mean([r["return"] for r in window])),
        "violation_rate": float(np.mean([r["violations"] > 0 for r in window])),
        "violations_per_episode": float(np.mean([r["violations"] for r in window])),
        "drop_rate": float(np.mean([r["dropped"] for r in window])),
        "mean_time_ratio": float(np.mean(finished)) if finished else float("nan"),
        "final_epsilon": window[-1]["epsilon"],
    }


def summary_text(summary: dict) -> str:
    return (
        f"trained {summary['episodes']} episodes ({summary['updates']} gradient steps) in {summary['wall_time_s']:.1f} s "
        f"({summary['episodes_per_s']:.1f} episodes/s); last {summary['window_episodes']}: mean return "
        f"{summary['mean_return']:+.3f}, {100 * summary['violation_rate']:.1f} % violating, "
        f"{100 * summary['drop_rate']:.1f} % dropped, time ratio {summary['mean_time_ratio']:.3f}; "
        f"wrote {summary['run_dir']}"
    )
