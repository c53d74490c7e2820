"""Evaluation stage: trials, summary.json against hand-computed values, and `evoplan run` end to end.

The end-to-end run is a tiny recipe (2 planned transfers, 24 training episodes, 3 trials): its
outputs are checked against the DESIGN.md columns, against a dense re-check of the ticks, and against
the summary recomputed here from episodes.parquet with plain pandas.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan, evoplan_main

from evoplan_cli.cell import Cell
from evoplan_cli.data import write_manifest
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.runner import METHODS, eval_trials, run_eval
from evoplan_cli.evaluation.summary import (
    HEAVY_KG,
    LIGHT_KG,
    LIGHT_TOLERANCE,
    ORACLE_TOLERANCE,
    Summary,
    rank_correlation,
    read_summary,
    summarize,
)
from evoplan_cli.recipe import load_recipe
from evoplan_cli.timing.actions import PAPER_ACTIONS

#: the methods an evaluation of a `proposed` model runs (the other learned method needs its own model)
EVALUATED = tuple(m for m in METHODS if m != "shear-budget")  # the tiny run's eval.methods
LEARNED = ("proposed", "proposed-shielded")  # the methods of the tiny run's model (it has the plan preview)

MEANDER = """
evaluation_path:
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15], [0.35, 0.00],
                [0.55, 0.00], [0.55, 0.15], [0.35, 0.15], [0.35, 0.30], [0.55, 0.30]]
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
"""
TINY = f"""
robot: ur5
seed: 3
planning:
  queries: 2
  n_waypoints: 20
  tool_orientation: level  # held-out transfers then carry every mass at rest (a tilted tool may not)
  joint_lower_rad: [-3.14159, -3.14159, -3.14159, -3.14159, -3.14159, -3.14159]
  joint_upper_rad: [3.14159, 3.14159, 3.14159, 3.14159, 3.14159, 3.14159]
{MEANDER}
train:
  episodes: 24
  n_envs: 4
  plan_preview: true  # so that proposed-shielded runs too
  learning_starts: 8
  normalizer_episodes: 4
  batch_size: 4
  epsilon_decay_episodes: 16
eval:
  trials: 3
  transfers: 2
  workers: 2
  methods: [{", ".join(m for m in METHODS if m != "shear-budget")}]  # every method a preview model runs
"""
# DESIGN.md dataset columns ("at least")
EPISODE_COLUMNS = [
    "episode_index",
    "robot",
    "method",
    "mass_kg",
    "com_offset_m",
    "obstacle_height_m",
    "seed",
    "planned_time_s",
    "executed_time_s",
    "peak_fx_n",
    "peak_fy_n",
    "violations",
    "dropped",
]
TICK_COLUMNS = {
    "episode_index": None,
    "timestamp": None,
    "q": 6,
    "qd": 6,
    "qdd": 6,
    "force": 3,
    "torque": 3,
    "accel": 3,
}
FIGURES = [
    "fig7_action_rate_by_mass.png",
    "fig8_sensor_by_mass.png",
    "fig9_force_at_case.png",
    "transport_time_by_mass.png",
    "plants_by_mass.png",
]


def write_recipe(folder: Path, text: str) -> Path:
    path = folder / "recipe.yaml"
    path.write_text(text)
    return path


# --- trials and summary, without simulation -----------------------------------------------------


def test_trials_are_seeded_and_end_with_the_case(tmp_path: Path) -> None:
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 40, seed: 7}\n"))
    trials = eval_trials(recipe)
    assert len(trials) == 41 and trials[-1].case and trials[-1].mass_kg == 4.89
    masses = np.array([t.mass_kg for t in trials[:-1]])
    assert masses.min() >= 0.0 and masses.max() <= 5.0 and masses.std() > 1.0  # uniform on 0-5 kg: std 1.44
    assert [t.index for t in trials] == list(range(41)) and not any(t.case for t in trials[:-1])
    assert eval_trials(recipe) == trials
    other = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 40, seed: 8}\n"))
    assert not np.allclose([t.mass_kg for t in eval_trials(other)[:-1]], masses)


def _episodes() -> pd.DataFrame:
    """Four trials (0.5, 1.5, 3.0, 4.0 kg) and the 4.89 kg case for every method, values chosen by hand."""
    masses = [0.5, 1.5, 3.0, 4.0, 4.89]
    table = {  # method: times, peak F_x, peak F_y, violating waypoints, dropped (4 trials + case)
        "original": ([3, 3, 3, 1.0, 1.2], [2, 5, 12, 20, 20], [3, 6, 16, 26, 25.5], [0, 0, 2, 4, 5], [0, 0, 0, 1, 1]),
        "proposed": ([3, 3.1, 3.6, 3.9, 4.0], [2, 5, 10, 12, 12], [3, 6, 13, 14.5, 14], [0] * 5, [0] * 5),
        "speed-adjust": ([3, 3, 3.8, 4.2, 4.3], [2, 5, 10, 11, 11], [3, 6, 14, 15, 15], [0] * 5, [0] * 5),
        "speed-adjust-worst-case": ([4.4] * 5, [1] * 5, [1] * 5, [0] * 5, [0] * 5),
        "oracle": ([3, 3, 3.3, 3.5, 3.4], [2, 5, 12, 15, 15], [3, 6, 15, 15, 15], [0] * 5, [0] * 5),
        "identify-oracle": ([3, 3, 3.3, 3.5, 3.4], [2, 5, 12, 15, 15], [3, 6, 15, 15, 15], [0] * 5, [0] * 5),
    }
    actions = [[0, 0, 0, 0], [0, 0, 0, 1], [1, 2, 2, 0], [3, 3, 2, 1], [3, 4, 4, 5]]
    rows = []
    for method, (time, fx, fy, violations, dropped) in table.items():
        for trial in range(5):
            rows.append(
                {
                    "robot": "ur5",
                    "path": "meander",
                    "planned_time_s": 3.0,
                    "method": method,
                    "trial": trial,
                    "case": trial == 4,
                    "mass_kg": masses[trial],
                    "executed_time_s": float(time[trial]),
                    "peak_fx_n": float(fx[trial]),
                    "peak_fy_n": float(fy[trial]),
                    "violations": violations[trial],
                    "dropped": bool(dropped[trial]),
                    "actions": actions[trial] if method == "proposed" else [],
                    "path_set": "meander",
                    "plant": "rigid",
                    "reachable": method != "original" or violations[trial] == 0,
                }
            )
    return pd.DataFrame(rows)


def test_summary_matches_hand_computation(tmp_path: Path) -> None:
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 4, bin_width_kg: 2.5}\n"))
    summary = summarize(_episodes(), recipe, tmp_path, PAPER_ACTIONS)
    Summary.model_validate(summary)
    json.dumps(summary, allow_nan=False)  # valid JSON: no NaN anywhere

    original = summary["methods"]["original"]
    assert original == {
        "episodes": 4,
        "completed": 3,
        "mean_time_s": 3.0,
        "max_time_s": 3.0,
        "max_abs_fx_n": 20.0,
        "max_abs_fy_n": 26.0,
        "violations": 6,
        "violating_episodes": 2,
        "drops": 1,
    }
    assert summary["methods"]["proposed"]["mean_time_s"] == pytest.approx((3 + 3.1 + 3.6 + 3.9) / 4)
    case = summary["case"]
    assert case["mass_kg"] == 4.89 and case["methods"]["speed-adjust"]["time_s"] == 4.3
    assert case["methods"]["original"]["dropped"]

    light, heavy = summary["action_rate_by_mass"]
    assert (light["mass_lo_kg"], light["mass_hi_kg"], heavy["mass_hi_kg"]) == (0.0, 2.5, 5.0)
    assert light["decisions"] == 8 and light["rates"] == pytest.approx([7 / 8, 1 / 8, 0, 0, 0, 0])
    assert heavy["rates"] == pytest.approx([1 / 8, 2 / 8, 3 / 8, 2 / 8, 0, 0])

    low, high = summary["ratios"]
    assert low["proposed_over_limit"] == pytest.approx((1 + 3.1 / 3) / 2)
    assert high["proposed_over_limit"] == pytest.approx((3.6 / 3.3 + 3.9 / 3.5) / 2)
    assert high["proposed_over_speed_adjust"] == pytest.approx((3.6 / 3.8 + 3.9 / 4.2) / 2)

    claims = {c["id"]: c for c in summary["claims"]}
    assert claims["original-drops-at-case"]["passed"] is True  # 25.5 N > 25 N, dropped
    assert claims["proposed-within-limit-at-case"]["passed"] is True  # 14 N
    faster = claims["proposed-faster-than-speed-adjust-at-case"]
    assert faster["passed"] is True and faster["measured"]["shorter_pct"] == pytest.approx(100 * (1 - 4.0 / 4.3))
    assert claims["proposed-no-drops"]["passed"] is True
    rise = claims["reducing-actions-rise-with-mass"]  # per-episode reducing shares 0, 1/4, 3/4, 1 at rising mass
    assert rise["passed"] is True and rise["measured"]["spearman_rho"] == pytest.approx(1.0)
    assert rise["measured"]["share_below_light"] == pytest.approx(0.125)
    assert rise["measured"]["share_above_heavy"] == pytest.approx(0.875)
    light_claim = claims["proposed-light-matches-original"]  # 3.1 s vs 3.0 s: 3.3 % slower
    assert light_claim["passed"] is True and light_claim["measured"]["max_slowdown_pct"] == pytest.approx(100 / 30)
    near = claims["proposed-near-limit"]  # the heavy bin is 10.3 % slower than the oracle
    assert near["passed"] is False and near["measured"]["worst_bin_ratio"] == pytest.approx(high["proposed_over_limit"])
    meander_claims = {k: c["passed"] for k, c in claims.items() if not k.startswith("heldout-")}
    assert meander_claims == claims_from_episodes(_episodes(), recipe)  # the helper
    assert all(c["passed"] is None for k, c in claims.items() if k.startswith("heldout-"))  # no held-out rows

    meander = summary["path_sets"]["meander"]  # the four random trials; no held-out rows: no held-out set
    assert set(summary["path_sets"]) == {"meander"} and meander["transfers"] == 1
    original = meander["methods"]["original"]  # violating at 3 and 4 kg (where it cannot reach), dropped at 4 kg
    assert original["violating"]["count"] == 2 and original["drops"]["count"] == 1 and original["runs"] == 4
    assert (original["violating_reachable"]["runs"], original["violating_unreachable"]["count"]) == (2, 2)
    assert original["time_over_limit"] == pytest.approx((1 + 1 + 3 / 3.3) / 3)  # the dropped run left out
    light_bin, heavy_bin = (b["methods"]["proposed"] for b in meander["by_mass"])
    assert heavy_bin["time_over_limit"] == pytest.approx(high["proposed_over_limit"])
    assert light_bin["violating"] == {
        "count": 0,
        "runs": 2,
        "rate": 0.0,
        "lo": 0.0,
        "hi": pytest.approx(0.657, abs=1e-3),
    }
    assert heavy_bin["strongest_share_reachable"] == 0.0 and heavy_bin["strongest_share_unreachable"] is None
    heldout = [c for c in summary["claims"] if c["id"].startswith("heldout-")]
    assert len(heldout) == 3 and all(c["passed"] is None for c in heldout)


def test_on_the_fmu_the_limit_is_oracle_compliant_and_plants_has_every_plant(tmp_path: Path) -> None:
    """The same hand-made episodes with ``oracle`` renamed ``oracle-compliant`` on the FMU: every ratio is
    over it (the figures of the rigid summary's oracle); with ``eval.both_plants`` the rigid copy of the
    episodes is ``plants.rigid``, against ``oracle``, and leaves the evaluation plant's figures alone."""
    fmu = "eval: {trials: 4, bin_width_kg: 2.5, plant: {kind: fmu, fmu: x.fmu}}\n"
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + fmu))
    rigid = summarize(
        _episodes(),
        load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 4, bin_width_kg: 2.5}\n")),
        tmp_path,
        PAPER_ACTIONS,
    )
    on_fmu = _episodes().assign(plant="fmu").replace({"method": {"oracle": "oracle-compliant"}})
    summary = summarize(on_fmu, recipe, tmp_path, PAPER_ACTIONS)
    assert (summary["plant"], summary["limit"], list(summary["plants"])) == ("fmu", "oracle-compliant", ["fmu"])
    assert (
        summary["ratios"] == rigid["ratios"] and summary["plants"]["fmu"]["meander"] == summary["path_sets"]["meander"]
    )
    assert (
        summary["plants"]["fmu"]["parameters"] == {} and summary["path_sets"]["meander"]["limit"] == "oracle-compliant"
    )
    claims = {c["id"]: c for c in summary["claims"]}
    assert (
        claims["proposed-near-limit"]["measured"]
        == {c["id"]: c for c in rigid["claims"]}["proposed-near-limit"]["measured"]
    )
    both = load_recipe(write_recipe(tmp_path, MEANDER + fmu.replace("}}", "}, both_plants: true}")))
    together = summarize(pd.concat([on_fmu, _episodes()]), both, tmp_path, PAPER_ACTIONS)
    assert list(together["plants"]) == ["fmu", "rigid"] and together["plants"]["rigid"]["limit"] == "oracle"
    assert together["plants"]["rigid"]["meander"] == rigid["path_sets"]["meander"]
    assert {k: v for k, v in together.items() if k != "plants"} == {k: v for k, v in summary.items() if k != "plants"}


def test_claims_fail_when_the_policy_misbehaves(tmp_path: Path) -> None:
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 4, bin_width_kg: 2.5}\n"))
    episodes = _episodes()
    case = (episodes.method == "proposed") & episodes.case
    episodes.loc[case, ["peak_fy_n", "executed_time_s", "dropped"]] = [26.0, 1.1, True]
    claims = {c["id"]: c["passed"] for c in summarize(episodes, recipe, tmp_path, PAPER_ACTIONS)["claims"]}
    assert claims["proposed-within-limit-at-case"] is False
    assert claims["proposed-faster-than-speed-adjust-at-case"] is False  # 1.1 s, but dropped
    assert claims["proposed-no-drops"] is True  # the case is not one of the trials
    meander_claims = {k: v for k, v in claims.items() if not k.startswith("heldout-")}
    assert meander_claims == claims_from_episodes(episodes, recipe)


#: the methods each claim is about
CLAIM_METHODS = {
    "original-drops-at-case": {"original"},
    "proposed-within-limit-at-case": {"proposed"},
    "proposed-faster-than-speed-adjust-at-case": {"proposed", "speed-adjust"},
    "proposed-no-drops": {"proposed"},
    "reducing-actions-rise-with-mass": {"proposed"},
    "proposed-light-matches-original": {"proposed", "original"},
    "proposed-near-limit": {"proposed", "oracle"},
    "heldout-proposed-no-drops": {"proposed"},  # null without held-out transfers, present with proposed
    "heldout-proposed-safe-where-reachable": {"proposed"},
    "heldout-proposed-near-limit": {"proposed"},
}


@pytest.mark.parametrize(
    "methods",
    [
        ("original",),
        ("proposed",),
        ("oracle", "speed-adjust"),
        ("proposed", "oracle"),
        ("original", "proposed", "speed-adjust", "speed-adjust-worst-case", "oracle"),  # all but one of _episodes
    ],
)
def test_a_summary_of_some_methods_is_the_full_one_restricted_to_them(tmp_path: Path, methods: tuple) -> None:
    """Every claim about evaluated methods as in the full summary, the others left out; ratios null without
    their methods."""
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 4, bin_width_kg: 2.5}\n"))
    episodes = _episodes()
    full = summarize(episodes, recipe, tmp_path, PAPER_ACTIONS)
    part = summarize(episodes[episodes.method.isin(methods)], recipe, tmp_path, PAPER_ACTIONS)
    Summary.model_validate(part)
    json.dumps(part, allow_nan=False)
    assert part["methods"] == {m: full["methods"][m] for m in methods}
    assert part["case"]["methods"] == {m: full["case"]["methods"][m] for m in methods}
    expected = [c for c in full["claims"] if CLAIM_METHODS[c["id"]] <= set(methods)]
    assert part["claims"] == expected
    for ours, theirs in zip(part["ratios"], full["ratios"]):
        for ratio, other in (("proposed_over_limit", "oracle"), ("proposed_over_speed_adjust", "speed-adjust")):
            wanted = theirs[ratio] if {"proposed", other} <= set(methods) else None
            assert ours[ratio] == wanted
    if "proposed" not in methods:
        assert all(b["rates"] is None and b["episodes"] == 0 for b in part["action_rate_by_mass"])


def test_run_eval_of_some_methods_writes_their_evaluation(tiny_recipe: Path, tmp_path: Path) -> None:
    """``run_eval(methods=...)`` without ``proposed`` needs no model: only those methods' episodes, summary
    and claims."""
    recipe = load_recipe(tiny_recipe, ["eval.trials=1", "eval.transfers=0"])
    summary = run_eval(Cell.from_recipe(recipe), tmp_path / "no-model", tmp_path / "eval", ("original", "oracle"))
    episodes = pd.read_parquet(tmp_path / "eval" / "episodes.parquet")
    assert sorted(set(episodes.method)) == ["oracle", "original"] and len(episodes) == 4  # 1 trial + the case each
    assert list(summary["methods"]) == ["original", "oracle"] == list(read_summary(tmp_path / "eval")["methods"])
    assert [c["id"] for c in summary["claims"]] == ["original-drops-at-case"]


def test_a_summary_of_schema_version_1_is_one_line_naming_the_file(tmp_path: Path) -> None:
    """Version 1 called the case ``case_4_89kg`` (one entry per method with its mass): readers refuse
    it with the version, not a KeyError."""
    recipe = load_recipe(write_recipe(tmp_path, MEANDER + "eval: {trials: 4, bin_width_kg: 2.5}\n"))
    summary = summarize(_episodes(), recipe, tmp_path, PAPER_ACTIONS)
    case = summary.pop("case")
    old = summary | {
        "schema_version": 1,
        "case_4_89kg": {m: c | {"mass_kg": case["mass_kg"]} for m, c in case["methods"].items()},
    }
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "summary.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match=r"summary.json: .*schema version 1, this code reads version 4"):
        read_summary(tmp_path / "eval")
    result = evoplan("report", str(tmp_path))  # an evaluation folder of an older evoplan: no manifest either
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "no meta/manifest.json" in result.stderr and "re-run `evoplan eval`" in result.stderr


def test_rank_correlation_with_ties() -> None:
    # ranks of x: 1, 2.5, 2.5, 4; of y: 1, 2, 3, 4 -> Pearson of the ranks, by hand: 4.5 / sqrt(4.5 * 5)
    rho = rank_correlation(pd.Series([1.0, 2.0, 2.0, 3.0]), pd.Series([10.0, 20.0, 30.0, 40.0]))
    assert rho == pytest.approx(4.5 / np.sqrt(4.5 * 5.0))
    assert rank_correlation(pd.Series([1.0, 2.0]), pd.Series([0.0, 0.0])) is None


# --- `evoplan run` end to end -------------------------------------------------------------------


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("run")
    recipe = write_recipe(folder, TINY)
    result = evoplan("run", str(recipe), "--out", str(folder / "run"))
    assert result.returncode == 0, result.stderr
    return recipe, folder / "run"


@pytest.mark.slow
def test_run_writes_every_output(run: tuple[Path, Path]) -> None:
    _, run_dir = run
    for name in [
        "pools/000/plans.parquet",
        "model.pt",
        "train_log.parquet",
        "eval/episodes.parquet",
        "eval/ticks.parquet",
        "eval/summary.json",
        "eval/meta/info.json",
        "report.md",
    ]:
        assert (run_dir / name).is_file(), name
    for name in FIGURES:
        data = (run_dir / "eval" / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
        image = plt.imread(run_dir / "eval" / "figures" / name)
        assert image.shape[0] > 300 and image.shape[1] > 300 and image.std() > 0.05, name  # drawn, not blank
    report = (run_dir / "report.md").read_text()
    assert all(f"eval/figures/{name}" in report for name in FIGURES)
    summary = read_summary(run_dir / "eval")
    for claim in summary["claims"]:
        assert claim["statement"] in report


@pytest.mark.slow
def test_episodes_and_ticks_agree(run: tuple[Path, Path]) -> None:
    _, run_dir = run
    everything = pd.read_parquet(run_dir / "eval" / "episodes.parquet")
    ticks = pd.read_parquet(run_dir / "eval" / "ticks.parquet")
    assert set(EPISODE_COLUMNS) <= set(everything.columns) and set(TICK_COLUMNS) <= set(ticks.columns)
    heldout = everything[everything.path_set == "heldout"]  # 2 transfers x 3 trials, no ticks
    assert len(heldout) == len(EVALUATED) * 2 * 3 and not heldout.case.any() and heldout.path.nunique() == 2
    assert set(ticks.episode_index) == set(everything.episode_index[everything.path_set == "meander"])
    episodes = everything[everything.path_set == "meander"]
    for column, width in TICK_COLUMNS.items():
        if width is not None:
            assert ticks[column].map(len).eq(width).all(), column
    assert len(episodes) == len(EVALUATED) * 4 and list(episodes.method.unique()) == list(EVALUATED)
    by_trial = episodes.groupby("trial")
    assert by_trial.mass_kg.nunique().eq(1).all() and by_trial.seed.nunique().eq(1).all()  # same trial for every method
    assert episodes[episodes.case].mass_kg.eq(4.89).all() and episodes.case.sum() == len(EVALUATED)
    # dense re-check: every episode's peaks, drop and time from its own ticks
    for row in episodes.itertuples():
        mine = ticks[ticks.episode_index == row.episode_index]
        force = np.vstack(mine.force.to_numpy())
        assert np.abs(force[:, 0]).max() == pytest.approx(row.peak_fx_n)
        assert np.abs(force[:, 1]).max() == pytest.approx(row.peak_fy_n)
        assert row.dropped == (np.abs(force[:, :2]).max() > 25.0)
        assert mine.timestamp.iloc[-1] == pytest.approx(row.executed_time_s)
        if row.method in LEARNED and not row.dropped:
            assert len(row.actions) == 9  # one decision per segment of the 10-point meander
    assert episodes[~episodes.method.isin(LEARNED)].actions.map(len).eq(0).all()


@pytest.mark.slow
def test_summary_is_the_episodes_recomputed(run: tuple[Path, Path]) -> None:
    _, run_dir = run
    summary = read_summary(run_dir / "eval")
    assert set(summary) >= {"trials", "methods", "case", "action_rate_by_mass", "ratios", "path_sets", "claims"}
    assert summary["trials"] == 3 and set(summary["methods"]) == set(EVALUATED) == set(summary["case"]["methods"])
    episodes = pd.read_parquet(run_dir / "eval" / "episodes.parquet")
    episodes = episodes[episodes.path_set == "meander"]
    trials = episodes[~episodes.case]
    for method, stats in summary["methods"].items():
        mine = trials[trials.method == method]
        done = mine[~mine.dropped]
        assert stats["drops"] == mine.dropped.sum() and stats["violations"] == mine.violations.sum()
        assert stats["max_abs_fy_n"] == pytest.approx(mine.peak_fy_n.max())
        if len(done):
            assert stats["mean_time_s"] == pytest.approx(done.executed_time_s.mean())
    decisions = sum(len(a) for a in trials[trials.method == "proposed"].actions)
    assert sum(b["decisions"] for b in summary["action_rate_by_mass"]) == decisions
    for b in summary["action_rate_by_mass"]:
        assert b["rates"] is None or sum(b["rates"]) == pytest.approx(1.0)
    recipe = load_recipe(run[0])
    assert len(summary["claims"]) == 10  # the paper's seven (meander) and three on the held-out transfers
    meander_claims = {c["id"]: c["passed"] for c in summary["claims"] if not c["id"].startswith("heldout-")}
    assert meander_claims == claims_from_episodes(episodes[episodes.path_set == "meander"], recipe)


def claims_from_episodes(episodes: pd.DataFrame, recipe) -> dict[str, bool | None]:
    """Each claim's verdict recomputed from the episodes rows with plain pandas (None: the trials cannot decide)."""
    limits = recipe.limits
    case = episodes[episodes.case].set_index("method")
    peak = np.maximum(case.peak_fx_n, case.peak_fy_n)
    stable = bool(peak["proposed"] <= limits.violation_n and not case.dropped["proposed"])
    trials = episodes[~episodes.case]
    by = {method: rows.set_index("trial") for method, rows in trials.groupby("method")}
    proposed, original, oracle = by["proposed"], by["original"], by["oracle"]
    reducing = proposed.actions.map(lambda a: float(np.mean(np.asarray(a) > 0)) if len(a) else 0.0)
    light, heavy = proposed.mass_kg < LIGHT_KG, proposed.mass_kg >= HEAVY_KG
    rho = rank_correlation(proposed.mass_kg, reducing)
    completed = ~(original.dropped | proposed.dropped)
    slowdown = proposed.executed_time_s / original.executed_time_s - 1.0
    lo, hi = recipe.eval.mass_range_kg
    width = recipe.eval.bin_width_kg
    done = proposed[~proposed.dropped]
    bin_of = np.minimum(((done.mass_kg - lo) // width).astype(int), int(np.ceil((hi - lo) / width - 1e-9)) - 1)
    bin_ratios = (done.executed_time_s / oracle.executed_time_s[done.index]).groupby(bin_of).mean()
    safe = proposed.violations.sum() == 0 and not proposed.dropped.any()
    return {
        "original-drops-at-case": bool(peak["original"] > limits.drop_n and case.dropped["original"]),
        "proposed-within-limit-at-case": stable,
        "proposed-faster-than-speed-adjust-at-case": stable
        and bool(case.executed_time_s["proposed"] < case.executed_time_s["speed-adjust"]),
        "proposed-no-drops": not proposed.dropped.any(),
        "reducing-actions-rise-with-mass": None
        if not light.any() or not heavy.any()
        else bool(rho is not None and rho > 0 and reducing[heavy].mean() > reducing[light].mean()),
        "proposed-light-matches-original": None
        if not light.any()
        else bool(completed[light].all() and slowdown[light & completed].max() <= LIGHT_TOLERANCE),
        "proposed-near-limit": None if bin_ratios.empty else bool(bin_ratios.max() <= 1 + ORACLE_TOLERANCE and safe),
    }


def _wilson(k: int, n: int) -> tuple[float, float]:
    """The Wilson bounds as the roots p of (k/n - p)^2 = z^2 p (1 - p) / n (numpy's polynomial roots)."""
    z2, f = 1.959963984540054**2, k / n
    roots = np.sort(np.roots([1 + z2 / n, -(2 * f + z2 / n), f * f]).real)
    return float(roots[0]), float(roots[1])


@pytest.mark.slow
def test_path_sets_are_the_episodes_recomputed(run: tuple[Path, Path]) -> None:
    """Every path set's per-bin figures from episodes.parquet with plain pandas; the held-out paths are
    none of the run's pool paths (their waypoint hashes in meta/info.json)."""
    from evoplan_cli.data import read_meta
    from evoplan_cli.learning.transfers import pool_hashes

    _, run_dir = run
    summary = read_summary(run_dir / "eval")
    episodes = pd.read_parquet(run_dir / "eval" / "episodes.parquet")
    trials = episodes[~episodes.case]
    edges = np.arange(0.0, 5.01, 0.5)
    oracle = trials[trials.method == "oracle"].set_index(["path", "trial"])
    for name, path_set in summary["path_sets"].items():
        mine = trials[trials.path_set == name]
        assert path_set["transfers"] == mine.path.nunique() == {"meander": 1, "heldout": 2}[name]
        for b, cells in enumerate(path_set["by_mass"]):
            assert (cells["mass_lo_kg"], cells["mass_hi_kg"]) == pytest.approx((edges[b], edges[b + 1]))
            in_bin = mine[(mine.mass_kg >= edges[b]) & ((mine.mass_kg < edges[b + 1]) | (b == len(edges) - 2))]
            for method in METHODS:
                rows = in_bin[in_bin.method == method]
                if rows.empty:
                    assert method not in cells["methods"] or cells["methods"][method]["runs"] == 0
                    continue
                st = cells["methods"][method]
                violating = rows.violations > 0
                assert st["runs"] == len(rows) and st["violating"]["count"] == violating.sum()
                assert st["drops"]["count"] == rows.dropped.sum()
                assert (st["violating"]["lo"], st["violating"]["hi"]) == pytest.approx(
                    _wilson(violating.sum(), len(rows))
                )
                reach = rows.reachable.astype(bool)
                assert st["violating_reachable"]["runs"] == reach.sum()
                assert st["violating_unreachable"]["count"] == (violating & ~reach).sum()
                done = rows[~rows.dropped]
                reference = oracle.loc[list(zip(done.path, done.trial))]
                ratio = (done.executed_time_s.to_numpy() / reference.executed_time_s.to_numpy())[
                    ~reference.dropped.to_numpy()
                ]
                assert st["time_over_limit"] == (pytest.approx(ratio.mean()) if len(ratio) else None)
    # the reach column: the known-mass override against each method's strongest scale
    assert (episodes.reachable == (episodes.override_needed >= episodes.strongest_scale)).all()
    assert set(episodes.strongest_scale[episodes.method == "proposed"]) == {0.5}
    meta = read_meta(run_dir / "eval")
    hashes = set(meta["heldout"]["waypoint_hashes"])
    assert len(hashes) == 2 and not hashes & pool_hashes(run_dir) and len(pool_hashes(run_dir)) >= 1


@pytest.mark.slow
def test_eval_is_independent_of_the_worker_count(run: tuple[Path, Path], tmp_path: Path) -> None:
    recipe, run_dir = run
    result = evoplan("eval", str(recipe), "--model", str(run_dir), "--out", str(tmp_path), "--set", "eval.workers=1")
    assert result.returncode == 0, result.stderr
    one = pd.read_parquet(tmp_path / "episodes.parquet").drop(columns=["actions", "com_offset_m"])
    two = pd.read_parquet(run_dir / "eval" / "episodes.parquet").drop(columns=["actions", "com_offset_m"])
    pd.testing.assert_frame_equal(one, two)
    assert (tmp_path / "summary.json").read_text() == (run_dir / "eval" / "summary.json").read_text()


@pytest.mark.slow
def test_bad_models_exit_2_with_one_line(run: tuple[Path, Path], tmp_path: Path) -> None:
    recipe, run_dir = run
    missing = evoplan("eval", str(recipe), "--model", str(tmp_path / "nowhere"))
    (tmp_path / "model.pt").write_bytes(b"not a torch file")
    shutil.copy(run_dir / "train_log.parquet", tmp_path)
    write_manifest(tmp_path)  # a manifest that agrees: the model reader itself must refuse the file
    corrupt = evoplan("eval", str(recipe), "--model", str(tmp_path))
    masked = evoplan("eval", str(recipe), "--model", str(run_dir), "--set", "execution.feature_mask=[accel]")
    for result, named in ((missing, "nowhere"), (corrupt, "model.pt"), (masked, "feature_mask")):
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert named in result.stderr and "Traceback" not in result.stderr
    no_eval = evoplan("report", str(tmp_path))
    assert no_eval.returncode == 2 and "summary.json" in no_eval.stderr


@pytest.mark.slow
def test_broken_evaluations_and_models_exit_2_before_any_work(run: tuple[Path, Path], tmp_path: Path) -> None:
    import torch

    recipe, run_dir = run
    truncated, latin = tmp_path / "truncated", tmp_path / "latin"
    for copy in (truncated, latin):
        shutil.copytree(run_dir / "eval", copy / "eval")
    data = (truncated / "eval" / "episodes.parquet").read_bytes()
    (truncated / "eval" / "episodes.parquet").write_bytes(data[: len(data) // 2])  # an ArrowInvalid traceback
    summary = latin / "eval" / "summary.json"
    summary.write_bytes(summary.read_text().replace("original", "origin\xe4l").encode("latin-1"))  # UnicodeDecodeError
    absurd = tmp_path / "absurd"
    absurd.mkdir()
    contents = torch.load(run_dir / "model.pt", weights_only=True)
    torch.save({**contents, "hidden_size": 10**15}, absurd / "model.pt")  # a 10^15-wide network
    shutil.copy(run_dir / "train_log.parquet", absurd)
    for folder in (truncated / "eval", latin / "eval", absurd):  # manifests that agree: the readers must refuse
        write_manifest(folder)
    cases = [
        (["report", str(truncated)], "episodes.parquet: not a readable Parquet file"),
        (["report", str(latin)], "summary.json: not UTF-8 text"),
        (["eval", str(recipe), "--model", str(absurd)], "model.pt: hidden_size: must be an integer in [1, 4096]"),
        (
            ["eval", str(recipe), "--model", str(run_dir), "--out", "/proc/1/evoplan-eval"],
            "--out: /proc/1/evoplan-eval",
        ),
    ]
    for args, fragment in cases:  # the last one evaluated everything, then failed to write
        code, _, err = evoplan_main(*args)
        assert code == 2 and err.count("\n") == 1 and fragment in err, err
    assert not (absurd / "eval").exists()
