"""The training transfers: a pool of RRT pallet -> conveyor paths, planned once and cached as Parquet.

Pool ``i`` of a run lives in ``<run>/pools/<i:03d>/`` as the planning stage writes it
(``plans.parquet``, ``trajectories.parquet``, ``meta/info.json``); a re-run or ``--resume`` reads it
back instead of planning again (the spline through the stored waypoints is the planned path, bit for
bit). Pool 0 is planned with the recipe's seed, i.e. it is the pool ``evoplan plan`` gives; pool
``i > 0`` (``train.replan_every_episodes``) with a seed derived from the training seed and ``i``.

Held-out transfers (:meth:`~evoplan_cli.cell.Cell.heldout_transfers`) of a run: :func:`run_heldout`
refuses its pools' paths and keeps its held-out planning queries in ``<run>/heldout/queries.parquet``
(outside ``pools/``), so that the evaluation and the shift of one run see the same paths.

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

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from weakref import WeakKeyDictionary

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from evoplan_cli.cell import Cell, HeldOut, Query, heldout_seed
from evoplan_cli.data import has_result, publish, read_meta, verify_manifest, write_meta, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.planning.pool import PlannedTransfer, TransferPlanner, waypoint_hash, write_plans
from evoplan_cli.plant import Payload, Plant
from evoplan_cli.recipe import Recipe
from evoplan_cli.simulation.path_wrench import kinematics_fingerprint
from evoplan_cli.timing.parameterize import PathGrid
from evoplan_cli.timing.path import JointPath
from evoplan_cli.timing.retime import Retimer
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


_SHEAR: WeakKeyDictionary = WeakKeyDictionary()  # path -> {(kinematics, strut body, grid): ShearConstraint}


def shear_per_kg(kinematics: Plant, grid: PathGrid) -> ShearConstraint:
    """The shear constraint on ``grid`` per kg of payload (of :data:`PER_KG`), N/kg; computed once per
    path, grid, arm and strut in a process (the velocity scalings of one RRT path share it)."""
    body = kinematics.payload_body(PER_KG)
    key = (kinematics_fingerprint(kinematics), body.toDynamicParameters().tobytes(), grid.s.tobytes())
    cached = _SHEAR.setdefault(grid.path, {})
    if key not in cached:
        cached[key] = ShearConstraint.on_grid(kinematics, grid, body)
    return cached[key]


def shear_profile(kinematics: Plant, retimer: Retimer, scale: float) -> np.ndarray:
    """(K-1,) peak shear per kg of payload (N/kg) in each segment of a transfer (its ``retimer``) run at the
    constant acceleration ``scale`` (``kinematics``: the arm model, forward kinematics only)."""
    return shear_per_kg(kinematics, retimer.grid).profile(retimer.run(np.full(retimer.n_segments, scale)))


def slowest_shear_profile(cell: Cell, retimer: Retimer) -> np.ndarray:
    """:func:`shear_profile` of a transfer (its ``retimer``) at the cell's largest reduction (N/kg per segment)."""
    return shear_profile(cell.plant, retimer, cell.actions.scale(len(cell.actions) - 1))


@dataclass(frozen=True)
class TransferPool:
    """The transfers of one pool and their shear profiles at the largest reduction (N/kg per segment)."""

    transfers: list[Transfer]
    slowest_shear: list[np.ndarray]

    @classmethod
    def of(cls, cell: Cell, transfers: list[Transfer]) -> "TransferPool":
        """The pool of ``transfers``, their shear profiles at the cell's largest reduction."""
        return cls(transfers, [slowest_shear_profile(cell, tr.retimer()) for tr in transfers])

    @cached_property
    def slowest_peak(self) -> np.ndarray:
        """(n,) N/kg: the least peak shear per kg each transfer allows (computed once: the sampler asks per episode)."""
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


def pool_hashes(run_dir: Path) -> set[str]:
    """The :func:`~evoplan_cli.planning.pool.waypoint_hash` of every path of every transfer pool the run
    ``run_dir`` planned (``pools/*/trajectories.parquet``; none if it has no pools)."""
    hashes = set()
    for table in sorted(Path(run_dir).glob("pools/*/trajectories.parquet")):
        try:
            waypoints = pq.read_table(table, columns=["plan_id", "waypoint_index", "q"]).to_pandas()
        except (OSError, ValueError, KeyError) as e:
            raise InputError(f"{table}: unreadable transfer pool ({e}); delete the folder to re-plan") from None
        for _, rows in waypoints.sort_values(["plan_id", "waypoint_index"]).groupby("plan_id"):
            hashes.add(waypoint_hash(np.stack(rows.q.to_numpy())))
    return hashes


POOL_FILES = ("plans.parquet", "trajectories.parquet", "meta/info.json")


def _cached(folder: Path, recipe: Recipe, files: tuple[str, ...] = POOL_FILES) -> bool:
    """Whether ``folder`` holds ``files`` planned from the same planning sections and seed as ``recipe``; a
    result that does not match its manifest is an :class:`InputError` (planning again would hide it)."""
    if not has_result(folder):
        return False
    verify_manifest(folder, files, remedy="delete the folder to plan again")
    stored = read_meta(folder).get("recipe")
    current = recipe.model_dump(mode="json")
    return isinstance(stored, dict) and all(stored.get(key) == current[key] for key in (*PLANNING_KEYS, "seed"))


HELDOUT_FOLDER, QUERIES_FILE = "heldout", "queries.parquet"
QUERIES_SCHEMA = pa.schema(
    [
        ("plan_id", pa.int64()),
        ("obstacle_height_m", pa.float64()),
        ("waypoints", pa.list_(pa.list_(pa.float64()))),  # (K, nq) rad; empty: the query failed
    ]
)


def _heldout_recipe(cell: Cell) -> Recipe:
    return cell.recipe.model_copy(update={"seed": heldout_seed(cell.recipe.seed)})


def heldout_queries(run_dir: Path, cell: Cell) -> dict[int, Query]:
    """The held-out planning queries kept in ``run_dir/heldout`` (:data:`~evoplan_cli.cell.Query` by
    plan id) if they were planned with ``cell``'s planning sections and seed, else none."""
    folder = Path(run_dir) / HELDOUT_FOLDER
    if not _cached(folder, _heldout_recipe(cell), (QUERIES_FILE, "meta/info.json")):
        return {}
    try:
        rows = pq.read_table(folder / QUERIES_FILE).to_pylist()
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{folder / QUERIES_FILE}: unreadable held-out queries ({e}); delete it to re-plan") from None
    return {
        int(r["plan_id"]): (
            float(r["obstacle_height_m"]),
            JointPath(np.array(r["waypoints"], dtype=float)) if r["waypoints"] else None,
        )
        for r in rows
    }


def keep_heldout_queries(run_dir: Path, cell: Cell, queries: dict[int, Query]) -> None:
    """Write ``queries`` to ``run_dir/heldout`` (``queries.parquet`` and ``meta/info.json``)."""
    folder = Path(run_dir) / HELDOUT_FOLDER
    rows = [
        {
            "plan_id": plan_id,
            "obstacle_height_m": height,
            "waypoints": path.waypoints.tolist() if path is not None else [],
        }
        for plan_id, (height, path) in sorted(queries.items())
    ]
    with publish(folder) as staging:  # all of it or none (:func:`~evoplan_cli.data.publish`)
        write_table(staging / QUERIES_FILE, rows, QUERIES_SCHEMA)
        write_meta(staging, _heldout_recipe(cell), tables=[QUERIES_FILE])


PoolPlanner = Callable[[Recipe], list[PlannedTransfer]]  # every query of a planning recipe, in plan_id order


def _pool_folder(run_dir: Path, index: int) -> Path:
    return Path(run_dir) / "pools" / f"{index:03d}"


def unplanned_pool(run_dir: Path, cell: Cell, train_seed: int, index: int) -> Recipe | None:
    """The planning recipe of pool ``index`` of the run if ``run_dir/pools`` does not hold it yet, else None."""
    planning = pool_recipe(cell.recipe, train_seed, index)
    return None if _cached(_pool_folder(run_dir, index), planning) else planning


def load_pool(
    run_dir: Path, cell: Cell, train_seed: int, index: int, planner: PoolPlanner | None = None
) -> TransferPool:
    """Pool ``index`` of the run (:func:`pool_transfers`) with its shear profiles, computed here."""
    return TransferPool.of(cell, pool_transfers(run_dir, cell, train_seed, index, planner))


def pool_transfers(
    run_dir: Path, cell: Cell, train_seed: int, index: int, planner: PoolPlanner | None = None
) -> list[Transfer]:
    """The transfers of pool ``index`` of the run: read from ``run_dir/pools`` if planned before, else planned
    (by ``planner``, e.g. in the environment workers; default here, one query after the other) and cached."""
    planning = pool_recipe(cell.recipe, train_seed, index)
    folder = _pool_folder(run_dir, index)
    if not _cached(folder, planning):
        planned = planner(planning) if planner is not None else TransferPlanner(planning, cell.plant).pool()
        write_plans(folder, planning, planned)
    try:
        transfers = _transfers_from_folder(folder, cell)
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{folder}: unreadable transfer pool ({e}); delete the folder to re-plan") from None
    if not transfers:
        raise InputError(f"{cell.recipe.source}: planning.queries: no transfer of pool {index} could be planned")
    return transfers


def run_heldout(
    cell: Cell,
    run_dir: Path | None,
    count: int,
    key: str,
    keep: Callable[[Transfer], bool] | None = None,
    strict: bool = True,
) -> HeldOut:
    """:meth:`~evoplan_cli.cell.Cell.heldout_transfers` for the run ``run_dir``: none of its pools' paths,
    its kept queries reused and the new ones kept (``run_dir`` None: no run, nothing kept)."""
    if run_dir is None:
        return cell.heldout_transfers(count, key, (), keep, strict)
    queries = heldout_queries(run_dir, cell)
    known = len(queries)
    heldout = cell.heldout_transfers(count, key, pool_hashes(run_dir), keep, strict, queries)
    if len(queries) > known:
        keep_heldout_queries(run_dir, cell, queries)
    return heldout
