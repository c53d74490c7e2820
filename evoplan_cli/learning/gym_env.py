"""The learning environment as a Gymnasium environment: ``evoplan/StrutTransfer-v0``.

    import gymnasium
    import evoplan_cli.learning.gym_env  # registers the id (Gymnasium >= 1.0 loads no plugins by itself)
    env = gymnasium.make("evoplan/StrutTransfer-v0", recipe="recipes/quickstart.yaml")
    # or, importing on the way: gymnasium.make("evoplan_cli.learning.gym_env:evoplan/StrutTransfer-v0", recipe=...)

A thin adapter over :class:`~evoplan_cli.learning.env.TransferEnv`, the environment ``evoplan train``
steps: the same episodes (:class:`~evoplan_cli.learning.env.EpisodeSampler` on the recipe's RRT pool),
observations (:class:`~evoplan_cli.simulation.observation.ObservationBuilder`: the recipe's
``execution.feature_mask`` zeroes groups, ``train.plan_preview`` appends the preview; raw units, not
normalised), actions (Discrete: the index of ``cell.actions``, 0 = full acceleration) and rewards
(:mod:`~evoplan_cli.learning.env`). One episode is one transfer of an unknown payload, one step per
waypoint decision; it terminates at the last waypoint or on a drop (never truncated).

``reset(seed=s)`` draws the episodes of ``EpisodeSampler(seed=s)``: the same sequence as the trainer's
sampler of that seed. ``info`` carries what the agent must not observe (the true payload, the
transfer, violations, the drop, times in s) and, at the end, the
:class:`~evoplan_cli.learning.env.EpisodeResult` under ``"result"``.

The pool is planned once and cached in ``pool_dir`` (default: the user cache, one folder per planning
sections and seed, :func:`~evoplan_cli.paths.cache_dir`); ``evoplan train`` passes its run folder.
Vectorised with ``gymnasium.make_vec(..., vectorization_mode="sync" | "async")``; the autoreset mode is
``metadata["autoreset_mode"]`` (next step, Gymnasium's default).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from evoplan_cli.cell import Cell
from evoplan_cli.learning.env import EpisodeResult, EpisodeSampler, PoolRuntime, TransferEnv, training_seed
from evoplan_cli.learning.preview import feature_names
from evoplan_cli.learning.transfers import PLANNING_KEYS, TransferPool, load_pool
from evoplan_cli.paths import cache_dir
from evoplan_cli.recipe import Recipe, load_recipe

ENV_ID = "evoplan/StrutTransfer-v0"


def default_pool_dir(recipe: Recipe) -> Path:
    """The user-cache folder of the recipe's pool: one per planning sections and seed."""
    dump = recipe.model_dump(mode="json")
    key = json.dumps({k: dump[k] for k in (*PLANNING_KEYS, "seed")}, sort_keys=True)
    return cache_dir() / "gym-pools" / hashlib.sha256(key.encode()).hexdigest()[:16]


def shared_runtime(cell: Cell, pool: TransferPool) -> PoolRuntime:
    """The retimers and previews of ``pool`` that environments of one process can share."""
    kinematics = cell.plant if cell.recipe.train.plan_preview else None
    return PoolRuntime(pool.transfers, kinematics, cell.settings.violation_n, cell.actions)


class StrutTransferEnv(gymnasium.Env[np.ndarray, np.int64]):
    """One transfer of an unknown payload, one decision per waypoint (module docstring).

    ``recipe``: a recipe file (with ``overrides``, ``KEY=VALUE`` as ``--set``) or a built cell;
    ``pool_dir``: where the pool is cached (``<pool_dir>/pools/000``); ``shared``: a pool and its
    runtime already built in this process (the trainer's environments share them)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        recipe: str | Path | Cell,
        overrides: Sequence[str] = (),
        pool_dir: str | Path | None = None,
        render_mode: str | None = None,
        *,
        shared: tuple[TransferPool, PoolRuntime] | None = None,
    ) -> None:
        self.cell = recipe if isinstance(recipe, Cell) else Cell.from_recipe(load_recipe(recipe, list(overrides)))
        cfg = self.cell.recipe.train
        if shared is None:
            folder = Path(pool_dir) if pool_dir is not None else default_pool_dir(self.cell.recipe)
            pool = load_pool(folder, self.cell, training_seed(self.cell.recipe), 0)
            shared = (pool, shared_runtime(self.cell, pool))
        self.pool, runtime = shared
        self.core = TransferEnv(self.cell, runtime, self.cell.strut_plant())
        self.sampler = EpisodeSampler(cfg, self.cell.settings.violation_n, training_seed(self.cell.recipe))
        self.feature_names = feature_names(cfg.plan_preview, self.cell.actions)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(self.feature_names),), np.float32)
        self.action_space = spaces.Discrete(len(self.cell.actions))
        self.render_mode = render_mode
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """A new episode drawn by the sampler, whose generator is ``np_random`` (``seed`` re-seeds it); or
        the :class:`~evoplan_cli.learning.env.EpisodeSpec` ``options["episode"]`` as given (its transfer an
        index into the pool: the benchmark suite's cases)."""
        super().reset(seed=seed)
        self.sampler.rng = self.np_random
        given = (options or {}).get("episode")
        observation = self.core.reset(given if given is not None else self.sampler.sample(self.pool))
        self._done = False
        return observation.astype(np.float32), self._info(None)

    def step(self, action: int | np.integer) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Run the segment to the next waypoint at the acceleration of ``action``."""
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        observation, result = self.core.step(int(action))
        self._done = result is not None
        return observation.astype(np.float32), float(self.core.rewards[-1]), self._done, False, self._info(result)

    def _info(self, result: EpisodeResult | None) -> dict:
        """What the agent does not observe: the payload, the transfer, violations, drop and times (s)."""
        core, spec = self.core, self.core.spec
        assert core.run is not None and spec is not None
        info = {
            "mass_kg": spec.payload.mass_kg,
            "com_offset_m": np.array(spec.payload.com_offset_m),
            "transfer": self.pool.transfers[spec.transfer].name,
            "waypoint": core.run.k,
            "violations": int(sum(core.violated)),
            "dropped": core.run.dropped,
            "time_s": core.run.time_s,
        }
        if result is not None:
            info |= {
                "executed_time_s": result.executed_time_s,
                "planned_time_s": result.planned_time_s,
                "time_ratio": result.time_ratio,
                "peak_shear_n": result.peak_shear_n.copy(),
                "result": result,
            }
        return info


gymnasium.register(ENV_ID, entry_point=f"{__name__}:StrutTransferEnv")
