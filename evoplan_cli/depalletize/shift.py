"""A depalletizing shift (paper Fig. 3, Phase 2): registered objects use their tuned speed (the
registry's override, ``evoplan registry tune``), unknown objects the learned policy; compared with
"every object at the worst-case manual speed" and with the oracle.

Each pick moves one object pallet -> conveyor along one of ``depalletize.transfers`` held-out RRT
transfers (:meth:`~evoplan_cli.cell.Cell.heldout_transfers`, the evaluation's stream: never in a
transfer pool of the model's run folder; timed like every RRT transfer, under ``timing.*_scaling``);
its cycle is the loaded transfer + the empty return (the path's original timing) + the handling time.
Throughput counts completed picks (a dropped object is a failed pick whose time still elapses).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from evoplan_cli.baselines.methods import baseline_timing
from evoplan_cli.baselines.speed_adjust import SpeedAdjustment, speed_adjust
from evoplan_cli.cell import Cell
from evoplan_cli.data import atomic_write, write_meta, write_table
from evoplan_cli.depalletize.registry import Registry
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.learning.transfers import run_heldout
from evoplan_cli.plant import Payload
from evoplan_cli.progress import tracked
from evoplan_cli.recipe import Recipe
from evoplan_cli.simulation.executor import Episode, FixedTiming, TimingSource, execute
from evoplan_cli.simulation.plant_interface import StrutPlant
from evoplan_cli.timing.transfer import Transfer

#: registered objects at their tuned override and unknown ones under the model (``proposed`` or
#: ``shear-budget``, its ``timing`` column says which); every object at the worst-case override; the plant's
#: limit with the true mass (``oracle``, on an FMU plant the compliant cup's, ``oracle-compliant``)
STRATEGIES: tuple[str, ...] = ("registry+learned", "worst-case", "oracle")
SHIFT_SCHEMA = pa.schema(
    [
        ("strategy", pa.string()),
        ("pick_index", pa.int64()),
        ("object", pa.string()),
        ("registered", pa.bool_()),
        ("mass_kg", pa.float64()),
        ("transfer", pa.int64()),
        ("timing", pa.string()),
        ("executed_time_s", pa.float64()),
        ("return_time_s", pa.float64()),
        ("handling_time_s", pa.float64()),
        ("cycle_time_s", pa.float64()),
        ("peak_fx_n", pa.float64()),
        ("peak_fy_n", pa.float64()),
        ("violations", pa.int64()),
        ("dropped", pa.bool_()),
    ]
)


@dataclass(frozen=True)
class Pick:
    index: int
    name: str
    registered: bool
    payload: Payload
    override: float | None  # the registered object's acceleration override
    transfer: int


def shift_picks(recipe: Recipe, registry: Registry, n_transfers: int) -> list[Pick]:
    """The shift's picks, drawn with the section's seed (default the recipe's)."""
    section = recipe.depalletize
    rng = np.random.default_rng(section.seed if section.seed is not None else recipe.seed)
    low, high = section.unknown_mass_range_kg
    picks = []
    for i in range(section.picks):
        transfer = i % n_transfers
        if rng.random() >= section.unknown_share:
            obj = registry.objects[int(rng.integers(len(registry.objects)))]
            picks.append(Pick(i, obj.name, True, obj.payload, obj.acceleration_override, transfer))
        else:
            picks.append(Pick(i, "unknown", False, Payload(float(rng.uniform(low, high))), None, transfer))
    return picks


@dataclass(frozen=True)
class ShiftTransfer:
    """A pallet -> conveyor transfer of the shift, with its worst-case manual timing."""

    transfer: Transfer
    worst_case: TimingSource


def heaviest_object(recipe: Recipe, registry: Registry) -> Payload:
    """The heaviest object of a shift: the unknown objects' upper mass or the heaviest registered one."""
    return Payload(max([recipe.depalletize.unknown_mass_range_kg[1], *(o.mass_kg for o in registry.objects)]))


def shift_transfers(cell: Cell, strut: StrutPlant, heaviest: Payload, run_dir: Path | None) -> list[ShiftTransfer]:
    """The shift's ``depalletize.transfers`` held-out RRT transfers of the run ``run_dir`` (none of its
    pools' paths; ``learning.transfers.run_heldout``), in the held-out stream's order (a shift of n
    transfers is the first n of a longer one).

    A transfer is kept only if one acceleration override keeps the heaviest object under the shear
    limit on it: RRT may tilt the tool so far that gravity alone, which no timing reduces, exceeds the
    limit for a heavy box, and a cell would not route its boxes that way.
    """
    worst: dict[str, SpeedAdjustment] = {}

    def carries(transfer: Transfer) -> bool:
        worst[transfer.name] = speed_adjust(transfer, strut, heaviest, cell.settings)
        return worst[transfer.name].feasible

    heldout = run_heldout(cell, run_dir, cell.recipe.depalletize.transfers, "depalletize.transfers", carries)
    return [ShiftTransfer(tr, FixedTiming(worst[tr.name].trajectory)) for tr in heldout.transfers]


class ShiftRunner:
    """Times and executes the picks of a shift under each strategy."""

    def __init__(self, cell: Cell, policy: LearnedPolicy, strut: StrutPlant, transfers: list[ShiftTransfer]) -> None:
        self.cell, self.policy, self.strut, self.transfers = cell, policy, strut, transfers
        self.cup = cell.cup_model(cell.shift_plant)  # the shift plant's compliant cup (None: the rigid strut)

    def _timing(self, strategy: str, pick: Pick) -> tuple[TimingSource, str, object]:
        tr = self.transfers[pick.transfer].transfer
        if strategy == "worst-case":
            return self.transfers[pick.transfer].worst_case, "worst-case override", None
        if strategy == "oracle":
            method = "oracle" if self.cup is None else "oracle-compliant"
            cell = self.cell
            timing, _ = baseline_timing(
                method, tr, cell.plant, self.strut, pick.payload, cell.settings, cell.worst_case, cup=self.cup
            )
            return timing, method, None
        if pick.registered:
            return FixedTiming(tr.scaled(pick.override)), "hand-tuned", None
        timing, controller = self.policy.episode(tr, self.cell.plant, self.cell.settings.dt)
        return timing, self.policy.method, controller

    def run(self, strategy: str, pick: Pick) -> tuple[dict, Episode]:
        timing, label, controller = self._timing(strategy, pick)
        tr = self.transfers[pick.transfer].transfer
        kwargs = {"controller": controller} if controller is not None else {}
        episode = execute(timing, self.strut, pick.payload, tr.q_start, self.cell.settings, seed=pick.index, **kwargs)
        back, handling = tr.original().duration, self.cell.recipe.depalletize.handling_time_s
        peak = episode.peak_shear
        row = {
            "strategy": strategy,
            "pick_index": pick.index,
            "object": pick.name,
            "registered": pick.registered,
            "mass_kg": pick.payload.mass_kg,
            "transfer": pick.transfer,
            "timing": label,
            "executed_time_s": episode.executed_time_s,
            "return_time_s": back,
            "handling_time_s": handling,
            "cycle_time_s": episode.executed_time_s + back + handling,
            "peak_fx_n": float(peak[0]),
            "peak_fy_n": float(peak[1]),
            "violations": episode.violations,
            "dropped": episode.dropped,
        }
        return row, episode


def totals(rows: list[dict]) -> dict:
    """Shift totals of one strategy: sums over its picks, and completed picks per hour."""
    cycle = float(sum(r["cycle_time_s"] for r in rows))
    completed = sum(not r["dropped"] for r in rows)
    return {
        "picks": len(rows),
        "completed": completed,
        "drops": sum(r["dropped"] for r in rows),
        "violations": int(sum(r["violations"] for r in rows)),
        "transfer_time_s": float(sum(r["executed_time_s"] for r in rows)),
        "cycle_time_s": cycle,
        "picks_per_hour": 3600.0 * completed / cycle if cycle > 0 else 0.0,
    }


def run_depalletize(cell: Cell, registry: Registry, policy: LearnedPolicy, model_dir: Path, folder: Path) -> dict:
    """The shift under every strategy; writes ``shift.parquet``, ``depalletize.json`` and
    ``meta/info.json`` into ``folder`` and returns the report."""
    recipe = cell.recipe
    strut = cell.strut_plant(cell.shift_plant)
    transfers = shift_transfers(cell, strut, heaviest_object(recipe, registry), model_dir)
    picks = shift_picks(recipe, registry, len(transfers))
    runner = ShiftRunner(cell, policy, strut, transfers)
    shift = [(strategy, pick) for strategy in STRATEGIES for pick in picks]
    rows = [runner.run(strategy, pick)[0] for strategy, pick in tracked(shift, "depalletize", len(shift), "picks")]
    report = {s: totals([r for r in rows if r["strategy"] == s]) for s in STRATEGIES}
    mixed, worst, oracle = (report[s]["picks_per_hour"] for s in STRATEGIES)
    report["comparison"] = {
        "throughput_gain_vs_worst_case": mixed / worst - 1.0 if worst > 0 else None,
        "throughput_share_of_oracle": mixed / oracle if oracle > 0 else None,
        "registered_picks": sum(p.registered for p in picks),
        "unknown_picks": sum(not p.registered for p in picks),
    }
    write_table(folder / "shift.parquet", rows, SHIFT_SCHEMA)
    text = json.dumps(report, indent=2).encode()
    atomic_write(folder / "depalletize.json", lambda f: f.write(text))
    write_meta(
        folder,
        recipe,
        tables=["shift.parquet"],
        registry=registry.model_dump(mode="json"),
        model=str(model_dir),
        transfers=[t.transfer.name for t in transfers],
    )
    return report


def report_text(report: dict, folder: Path) -> str:
    lines = [f"{'strategy':<20}{'picks/h':>9}{'done':>6}{'drops':>7}{'viol.':>7}{'transfer s':>12}{'cycle s':>10}"]
    for s in STRATEGIES:
        t = report[s]
        lines.append(
            f"{s:<20}{t['picks_per_hour']:>9.1f}{t['completed']:>6}{t['drops']:>7}{t['violations']:>7}"
            f"{t['transfer_time_s']:>12.2f}{t['cycle_time_s']:>10.2f}"
        )
    gain = report["comparison"]["throughput_gain_vs_worst_case"]
    if gain is not None:
        lines.append(f"registry + learned policy: {100 * gain:+.1f} % picks/h against the worst-case manual speed")
    lines.append(f"wrote {folder}")
    return "\n".join(lines)
