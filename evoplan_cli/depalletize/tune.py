"""`evoplan registry tune`: each registered object's acceleration override, found the way a technician
tunes it: on the motions the cell makes, the slowest override any of them needs.

The motions are the shift's held-out transfers (:func:`~evoplan_cli.depalletize.shift.shift_transfers`:
the transfers `evoplan depalletize` runs for the same recipe and registry, and with ``depalletize.transfers``
n the first n of a longer tuning). On each, the bisection of
:func:`~evoplan_cli.baselines.speed_adjust.speed_adjust` gives the largest uniform override that keeps
the object under the violation limit; the object's override is the smallest of them, rounded down to
:data:`OVERRIDE_STEP`, then re-checked by executing every transfer at it (at the executor's rate,
1 kHz): one that still violates lowers it by a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from evoplan_cli.baselines.speed_adjust import MIN_OVERRIDE, speed_adjust
from evoplan_cli.cell import Cell
from evoplan_cli.depalletize.registry import RegisteredObject, Registry
from evoplan_cli.depalletize.shift import heaviest_object, shift_transfers
from evoplan_cli.errors import InputError
from evoplan_cli.simulation.executor import FixedTiming, execute
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.transfer import Transfer

OVERRIDE_STEP = 0.001  # the registry's overrides are multiples of this


@dataclass(frozen=True)
class TunedObject:
    """One object's tuning: the override before and after, and the transfer that needs the slowest."""

    name: str
    mass_kg: float
    previous: float
    override: float
    slowest_transfer: str
    peak_shear_n: float  # the largest peak |F_x|, |F_y| over the transfers at ``override``, N


def peak_at(transfer: Transfer, override: float, obj: RegisteredObject, strut: StrutPlant, cell: Cell) -> float:
    """Peak |F_x|, |F_y| (N) of ``obj`` carried along ``transfer`` at the uniform ``override``."""
    episode = execute(FixedTiming(transfer.scaled(override)), strut, obj.payload, transfer.q_start, cell.settings)
    return float(episode.peak_shear.max())


def tune_object(obj: RegisteredObject, transfers: list[Transfer], strut: StrutPlant, cell: Cell) -> TunedObject:
    """The override of ``obj`` on ``transfers`` (module docstring); :class:`InputError` where none exists."""
    limit = cell.settings.violation_n
    found = [speed_adjust(tr, strut, obj.payload, cell.settings) for tr in transfers]
    for tr, f in zip(transfers, found):
        if not f.feasible:
            raise InputError(
                f"registry: objects: {obj.name}: no acceleration override down to {MIN_OVERRIDE} keeps it under "
                f"{limit:g} N on {tr.name}"
            )
    slowest = min(range(len(found)), key=lambda i: found[i].override)
    override = math.floor(found[slowest].override / OVERRIDE_STEP + 1e-9) * OVERRIDE_STEP
    while True:
        override = round(max(override, MIN_OVERRIDE), 3)
        peak = max(peak_at(tr, override, obj, strut, cell) for tr in transfers)
        if peak <= limit or override <= MIN_OVERRIDE:
            break
        override -= OVERRIDE_STEP
    return TunedObject(obj.name, obj.mass_kg, obj.acceleration_override, override, transfers[slowest].name, peak)


def tune_registry(
    cell: Cell, registry: Registry, run_dir: Path | None = None
) -> tuple[Registry, list[TunedObject], list[str]]:
    """Every object of ``registry`` tuned on the shift's transfers (those of the run ``run_dir``, whose
    pools' paths they avoid, or of no run): the tuned registry, each object's tuning, the transfers' names."""
    strut = cell.strut_plant(cell.shift_plant)
    shift = shift_transfers(cell, strut, heaviest_object(cell.recipe, registry), run_dir)
    transfers = [t.transfer for t in shift]
    tuned = [tune_object(obj, transfers, strut, cell) for obj in registry.objects]
    objects = [obj.model_copy(update={"acceleration_override": t.override}) for obj, t in zip(registry.objects, tuned)]
    return Registry(objects=objects), tuned, [tr.name for tr in transfers]
