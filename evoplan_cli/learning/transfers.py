"""The training transfers: a pool of RRT pallet -> conveyor paths, planned once and cached as Parquet.

Pool ``i`` of a run lives in ``<run>/pools/<i:03d>/`` as the planning stage writes it
(``plans.parquet``, ``trajectories.parquet``, ``meta/info.json``); a re-run or ``--resume`` reads it
back instead of planning again (the spline through the stored waypoints is the planned path, bit for
bit). Pool 0 is planned with the recipe's seed, i.e. it is the pool ``evoplan plan`` gives; pool
``i > 0`` (``train.replan_every_episodes``) with a seed derived from the training seed and ``i``.

Feasible payloads. RRT plans in joint space: over a high obstacle it tilts the tool (by up to 90
degrees), so part of the shear is gravity, and at the plant's joint velocities the payload's
centripetal acceleration is large; neither shrinks with the acceleration scale. For every transfer
:func:`shear_profile` gives the peak shear per kg of payload in each segment at a constant scale;
an episode draws only transfers on which its payload stays under ``train.feasible_shear_fraction``
of the violation limit at the largest reduction (so some action sequence avoids every violation).
``train.velocity_scalings`` times every path once per factor on the joint velocity limits: slower
paths whose shear comes mostly from acceleration, like the evaluation meander's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from evoplan_cli.data import read_meta
from evoplan_cli.errors import InputError
from evoplan_cli.planning.pool import TransferPlanner, write_plans
from evoplan_cli.plant import Payload, Plant, mount_motion, payload_inertia, wrench_from_motion
from evoplan_cli.recipe import Recipe
from evoplan_cli.simulation.methods import Transfer
from evoplan_cli.timing.path import JointPath

ACTION_SCALES = 1.0 - 0.1 * np.arange(6)  # the policy's choices: action k reduces the acceleration by 10 k %
PLANNING_KEYS = ("robot", "scene", "planning", "timing")  # the recipe sections a pool depends on


def pool_seed(train_seed: int, index: int) -> int:
    """The planning seed of pool ``index`` > 0, independent of the other pools."""
    return int(np.random.SeedSequence([train_seed, index]).generate_state(1)[0] % (2**31 - 1))


def pool_recipe(recipe: Recipe, train_seed: int, index: int) -> Recipe:
    """The recipe pool ``index`` is planned with: the recipe itself for pool 0, else a derived seed."""
    return recipe if index == 0 else recipe.model_copy(update={"seed": pool_seed(train_seed, index)})


def shear_profile(plant: Plant, transfer: Transfer, scale: float) -> np.ndarray:
    """(K-1,) peak max(|F_x|, |F_y|) per kg of payload (N/kg) in each segment of ``transfer`` run at the
    constant acceleration ``scale``: nominal payload of 1 kg, rigid strut, sampled at 1 kHz."""
    retimer = transfer.retimer()
    trajectory = retimer.run(np.full(retimer.n_segments, scale))
    t = np.append(np.arange(0.0, trajectory.duration, 1e-3), trajectory.duration)
    body = payload_inertia(plant.payload_config, Payload(1.0))
    shear = np.abs(wrench_from_motion(body, mount_motion(plant, *trajectory.sample(t))).force[:, :2]).max(axis=1)
    knot_times = trajectory.t_grid[trajectory.knot_index]
    segment = np.clip(np.searchsorted(knot_times, t, side="right") - 1, 0, retimer.n_segments - 1)
    peak = np.zeros(retimer.n_segments)
    np.maximum.at(peak, segment, shear)
    return peak


def plan_preview(full: np.ndarray, slowest: np.ndarray) -> np.ndarray:
    """(K-1, 4) at each decision waypoint k: the shear profiles at full scale and at the largest
    reduction of segment k, then of segment k+1 (zero after the last)."""
    now = np.column_stack([full, slowest])
    return np.hstack([now, np.vstack([now[1:], np.zeros((1, 2))])])


def transfer_preview(plant: Plant, transfer: Transfer) -> np.ndarray:
    """The plan preview of one transfer (what a controller appends to the 24 features)."""
    return plan_preview(shear_profile(plant, transfer, 1.0), shear_profile(plant, transfer, ACTION_SCALES[-1]))


@dataclass(frozen=True)
class TransferPool:
    """The transfers of one pool and their shear profiles (N/kg per segment) at full scale and at
    the largest reduction."""

    transfers: list[Transfer]
    full_shear: list[np.ndarray]
    slowest_shear: list[np.ndarray]

    @property
    def slowest_peak(self) -> np.ndarray:
        """(n,) N/kg: the least peak shear per kg each transfer allows."""
        return np.array([profile.max() for profile in self.slowest_shear])

    def feasible(self, mass_kg: float, limit_n: float) -> np.ndarray:
        """Indices of the transfers on which ``mass_kg`` can stay below ``limit_n``; the gentlest one if none."""
        fits = np.flatnonzero(mass_kg * self.slowest_peak <= limit_n)
        return fits if len(fits) else np.array([int(np.argmin(self.slowest_peak))])

    def preview(self, index: int) -> np.ndarray:
        return plan_preview(self.full_shear[index], self.slowest_shear[index])


def _transfers_from_folder(folder: Path, recipe: Recipe, plant: Plant) -> list[Transfer]:
    plans = pq.read_table(folder / "plans.parquet").to_pandas()
    waypoints = pq.read_table(folder / "trajectories.parquet").to_pandas()
    timing = recipe.timing
    velocity = plant.velocity_limit * timing.velocity_scaling
    acceleration = plant.acceleration_limit * timing.acceleration_scaling
    scalings = recipe.train.velocity_scalings
    transfers = []
    for plan in plans[plans.status == "success"].itertuples():
        rows = waypoints[waypoints.plan_id == plan.plan_id].sort_values("waypoint_index")
        path = JointPath(np.stack(rows.q.to_numpy()))
        for factor in scalings:
            name = f"rrt-{plan.plan_id}" + (f"-v{factor:g}" if len(scalings) > 1 else "")
            transfers.append(Transfer(name, path, velocity * factor, acceleration, timing.grid_per_segment,
                                      float(plan.obstacle_height_m)))  # fmt: skip
    return transfers


def _cached(folder: Path, recipe: Recipe) -> bool:
    """Whether ``folder`` holds a pool planned from the same planning sections and seed."""
    try:
        stored = read_meta(folder)["recipe"]
    except (OSError, ValueError, KeyError):
        return False
    current = recipe.model_dump(mode="json")
    files = all((folder / name).is_file() for name in ("plans.parquet", "trajectories.parquet"))
    return files and all(stored.get(key) == current[key] for key in (*PLANNING_KEYS, "seed"))


def load_pool(run_dir: Path, recipe: Recipe, plant: Plant, train_seed: int, index: int) -> TransferPool:
    """Pool ``index`` of the run: read from ``run_dir/pools`` if planned before, else planned and cached."""
    planning = pool_recipe(recipe, train_seed, index)
    folder = Path(run_dir) / "pools" / f"{index:03d}"
    if not _cached(folder, planning):
        write_plans(folder, planning, TransferPlanner(planning, plant).pool())
    try:
        transfers = _transfers_from_folder(folder, planning, plant)
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{folder}: unreadable transfer pool ({e}); delete the folder to re-plan") from None
    if not transfers:
        raise InputError(f"{recipe.source}: planning.queries: no transfer of pool {index} could be planned")
    full = [shear_profile(plant, tr, 1.0) for tr in transfers]
    slowest = [shear_profile(plant, tr, ACTION_SCALES[-1]) for tr in transfers]
    return TransferPool(transfers, full, slowest)
