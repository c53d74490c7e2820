"""The training transfers: a pool of RRT pallet -> conveyor paths, planned once and cached as Parquet.

Pool ``i`` of a run lives in ``<run>/pools/<i:03d>/`` as the planning stage writes it
(``plans.parquet``, ``trajectories.parquet``, ``meta/info.json``); a re-run or ``--resume`` reads it
back instead of planning again (the spline through the stored waypoints is the planned path, bit for
bit). Pool 0 is planned with the recipe's seed, i.e. it is the pool ``evoplan plan`` gives; pool
``i > 0`` (``train.replan_every_episodes``) with a seed derived from the training seed and ``i``.

Feasible payloads. With ``planning.tool_orientation: free`` RRT plans in all of joint space: over a
high obstacle it tilts the tool (by up to 90 degrees), so part of the shear is gravity (``level``
keeps the tool down, see :mod:`~evoplan_cli.planning.level`); and at the plant's joint velocities
the payload's centripetal acceleration is large. Neither shrinks with the acceleration scale. For every transfer
:func:`shear_profile` gives the peak shear per kg of payload in each segment at a constant scale
(the transfer's :class:`~evoplan_cli.timing.shear.ShearConstraint` for a nominal 1 kg object);
an episode draws only transfers on which its payload stays under ``train.feasible_shear_fraction``
of the violation limit at the largest reduction (so some action sequence avoids every violation).
``train.velocity_scalings`` times every path once per factor on the joint velocity limits (on top of
``timing.velocity_scaling``, :meth:`~evoplan_cli.cell.Cell.rrt_transfer`): slower paths whose shear
comes mostly from acceleration, like the evaluation meander's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from evoplan_cli.cell import Cell
from evoplan_cli.data import read_meta
from evoplan_cli.errors import InputError
from evoplan_cli.planning.pool import TransferPlanner, write_plans
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.recipe import Recipe
from evoplan_cli.timing.parameterize import PathGrid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.shear import ShearConstraint
from evoplan_cli.timing.transfer import Transfer

PLANNING_KEYS = ("robot", "scene", "planning", "timing")  # the recipe sections a pool depends on
PER_KG = Payload(1.0)  # shears "per kg of payload" are those of a nominal 1 kg object on the strut


def pool_seed(train_seed: int, index: int) -> int:
    """The planning seed of pool ``index`` > 0, independent of the other pools."""
    return int(np.random.SeedSequence([train_seed, index]).generate_state(1)[0] % (2**31 - 1))


def pool_recipe(recipe: Recipe, train_seed: int, index: int) -> Recipe:
    """The recipe pool ``index`` is planned with: the recipe itself for pool 0, else a derived seed."""
    return recipe if index == 0 else recipe.model_copy(update={"seed": pool_seed(train_seed, index)})


def shear_per_kg(kinematics: Plant, grid: PathGrid) -> ShearConstraint:
    """The shear constraint on ``grid`` per kg of payload (of :data:`PER_KG`), N/kg."""
    return ShearConstraint.on_grid(kinematics, grid, kinematics.payload_body(PER_KG))


def shear_profile(kinematics: Plant, transfer: Transfer, scale: float) -> np.ndarray:
    """(K-1,) peak shear per kg of payload (N/kg) in each segment of ``transfer`` run at the constant
    acceleration ``scale`` (``kinematics``: the arm model, forward kinematics only)."""
    retimer = transfer.retimer()
    return shear_per_kg(kinematics, retimer.grid).profile(retimer.run(np.full(retimer.n_segments, scale)))


@dataclass(frozen=True)
class TransferPool:
    """The transfers of one pool and their shear profiles at the largest reduction (N/kg per segment)."""

    transfers: list[Transfer]
    slowest_shear: list[np.ndarray]

    @property
    def slowest_peak(self) -> np.ndarray:
        """(n,) N/kg: the least peak shear per kg each transfer allows."""
        return np.array([profile.max() for profile in self.slowest_shear])

    @property
    def all(self) -> np.ndarray:
        """Indices of every transfer."""
        return np.arange(len(self.transfers))

    def feasible(self, mass_kg: float, limit_n: float) -> np.ndarray:
        """Indices of the transfers on which ``mass_kg`` can stay below ``limit_n``; the gentlest one if none."""
        fits = np.flatnonzero(mass_kg * self.slowest_peak <= limit_n)
        return fits if len(fits) else np.array([int(np.argmin(self.slowest_peak))])


def _transfers_from_folder(folder: Path, cell: Cell) -> list[Transfer]:
    plans = pq.read_table(folder / "plans.parquet").to_pandas()
    waypoints = pq.read_table(folder / "trajectories.parquet").to_pandas()
    scalings = cell.recipe.train.velocity_scalings
    transfers = []
    for plan in plans[plans.status == "success"].itertuples():
        rows = waypoints[waypoints.plan_id == plan.plan_id].sort_values("waypoint_index")
        path = JointPath(np.stack(rows.q.to_numpy()))
        for factor in scalings:
            name = f"rrt-{plan.plan_id}" + (f"-v{factor:g}" if len(scalings) > 1 else "")
            transfers.append(cell.rrt_transfer(name, path, float(plan.obstacle_height_m), factor))
    return transfers


def _cached(folder: Path, recipe: Recipe) -> bool:
    """Whether ``folder`` holds a pool planned from the same planning sections and seed."""
    try:
        stored = read_meta(folder)["recipe"]
    except (InputError, OSError, ValueError, KeyError):  # not planned yet, or unreadable: plan again
        return False
    current = recipe.model_dump(mode="json")
    files = all((folder / name).is_file() for name in ("plans.parquet", "trajectories.parquet"))
    return files and all(stored.get(key) == current[key] for key in (*PLANNING_KEYS, "seed"))


def load_pool(run_dir: Path, cell: Cell, train_seed: int, index: int) -> TransferPool:
    """Pool ``index`` of the run: read from ``run_dir/pools`` if planned before, else planned and cached."""
    planning = pool_recipe(cell.recipe, train_seed, index)
    folder = Path(run_dir) / "pools" / f"{index:03d}"
    if not _cached(folder, planning):
        write_plans(folder, planning, TransferPlanner(planning, cell.plant).pool())
    try:
        transfers = _transfers_from_folder(folder, cell)
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{folder}: unreadable transfer pool ({e}); delete the folder to re-plan") from None
    if not transfers:
        raise InputError(f"{cell.recipe.source}: planning.queries: no transfer of pool {index} could be planned")
    slowest = cell.actions.scale(len(cell.actions) - 1)
    return TransferPool(transfers, [shear_profile(cell.plant, tr, slowest) for tr in transfers])
