"""Stable-Baselines3 peers of the LSTM-Q learner: ``train.algorithm: sb3-recurrent-ppo | sb3-dqn | sb3-qrdqn``.

They train on the Gymnasium adapter (:mod:`~evoplan_cli.learning.gym_env`) of the environment
``lstm-dqn`` steps, on the same cached RRT pool, episodes and rewards, and write the same run folder:

- ``sb3_model.zip`` (Stable-Baselines3's own ``model.save``; it unpickles code, so load only run folders
  you trust) and ``model.pt`` (:data:`~evoplan_cli.learning.policy.SB3_FORMAT`: what the model observes,
  the algorithm, the zip's name and the fixed observation normaliser), read back by
  :class:`~evoplan_cli.learning.policy.LearnedPolicy` for ``evoplan eval`` (method ``proposed``);
- ``train_log.parquet``, ``steps.parquet`` (one row per episode / decision, as ``lstm-dqn``'s), ``meta/``,
  ``pools/``. No checkpoints: ``--resume`` and ``train.replan_every_episodes`` are refused.

The observation is normalised by mean and std fixed from ``normalizer_episodes`` random-policy
episodes (:func:`~evoplan_cli.learning.agent.normalizer_stats`, as ``lstm-dqn`` does). Training stops
after ``train.episodes`` finished episodes or ``train.time_budget_s`` (the callback ends ``learn``). The recipe keys each reads
(``mean_len``: the mean decisions per episode of the pool, ``max_len`` the most):

- both: ``seed``, ``n_envs``, ``workers`` (``SubprocVecEnv`` where ``workers >= n_envs``: Stable-Baselines3
  runs one process per environment; else the ``n_envs`` environments step in-process, ``DummyVecEnv``),
  ``threads``, ``lr``, ``gamma``, ``hidden_size``, ``grad_clip``, ``normalizer_episodes``;
- ``sb3-dqn`` (an MLP Q-network of two ``hidden_size`` layers: it sees one observation, no memory) and
  ``sb3-qrdqn`` (sb3-contrib's quantile-regression DQN, the same network, 200 quantiles per action):
  ``replay_episodes`` x max_len transitions, ``learning_starts`` x mean_len, ``batch_size`` x mean_len,
  ``n_step``, ``updates_per_episode`` (gradient steps per collected episode), ``target_update_every``
  (gradient steps), the epsilon schedule (``epsilon_decay_episodes`` as a fraction of the run);
- ``sb3-recurrent-ppo`` (``MlpLstmPolicy``, LSTM of ``hidden_size``): rollouts of 8 x max_len steps
  per environment, 4 minibatches, 10 epochs, entropy coefficient 0.01.
"""

from __future__ import annotations

import functools
import importlib
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np
import torch

from evoplan_cli.cell import Cell
from evoplan_cli.data import atomic_write, publish, write_meta
from evoplan_cli.errors import InputError
from evoplan_cli.learning.agent import normalizer_stats
from evoplan_cli.learning.env import EpisodeResult, training_seed
from evoplan_cli.learning.gym_env import StrutTransferEnv, shared_runtime
from evoplan_cli.learning.policy import MODEL_FILE, SB3_FORMAT, Decide, model_metadata, rl_missing
from evoplan_cli.learning.preview import PREVIEW_BLOCKS, feature_names
from evoplan_cli.learning.train import (
    RoundCallback,
    TrainingLog,
    clear_checkpoints,
    log_row,
    out_of_time,
    steps_table,
    summarize,
)
from evoplan_cli.learning.transfers import TransferPool, load_pool
from evoplan_cli.processes import die_with_parent

SB3_FILE = "sb3_model.zip"
#: train.algorithm -> (module, class, policy) of the Stable-Baselines3 learner.
ALGORITHMS = {
    "sb3-recurrent-ppo": ("sb3_contrib", "RecurrentPPO", "MlpLstmPolicy"),
    "sb3-dqn": ("stable_baselines3", "DQN", "MlpPolicy"),
    "sb3-qrdqn": ("sb3_contrib", "QRDQN", "MlpPolicy"),
}


def algorithm_class(name: str) -> type:
    """The Stable-Baselines3 class of ``train.algorithm`` (an :class:`InputError` if it is not installed)."""
    module, cls, _ = ALGORITHMS[name]
    try:
        return getattr(importlib.import_module(module), cls)
    except ImportError:
        raise InputError(rl_missing(name)) from None


class FixedNormalization(gymnasium.ObservationWrapper):
    """Observations as (x - mean) / std with a fixed mean and std (float32)."""

    def __init__(self, env: gymnasium.Env, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__(env)
        self.mean, self.std = mean.astype(np.float32), std.astype(np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return ((observation - self.mean) / self.std).astype(np.float32)


def _worker_env(cell: Cell, run_dir: Path, mean: np.ndarray, std: np.ndarray, parent_pid: int) -> gymnasium.Env:
    """An environment in a ``SubprocVecEnv`` worker: it dies with the trainer and reads the cached pool."""
    die_with_parent(parent_pid)
    return FixedNormalization(StrutTransferEnv(cell, pool_dir=run_dir), mean, std)


def random_observations(env: StrutTransferEnv, episodes: int, seed: int) -> np.ndarray:
    """(N, n_features) raw observations of ``episodes`` random-policy episodes."""
    rng, observations = np.random.default_rng([seed, 1]), []
    for i in range(episodes):
        observation, _ = env.reset(seed=seed + i)
        done = False
        while not done:
            observations.append(observation)
            observation, _, done, _, _ = env.step(int(rng.integers(env.action_space.n)))
    return np.array(observations)


def episode_logger(episodes: int, pool: TransferPool, cell: Cell, started: float, on_round: RoundCallback | None):
    """A Stable-Baselines3 callback that keeps every finished episode (``.results``, in order, and their
    ``train_log`` rows ``.rows``) and stops ``learn`` after ``episodes`` of them."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Logger(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.results: list[EpisodeResult] = []
            self.rows: list[dict] = []

        def _on_step(self) -> bool:
            epsilon = float(getattr(self.model, "exploration_rate", float("nan")))
            loss = float(self.model.logger.name_to_value.get("train/loss", float("nan")))
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done and len(self.results) < episodes:
                    self.results.append(info["result"])
                    wall = time.perf_counter() - started
                    row = log_row(len(self.rows), info["result"], 0, pool, epsilon, loss, wall, cell.actions)
                    self.rows.append(row)
                    if on_round is not None:
                        on_round(len(self.results))
            if not self.results:  # at least one episode, as lstm-dqn runs at least one round
                return True
            return len(self.results) < episodes and not out_of_time(time.perf_counter() - started, cell.recipe.train)

    return Logger()


def _hyperparameters(cell: Cell, mean_len: float, max_len: int, seed: int) -> dict:
    cfg, name = cell.recipe.train, cell.recipe.train.algorithm
    common = {"learning_rate": cfg.lr, "gamma": cfg.gamma, "max_grad_norm": cfg.grad_clip, "seed": seed}
    if name in ("sb3-dqn", "sb3-qrdqn"):
        return common | {
            "buffer_size": cfg.replay_episodes * max_len,
            "learning_starts": int(cfg.learning_starts * mean_len),
            "batch_size": max(1, int(cfg.batch_size * mean_len)),
            "n_steps": cfg.n_step,
            "train_freq": 1,
            "gradient_steps": max(1, round(cfg.updates_per_episode * cfg.n_envs / mean_len)),
            "target_update_interval": max(1, int(cfg.target_update_every * mean_len / cfg.updates_per_episode)),
            "exploration_fraction": min(1.0, cfg.epsilon_decay_episodes / cfg.episodes),
            "exploration_initial_eps": cfg.epsilon_start,
            "exploration_final_eps": cfg.epsilon_end,
            "policy_kwargs": {"net_arch": [cfg.hidden_size, cfg.hidden_size]},
        }
    n_steps = 8 * max_len
    return common | {
        "n_steps": n_steps,
        "batch_size": max(1, n_steps * cfg.n_envs // 4),
        "ent_coef": 0.01,
        "policy_kwargs": {"lstm_hidden_size": cfg.hidden_size},
    }


def train_sb3(cell: Cell, run_dir: Path, resume: bool = False, on_round: RoundCallback | None = None) -> dict:
    """Train the recipe's Stable-Baselines3 learner into ``run_dir``; the summary of ``train``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    recipe, cfg = cell.recipe, cell.recipe.train
    learner = algorithm_class(cfg.algorithm)
    if resume:
        raise InputError(f"--resume: train.algorithm {cfg.algorithm} keeps no checkpoints: train without --resume")
    if cfg.method != "proposed":
        raise InputError(f"{recipe.source}: train.method: {cfg.method} trains with train.algorithm lstm-dqn only")
    if cfg.replan_every_episodes:
        raise InputError(f"{recipe.source}: train.replan_every_episodes: not supported with {cfg.algorithm}")
    started, seed = time.perf_counter(), training_seed(recipe)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(cfg.threads)
    clear_checkpoints(run_dir)

    pool = load_pool(run_dir, cell, seed, 0)
    shared = (pool, shared_runtime(cell, pool))
    names = feature_names(cfg.plan_preview, cell.actions)
    blocks = PREVIEW_BLOCKS if cfg.plan_preview else 0
    observations = random_observations(StrutTransferEnv(cell, shared=shared), cfg.normalizer_episodes, seed)
    mean, std = normalizer_stats(observations, blocks, len(cell.actions))
    lengths = [r.n_segments for r in shared[1].retimers]
    mean_len, max_len = float(np.mean(lengths)), max(lengths)

    if cfg.workers < cfg.n_envs:  # SB3 cannot share a process between environments: in-process instead
        make = [lambda: FixedNormalization(StrutTransferEnv(cell, shared=shared), mean, std)] * cfg.n_envs
        envs = DummyVecEnv(make)
    else:
        make = [functools.partial(_worker_env, cell, run_dir, mean, std, os.getpid())] * cfg.n_envs
        envs = SubprocVecEnv(make, start_method="spawn")
    _, _, policy = ALGORITHMS[cfg.algorithm]
    model = learner(policy, envs, device="cpu", verbose=0, **_hyperparameters(cell, mean_len, max_len, seed))
    logger = episode_logger(cfg.episodes, pool, cell, started, on_round)
    try:
        model.learn(total_timesteps=cfg.episodes * max_len * 2, callback=logger)
    finally:
        envs.close()

    updates = int(getattr(model, "_n_updates", 0))  # SB3 keeps the gradient-step count there (no public name)
    contents = model_metadata(cell, names) | {
        "format": SB3_FORMAT,
        "algorithm": cfg.algorithm,
        "sb3_file": SB3_FILE,
        "obs_mean": mean.tolist(),
        "obs_std": std.tolist(),
    }
    with publish(run_dir) as staging:  # the previous run's files stay until all of these are written
        model.save(staging / SB3_FILE)
        atomic_write(staging / MODEL_FILE, lambda file: torch.save(contents, file))
        TrainingLog(logger.rows, [steps_table(0, 0, logger.results)]).write(staging)
        write_meta(
            staging,
            recipe,
            names,
            tables=["train_log.parquet", "steps.parquet"],
            model=MODEL_FILE,
            sb3_model=SB3_FILE,
            algorithm=cfg.algorithm,
            episodes=len(logger.rows),
            updates=updates,
            env_steps=int(model.num_timesteps),
            action_scales=cell.actions.scales.tolist(),
        )
    return summarize(run_dir, logger.rows, updates, time.perf_counter() - started, False) | {
        "algorithm": cfg.algorithm,
        "env_steps": int(model.num_timesteps),
    }


class Sb3Decider:
    """Greedy (deterministic) actions of a Stable-Baselines3 model for one episode, its LSTM state
    (RecurrentPPO) carried over the episode."""

    def __init__(self, model, mean: np.ndarray, std: np.ndarray) -> None:
        self.model, self.mean, self.std = model, mean, std
        self.state, self.first = None, True

    def __call__(self, observation: np.ndarray) -> int:
        x = ((np.asarray(observation, dtype=np.float32) - self.mean) / self.std)[None]
        start = np.array([self.first])
        action, self.state = self.model.predict(x, state=self.state, episode_start=start, deterministic=True)
        self.first = False
        return int(np.asarray(action).reshape(-1)[0])


def load_sb3(run_dir: Path, contents: dict) -> tuple[torch.nn.Module, Callable[[], Decide]]:
    """The model of an :data:`SB3_FORMAT` ``model.pt``: its torch policy and a fresh decider per episode
    (an :class:`InputError` naming the file if the zip is missing or unreadable)."""
    name = str(contents["algorithm"])
    if name not in ALGORITHMS:
        raise InputError(f"{run_dir / MODEL_FILE}: algorithm: unknown '{name}' (known: {', '.join(ALGORITHMS)})")
    path = run_dir / str(contents["sb3_file"])
    if not path.is_file():
        raise InputError(f"{path}: missing (the Stable-Baselines3 model of {run_dir / MODEL_FILE})")
    try:
        with warnings.catch_warnings():  # load re-runs the setup with the saved n-step buffer: nothing is ignored
            warnings.filterwarnings("ignore", message="`n_steps=.*` is ignored because a custom `replay_buffer_class`")
            model = algorithm_class(name).load(path, device="cpu")
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: not a Stable-Baselines3 {name} model ({type(e).__name__})") from None
    mean = np.array(contents["obs_mean"], dtype=np.float32)
    std = np.array(contents["obs_std"], dtype=np.float32)
    return model.policy, lambda: Sb3Decider(model, mean, std)
