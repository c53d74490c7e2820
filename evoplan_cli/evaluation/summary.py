"""``summary.json``: the evaluation in numbers, a contract for scripts (schema version 4).

The pydantic models below are the schema (``Summary.model_json_schema()`` prints it as JSON Schema).
Times in s, forces in N (strut shear in the sensor frame), masses in kg. A value that the trials give
no evidence for is ``null`` (never NaN).

Top level, :class:`Summary`:

- ``schema_version``, ``robot``, ``path`` ("meander"), ``recipe`` (file), ``model`` (run folder);
  ``plant``: the evaluation plant (``eval.plant``), ``rigid`` or ``fmu``, whose episodes every field but
  ``plants`` is about; ``limit``: that plant's limit, the method every time ratio is over (rigid:
  ``oracle``; FMU: ``oracle-compliant``, the compliant cup's known-plant optimum); ``learned``: the
  learned method the model is (``proposed`` or ``shear-budget``) and ``action_labels`` its actions (the
  change of the acceleration, or of the shear budget, e.g. "−10 %");
  ``trials``: number of random trials; ``heldout_requested``: ``eval.transfers`` (``path_sets``
  says how many were planned); ``planned_time_s``: the original timing's duration;
  ``violation_n``, ``drop_n``: the force limits; ``mass_bin_kg``: width of the mass bins.
- ``methods``: {method: :class:`~evoplan_cli.evaluation.schema.MethodStats`} over the random trials
  (not the paper's case): ``episodes``, ``completed`` (not dropped), ``mean_time_s``/``max_time_s``
  (transport time of the completed episodes), ``max_abs_fx_n``/``max_abs_fy_n`` (over all ticks, up
  to a drop), ``violations`` (violating waypoints, summed), ``violating_episodes``, ``drops``.
- ``case``: :class:`Case`, the paper's Fig. 9 case at ``eval.case_mass_kg``: ``mass_kg`` and
  ``methods`` {method: :class:`CaseResult`}: ``time_s`` (to the end, or to the drop), ``peak_fx_n``,
  ``peak_fy_n``, ``violations``, ``dropped``. (Version 1 called it ``case_4_89kg``.)
- ``action_rate_by_mass``: [:class:`ActionRates`] one per bin [``mass_lo_kg``, ``mass_hi_kg``) (the
  last bin includes its upper edge): ``episodes``, ``decisions`` (waypoints), ``rates`` (share of
  actions 0..5 = reductions 0..50 %, summing to 1) of ``proposed``.
- ``ratios``: [:class:`TimeRatios`] per bin: mean over the bin's trials of the per-trial time ratios
  ``proposed_over_limit`` and ``proposed_over_speed_adjust`` (trials where ``proposed`` completed).
- ``path_sets``: {``meander`` | ``heldout``: :class:`PathSet`} every method on each path set (the
  meander's random trials; the held-out RRT transfers x the random trials' masses, absent with
  ``eval.transfers: 0``): ``transfers`` (paths), ``methods`` {method: :class:`PathSetStats`} over all
  masses and ``by_mass`` [:class:`MassBin`] per bin: ``runs``, ``completed``, ``time_over_limit``
  (mean over the completed runs of T / T_limit on the same path and trial, where the limit completed;
  ``limit``: the limit's method),
  ``violating`` and ``drops`` (:class:`~evoplan_cli.evaluation.schema.Rate`: count, runs, rate and
  95 % Wilson interval), ``violating_reachable`` / ``violating_unreachable`` (the same, split by
  whether the method's strongest uniform scale can meet the limit, ``reachable`` in
  episodes.parquet), ``strongest_share_reachable`` / ``strongest_share_unreachable`` (``proposed``:
  share of its decisions at its strongest action; null for the other methods).
- ``plants``: {``rigid`` | ``fmu``: :class:`PlantResult`} every plant the trials ran on: the evaluation
  plant, and with ``eval.both_plants`` the training plant (meander trials only): its ``kind``, the FMU
  ``parameters`` the recipe sets (e.g. a cup stiffness of a robustness sweep), its ``limit`` and the
  :class:`PathSet` of its meander trials (per bin: time over its limit, violating runs and drops with
  95 % Wilson intervals, every method).
- The learned method of these ratios, rates and claims is ``proposed``, or ``shear-budget`` for a
  model of that kind (the field names keep ``proposed``).
- ``claims``: [:class:`Claim`] the paper's claims (Section IV-B, on the meander), one beyond it, and
  three on the held-out transfers: ``id``, ``statement``, ``paper`` (what the paper reports),
  ``measured`` {name: value}, ``passed`` (``null`` where the runs cannot decide, e.g. no trial below
  2 kg, no held-out transfers); a claim about a method that was not evaluated
  (``run_eval(methods=...)``) is left out, its ratios are ``null``.

Version 4 added ``plant``, ``limit``, ``learned``, ``action_labels``, ``plants`` and renamed ``time_over_oracle`` / ``proposed_over_oracle``
to ``time_over_limit`` / ``proposed_over_limit`` (the plant's limit; the near-limit claims' ids followed);
version 3 added ``path_sets`` and the held-out claims; version 2 named the case ``case``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from evoplan_cli.evaluation.schema import MethodStats, Number, Rate, Schema, method_stats, number, rate, read_contract
from evoplan_cli.recipe import LimitsSection, PlantSection, Recipe
from evoplan_cli.timing.actions import ActionSpace

SCHEMA_VERSION = 4  # 2: ``case`` instead of ``case_4_89kg``; 3: ``path_sets``, held-out claims; 4: ``plants``
SUMMARY_FILE = "summary.json"
MEANDER, HELDOUT = "meander", "heldout"  # the path sets (``path_set`` in episodes.parquet)
LIGHT_KG = 2.0  # paper: acceleration kept "until the weight ... is 2.0 kg"
HEAVY_KG = 2.5  # paper: reduced "when the weight ... exceeds 2.5 kg"
LIGHT_TOLERANCE = 0.05  # proposed within 5 % of original's time below LIGHT_KG
ORACLE_TOLERANCE = 0.10  # beyond the paper: proposed within 10 % of the plant's limit at every mass bin
RIGID, FMU = "rigid", "fmu"  # plant names (``plant`` in episodes.parquet)
LIMITS = {"pinocchio": "oracle", "fmu": "oracle-compliant"}  # the limit method of each plant kind


def plant_name(section: PlantSection) -> str:
    """``rigid`` (the Pinocchio strut) or ``fmu``."""
    return RIGID if section.kind == "pinocchio" else FMU


def limit_method(section: PlantSection) -> str:
    """The method whose time is the plant's limit (the known-plant optimum)."""
    return LIMITS[section.kind]


def evaluation_plants(recipe: Recipe) -> dict[str, PlantSection]:
    """The plants of the trials by name: ``eval.plant`` (default ``plant``), then with ``eval.both_plants``
    the training plant ``plant`` (of the other kind, checked by the recipe)."""
    evaluated = recipe.eval.plant or recipe.plant
    plants = {plant_name(evaluated): evaluated}
    if recipe.eval.both_plants:
        plants[plant_name(recipe.plant)] = recipe.plant
    return plants


class CaseResult(Schema):
    time_s: float
    peak_fx_n: float
    peak_fy_n: float
    violations: int
    dropped: bool


class Case(Schema):
    mass_kg: float
    methods: dict[str, CaseResult]


class ActionRates(Schema):
    mass_lo_kg: float
    mass_hi_kg: float
    episodes: int
    decisions: int
    rates: list[float] | None


class TimeRatios(Schema):
    mass_lo_kg: float
    mass_hi_kg: float
    episodes: int
    proposed_over_limit: Number
    proposed_over_speed_adjust: Number


class Claim(Schema):
    id: str
    statement: str
    paper: str
    measured: dict[str, Number | bool | int]
    passed: bool | None


class PathSetStats(Schema):
    runs: int
    completed: int
    time_over_limit: Number
    violating: Rate
    drops: Rate
    violating_reachable: Rate
    violating_unreachable: Rate
    strongest_share_reachable: Number
    strongest_share_unreachable: Number


class MassBin(Schema):
    mass_lo_kg: float
    mass_hi_kg: float
    methods: dict[str, PathSetStats]


class PathSet(Schema):
    transfers: int
    limit: str
    methods: dict[str, PathSetStats]
    by_mass: list[MassBin]


class PlantResult(Schema):
    kind: str
    parameters: dict[str, float]
    limit: str
    meander: PathSet


class Summary(Schema):
    schema_version: int
    robot: str
    path: str
    recipe: str
    model: str
    plant: str
    limit: str
    learned: str
    action_labels: list[str]
    trials: int
    heldout_requested: int
    planned_time_s: float
    violation_n: float
    drop_n: float
    mass_bin_kg: float
    methods: dict[str, MethodStats]
    case: Case
    action_rate_by_mass: list[ActionRates]
    ratios: list[TimeRatios]
    path_sets: dict[str, PathSet]
    plants: dict[str, PlantResult]
    claims: list[Claim]


def bin_edges(lo: float, hi: float, width: float) -> np.ndarray:
    """Bin edges from ``lo`` over [lo, hi], ``width`` apart (kg; the last edge at or above ``hi``)."""
    count = max(1, int(math.ceil((hi - lo) / width - 1e-9)))
    return lo + width * np.arange(count + 1)


def mass_bins(recipe: Recipe) -> np.ndarray:
    """Bin edges over the recipe's mass range, ``eval.bin_width_kg`` apart (kg)."""
    return bin_edges(*recipe.eval.mass_range_kg, recipe.eval.bin_width_kg)


def summary_bins(summary: dict) -> np.ndarray:
    """The mass bin edges (kg) of a summary."""
    bins = summary["ratios"]
    return np.array([b["mass_lo_kg"] for b in bins] + [bins[-1]["mass_hi_kg"]])


def bin_index(mass_kg: np.ndarray | pd.Series, edges: np.ndarray) -> np.ndarray:
    """Bin of each mass; the last bin includes its upper edge."""
    return np.clip(np.searchsorted(edges, np.asarray(mass_kg), side="right") - 1, 0, len(edges) - 2)


def case_result(row: tuple) -> CaseResult:
    """The paper's case for one method, from an ``itertuples`` row of the episodes."""
    return CaseResult(
        time_s=row.executed_time_s,
        peak_fx_n=row.peak_fx_n,
        peak_fy_n=row.peak_fy_n,
        violations=row.violations,
        dropped=row.dropped,
    )


def action_rates(proposed: pd.DataFrame, edges: np.ndarray, n_actions: int) -> list[ActionRates]:
    """Share of each of the ``n_actions`` actions per mass bin (paper Fig. 7), over all waypoints of the
    bin's episodes."""
    bins = bin_index(proposed.mass_kg, edges)
    table = []
    for b in range(len(edges) - 1):
        actions = np.concatenate([np.asarray(a, dtype=int) for a in proposed.actions[bins == b]] or [np.zeros(0, int)])
        counts = np.bincount(actions, minlength=n_actions)
        rates = (counts / counts.sum()).tolist() if counts.sum() else None
        table.append(
            ActionRates(
                mass_lo_kg=edges[b],
                mass_hi_kg=edges[b + 1],
                episodes=int((bins == b).sum()),
                decisions=int(counts.sum()),
                rates=rates,
            )
        )
    return table


def paired(trials: pd.DataFrame, column: str) -> pd.DataFrame:
    """One row per trial, one column per method."""
    return trials.pivot(index="trial", columns="method", values=column)


def time_ratios(
    trials: pd.DataFrame, edges: np.ndarray, learned: str = "proposed", limit: str = "oracle"
) -> list[TimeRatios]:
    """Per-trial learned/limit and learned/speed-adjust time ratios (completed runs of ``learned``), per bin."""
    time, dropped, mass = paired(trials, "executed_time_s"), paired(trials, "dropped"), paired(trials, "mass_kg")
    missing = pd.Series(np.nan, index=time.index)  # a method that was not evaluated
    learned_time = time.get(learned, missing)
    ratio = pd.DataFrame(
        {
            "mass_kg": mass.max(axis=1),  # the trial's mass, the same for every method
            "limit": learned_time / time.get(limit, missing),
            "speed_adjust": learned_time / time.get("speed-adjust", missing),
        }
    )[~dropped.get(learned, pd.Series(True, index=time.index)).astype(bool)]  # completed runs of the learned method
    bins = bin_index(ratio.mass_kg, edges)
    return [
        TimeRatios(
            mass_lo_kg=edges[b],
            mass_hi_kg=edges[b + 1],
            episodes=int((bins == b).sum()),
            proposed_over_limit=number(ratio.limit[bins == b].mean()),
            proposed_over_speed_adjust=number(ratio.speed_adjust[bins == b].mean()),
        )
        for b in range(len(edges) - 1)
    ]


def limit_ratio(runs: pd.DataFrame, limit: str) -> pd.Series:
    """Per row: executed time over the ``limit`` method's on the same path and trial (NaN where either
    dropped, or the limit did not run)."""
    reference_runs = runs[runs.method == limit].set_index(["path", "trial"])
    reference = reference_runs.executed_time_s.where(~reference_runs.dropped.astype(bool))
    keys = pd.MultiIndex.from_frame(runs[["path", "trial"]])
    ratio = runs.executed_time_s.to_numpy() / reference.reindex(keys).to_numpy(dtype=float)
    return pd.Series(np.where(runs.dropped.astype(bool), np.nan, ratio), index=runs.index)


def strongest_share(proposed: pd.DataFrame, n_actions: int) -> Number:
    """Share of the decisions of these ``proposed`` runs at the strongest action (index ``n_actions - 1``)."""
    actions = np.concatenate([np.asarray(a, dtype=int) for a in proposed.actions] or [np.zeros(0, int)])
    return float(np.mean(actions == n_actions - 1)) if len(actions) else None


def path_set_stats(runs: pd.DataFrame, ratio: pd.Series, n_actions: int, method: str) -> PathSetStats:
    """One method over some runs of a path set; ``ratio``: their :func:`limit_ratio`."""
    violating, reach = runs.violations > 0, runs.reachable
    can, cannot = reach.eq(True), reach.eq(False)
    share = (lambda rows: strongest_share(rows, n_actions)) if method == "proposed" else (lambda rows: None)
    return PathSetStats(
        runs=len(runs),
        completed=int((~runs.dropped.astype(bool)).sum()),
        time_over_limit=number(ratio.mean()) if ratio.notna().any() else None,
        violating=rate(violating),
        drops=rate(runs.dropped),
        violating_reachable=rate(violating[can]),
        violating_unreachable=rate(violating[cannot]),
        strongest_share_reachable=share(runs[can]),
        strongest_share_unreachable=share(runs[cannot]),
    )


def path_set(runs: pd.DataFrame, edges: np.ndarray, n_actions: int, limit: str) -> PathSet:
    """:class:`PathSet` of the (random-trial) runs of one path set, every method, overall and per mass bin;
    times over the ``limit`` method's."""
    ratio, bins = limit_ratio(runs, limit), bin_index(runs.mass_kg, edges)
    methods = list(dict.fromkeys(runs.method))

    def stats(mask: np.ndarray) -> dict[str, PathSetStats]:
        mine = {m: mask & (runs.method == m).to_numpy() for m in methods}
        return {m: path_set_stats(runs[sel], ratio[sel], n_actions, m) for m, sel in mine.items()}

    return PathSet(
        transfers=int(runs.path.nunique()),
        limit=limit,
        methods=stats(np.ones(len(runs), bool)),
        by_mass=[
            MassBin(mass_lo_kg=edges[b], mass_hi_kg=edges[b + 1], methods=stats(bins == b))
            for b in range(len(edges) - 1)
        ],
    )


def heldout_claims(heldout: PathSet | None, learned: str = "proposed") -> list[Claim]:
    """Beyond the paper, on transfers no method was trained or tuned on: the learned method never drops,
    never violates where its actions can meet the limit, and stays within 10 % of the plant's limit in
    every mass bin."""
    proposed = heldout.methods.get(learned) if heldout is not None else None
    ran = proposed is not None and proposed.runs > 0
    bins = [(b.methods[learned].time_over_limit, b.mass_lo_kg) for b in heldout.by_mass] if ran else []
    worst = max(((r, lo) for r, lo in bins if r is not None), default=(None, None))
    where = f"on the {heldout.transfers if heldout else 0} held-out transfers"
    drops = proposed.drops if ran else None
    unsafe = proposed.violating_reachable if ran else None
    return [
        Claim(
            id=f"heldout-{learned}-no-drops",
            statement=f"{where} '{learned}' never drops the object",
            paper="(beyond the paper: the paper evaluates the meander only)",
            measured={"drops": drops.count, "runs": drops.runs, "upper_95_pct": number(100 * drops.hi)}
            if drops
            else {},
            passed=drops.count == 0 if drops else None,
        ),
        Claim(
            id=f"heldout-{learned}-safe-where-reachable",
            statement=f"{where} '{learned}' has no violating run wherever its strongest action meets the limit; "
            "the runs where none can are counted apart",
            paper="(beyond the paper)",
            measured={
                "violating_reachable": unsafe.count,
                "reachable_runs": unsafe.runs,
                "upper_95_pct": number(100 * unsafe.hi) if unsafe.hi is not None else None,
                "unreachable_runs": proposed.violating_unreachable.runs,
                "violating_unreachable": proposed.violating_unreachable.count,
                "strongest_share_unreachable": proposed.strongest_share_unreachable,
            }
            if unsafe
            else {},
            passed=unsafe.count == 0 if unsafe and unsafe.runs else None,
        ),
        Claim(
            id=f"heldout-{learned}-near-limit",
            statement=f"{where} '{learned}' within {100 * ORACLE_TOLERANCE:g} % of the time of "
            f"'{heldout.limit if heldout else 'oracle'}' (the plant's limit) in every mass bin",
            paper="(beyond the paper)",
            measured={"worst_bin_ratio": worst[0], "worst_bin_lo_kg": worst[1]},
            passed=worst[0] <= 1 + ORACLE_TOLERANCE if worst[0] is not None else None,
        ),
    ]


def rank_correlation(x: pd.Series, y: pd.Series) -> Number:
    """Spearman's rho (Pearson correlation of the ranks, ties averaged); None if either is constant."""
    rx, ry = x.rank().to_numpy(), y.rank().to_numpy()
    if len(rx) < 2 or rx.std() == 0 or ry.std() == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def case_claims(case: Case, violation_n: float, drop_n: float, learned: str = "proposed") -> list[Claim]:
    """Paper Fig. 9: at the case mass, original drops, the learned method stays within the limit and beats
    speed-adjust (each claim only if its methods were evaluated)."""
    methods = case.methods
    peak = {method: max(c.peak_fx_n, c.peak_fy_n) for method, c in methods.items()}
    mass = f"at {case.mass_kg:g} kg"
    found = []
    if "original" in methods:
        original = methods["original"]
        found.append(
            Claim(
                id="original-drops-at-case",
                statement=f"{mass} 'original' exceeds {drop_n:g} N and drops",
                paper="-25 N crossed at 0.4 s, the object falls",
                measured={"peak_shear_n": peak["original"], "dropped": original.dropped, "time_s": original.time_s},
                passed=peak["original"] > drop_n and original.dropped,
            )
        )
    if learned not in methods:
        return found
    proposed = methods[learned]
    stable = peak[learned] <= violation_n and not proposed.dropped
    found.append(
        Claim(
            id=f"{learned}-within-limit-at-case",
            statement=f"{mass} '{learned}' stays within +-{violation_n:g} N and does not drop",
            paper="within +-15 N, no fall",
            measured={"peak_fx_n": proposed.peak_fx_n, "peak_fy_n": proposed.peak_fy_n, "dropped": proposed.dropped},
            passed=stable,
        )
    )
    if "speed-adjust" in methods:
        adjusted = methods["speed-adjust"]
        shorter = 1.0 - proposed.time_s / adjusted.time_s
        found.append(
            Claim(
                id=f"{learned}-faster-than-speed-adjust-at-case",
                statement=f"{mass} '{learned}' completes within the limit and faster than 'speed-adjust'",
                paper="1.7 s vs 2.6 s, 35 % shorter",
                measured={
                    "proposed_time_s": proposed.time_s,
                    "speed_adjust_time_s": adjusted.time_s,
                    "shorter_pct": 100.0 * shorter,
                },
                passed=stable and shorter > 0,
            )
        )
    return found


def reducing_share_claim(policy: pd.DataFrame) -> Claim:
    """Paper Fig. 7: the share of waypoints with a reducing action (k > 0) rises with mass."""
    reducing = policy.actions.map(lambda a: float(np.mean(np.asarray(a) > 0)) if len(a) else 0.0)
    light, heavy = reducing[policy.mass_kg < LIGHT_KG], reducing[policy.mass_kg >= HEAVY_KG]
    rho = rank_correlation(policy.mass_kg, reducing)
    rises = rho is not None and rho > 0 and heavy.mean() > light.mean()
    return Claim(
        id="reducing-actions-rise-with-mass",
        statement="the share of reducing actions rises with mass (rank correlation > 0, "
        f"share at >= {HEAVY_KG:g} kg above share below {LIGHT_KG:g} kg)",
        paper="more reducing actions as the weight increases (Fig. 7)",
        measured={
            "spearman_rho": rho,
            "share_below_light": number(light.mean()),
            "share_above_heavy": number(heavy.mean()),
        },
        passed=None if light.empty or heavy.empty else bool(rises),
    )


def light_claim(trials: pd.DataFrame, learned: str = "proposed") -> Claim:
    """Paper Fig. 8: below ~2 kg the policy keeps the original speed (time within 5 %, no drop)."""
    time, dropped = paired(trials, "executed_time_s"), paired(trials, "dropped").astype(bool)
    light = paired(trials, "mass_kg")[learned] < LIGHT_KG
    completed = ~(dropped["original"] | dropped[learned])
    slowdown = (time[learned] / time["original"] - 1.0)[light & completed]
    kept = bool(completed[light].all() and slowdown.max() <= LIGHT_TOLERANCE)
    return Claim(
        id=f"{learned}-light-matches-original",
        statement=f"below {LIGHT_KG:g} kg '{learned}' is within {100 * LIGHT_TOLERANCE:g} % of the time of 'original'",
        paper="acceleration unchanged up to 2.0 kg (Fig. 8)",
        measured={"max_slowdown_pct": number(100.0 * slowdown.max()), "trials": int(light.sum())},
        passed=kept if light.any() else None,
    )


def limit_claim(
    bins: list[TimeRatios], proposed: MethodStats, learned: str = "proposed", limit: str = "oracle"
) -> Claim:
    """Beyond the paper: the policy's time within 10 % of the plant's limit (``limit``) in every mass bin, safely."""
    measured = [b for b in bins if b.proposed_over_limit is not None]
    worst = max(measured, key=lambda b: b.proposed_over_limit, default=None)
    safe = proposed.violations == 0 and proposed.drops == 0
    return Claim(
        id=f"{learned}-near-limit",
        statement=f"'{learned}' within {100 * ORACLE_TOLERANCE:g} % of the time of '{limit}' (the plant's limit) "
        "in every mass bin, with no violations and no drops",
        paper="(beyond the paper)",
        measured={
            "worst_bin_ratio": worst.proposed_over_limit if worst else None,
            "worst_bin_lo_kg": worst.mass_lo_kg if worst else None,
            "violations": proposed.violations,
            "drops": proposed.drops,
        },
        passed=bool(worst.proposed_over_limit <= 1 + ORACLE_TOLERANCE and safe) if worst else None,
    )


def claims(
    trials: pd.DataFrame,
    case: Case,
    stats: dict[str, MethodStats],
    bins: list[TimeRatios],
    limits: LimitsSection,
    learned: str = "proposed",
    limit: str = "oracle",
) -> list[Claim]:
    """The paper's claims of Section IV-B and one beyond it, each with its measured values: those whose
    methods were evaluated."""
    case_found = case_claims(case, limits.violation_n, limits.drop_n, learned)
    if learned not in stats:
        return case_found
    proposed = stats[learned]
    no_drops = Claim(
        id=f"{learned}-no-drops",
        statement=f"over the trials '{learned}' never drops the object",
        paper="no fall over 50 trials",
        measured={"drops": proposed.drops, "trials": proposed.episodes},
        passed=proposed.drops == 0,
    )
    return [
        *case_found,
        no_drops,
        reducing_share_claim(trials[trials.method == learned]),
        *([light_claim(trials, learned)] if "original" in stats else []),
        *([limit_claim(bins, proposed, learned, limit)] if limit in stats else []),
    ]


def plant_result(runs: pd.DataFrame, edges: np.ndarray, n_actions: int, section: PlantSection) -> PlantResult:
    """:class:`PlantResult` of one plant's meander runs (random trials)."""
    limit = limit_method(section)
    return PlantResult(
        kind=section.kind,
        parameters={k: float(v) for k, v in section.parameters.items()},
        limit=limit,
        meander=path_set(runs, edges, n_actions, limit),
    )


def summarize(
    episodes: pd.DataFrame, recipe: Recipe, model_dir: Path, actions: ActionSpace, learned: str = "proposed"
) -> dict:
    """``summary.json`` from the rows of ``episodes.parquet`` (any of the methods; the policy, ``learned``:
    ``proposed`` or ``shear-budget``, has the scales ``actions``; ratios and claims are about it). The
    paper's figures and claims are the meander's on the evaluation plant; ``plants`` has every plant's."""
    plants, n_actions = evaluation_plants(recipe), len(actions)
    name, section = next(iter(plants.items()))
    limit = limit_method(section)
    on_plant = episodes[episodes.plant == name]
    meander = on_plant[on_plant.path_set == MEANDER]
    trials, cases = meander[~meander.case], meander[meander.case]
    edges = mass_bins(recipe)
    stats = {m: method_stats(group) for m, group in trials.groupby("method", sort=False)}
    case = Case(
        mass_kg=float(cases.mass_kg.iloc[0]), methods={row.method: case_result(row) for row in cases.itertuples()}
    )
    bins = time_ratios(trials, edges, learned, limit)
    sets = {
        set_name: path_set(runs[~runs.case], edges, n_actions, limit)
        for set_name, runs in ((MEANDER, meander), (HELDOUT, on_plant[on_plant.path_set == HELDOUT]))
        if len(runs)
    }
    per_plant = {}
    for plant, plant_section in plants.items():
        runs = episodes[(episodes.plant == plant) & (episodes.path_set == MEANDER) & ~episodes.case.astype(bool)]
        if len(runs):
            per_plant[plant] = plant_result(runs, edges, n_actions, plant_section)
    summary = Summary(
        schema_version=SCHEMA_VERSION,
        robot=str(meander.robot.iloc[0]),
        path=MEANDER,
        recipe=str(recipe.source),
        model=str(model_dir),
        plant=name,
        limit=limit,
        learned=learned,
        action_labels=[actions.label(a) for a in range(n_actions)],
        trials=recipe.eval.trials,
        heldout_requested=recipe.eval.transfers,
        planned_time_s=float(meander.planned_time_s.iloc[0]),
        violation_n=recipe.limits.violation_n,
        drop_n=recipe.limits.drop_n,
        mass_bin_kg=recipe.eval.bin_width_kg,
        methods=stats,
        case=case,
        action_rate_by_mass=action_rates(trials[trials.method == learned], edges, n_actions),
        ratios=bins,
        path_sets=sets,
        plants=per_plant,
        claims=[
            *claims(trials, case, stats, bins, recipe.limits, learned, limit),
            *(heldout_claims(sets.get(HELDOUT), learned) if learned in set(on_plant.method) else []),
        ],
    )
    return summary.model_dump(mode="json")


def read_summary(folder: Path) -> dict:
    """``folder/summary.json``, validated (one :class:`InputError` line for a bad or older file)."""
    return read_contract(folder / SUMMARY_FILE, Summary, SCHEMA_VERSION)


def rate_text(r: dict) -> str:
    """``k/n [lo–hi %]`` of a :class:`~evoplan_cli.evaluation.schema.Rate` (its 95 % Wilson interval)."""
    if not r["runs"]:
        return "0/0"
    return f"{r['count']}/{r['runs']} [{100 * r['lo']:.0f}–{100 * r['hi']:.0f} %]"


def summary_text(summary: dict) -> str:
    """Terminal lines: one per method (over the trials), one per claim."""
    lines = [f"{summary['trials']} trials on the {summary['path']} (planned {summary['planned_time_s']:.3f} s):"]
    for method, st in summary["methods"].items():
        mean = "–" if st["mean_time_s"] is None else f"{st['mean_time_s']:.3f} s"
        lines.append(
            f"  {method:<24} mean T {mean:>8}  max |Fx| {st['max_abs_fx_n']:5.1f} N |Fy| {st['max_abs_fy_n']:5.1f} N  "
            f"violating waypoints {st['violations']:3d}  drops {st['drops']}"
        )
    heldout = summary["path_sets"].get(HELDOUT)
    if heldout is not None:
        lines.append(
            f"held-out: {heldout['transfers']} transfers (of {summary['heldout_requested']} asked for) x the trials' masses:"
        )
        for method, st in heldout["methods"].items():
            ratio = "–" if st["time_over_limit"] is None else f"{st['time_over_limit']:.3f}"
            lines.append(
                f"  {method:<24} T/{heldout['limit']} {ratio:>6}  violating runs {rate_text(st['violating'])}  "
                f"drops {rate_text(st['drops'])}  violating where reachable {rate_text(st['violating_reachable'])}, "
                f"unreachable {rate_text(st['violating_unreachable'])}"
            )
    for plant, result in summary["plants"].items():
        meander, limit = result["meander"], result["limit"]
        lines.append(f"on the {plant} plant (limit {limit}), meander trials, worst 0.5 kg bin / all masses:")
        for method, st in meander["methods"].items():
            worst = max(
                (b["methods"][method]["time_over_limit"] or 0.0 for b in meander["by_mass"] if method in b["methods"]),
                default=0.0,
            )
            ratio = "–" if st["time_over_limit"] is None else f"{worst:.3f} / {st['time_over_limit']:.3f}"
            lines.append(
                f"  {method:<24} T/{limit} {ratio:>13}  violating runs {rate_text(st['violating'])}  "
                f"drops {rate_text(st['drops'])}"
            )
    lines.append("claims:")
    for claim in summary["claims"]:
        verdict = {True: "pass", False: "FAIL", None: "n/a "}[claim["passed"]]
        lines.append(f"  [{verdict}] {claim['statement']}")
    return "\n".join(lines)
