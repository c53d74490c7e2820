"""`evoplan eval` on both plants (``eval.both_plants``) and on a changed FMU cup (``--set
eval.plant.parameters.*``), end to end with a tiny shear-budget model: every per-plant figure of
summary.json recomputed from episodes.parquet with plain pandas, against each plant's own limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan, evoplan_main
from test_transfer_study import assert_tables_recomputed

from evoplan_cli.evaluation.summary import read_summary
from evoplan_cli.evaluation.transfer_study import TransferStudy
from evoplan_cli.fmu import build_fmu

METHODS = ["original", "shear-budget", "speed-adjust", "oracle", "oracle-compliant"]
LIMITS = {"rigid": "oracle", "fmu": "oracle-compliant"}


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the FMU, a shear-budget run folder): robust-quick.yaml trained 16 episodes on it."""
    folder = tmp_path_factory.mktemp("plants")
    fmu = build_fmu("fmus/suction_gripper", folder / "suction_gripper.fmu")
    run = folder / "run"
    result = evoplan(
        "train", "recipes/robust-quick.yaml", "--out", str(run), "--set", f"plant.fmu={fmu}",
        "--set", "train.episodes=16", "--set", "train.checkpoint_every=16", "--set", "train.epsilon_decay_episodes=8",
        "--set", "train.learning_starts=8",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return fmu, run


def _wilson(k: int, n: int) -> tuple[float, float]:
    """The Wilson bounds as the roots p of (k/n - p)^2 = z^2 p (1 - p) / n (numpy's polynomial roots)."""
    z2, f = 1.959963984540054**2, k / n
    roots = np.sort(np.roots([1 + z2 / n, -(2 * f + z2 / n), f * f]).real)
    return float(roots[0]), float(roots[1])


def _check_plant(summary: dict, episodes: pd.DataFrame, plant: str) -> None:
    """``summary['plants'][plant]`` recomputed: per 0.5 kg bin and method, runs, violating runs and drops
    with their Wilson intervals, and the mean time over the plant's limit on the same trial."""
    result = summary["plants"][plant]
    assert result["limit"] == LIMITS[plant] == result["meander"]["limit"]
    mine = episodes[(episodes.plant == plant) & ~episodes.case & (episodes.path_set == "meander")]
    limit = mine[mine.method == LIMITS[plant]].set_index("trial")
    edges = np.arange(0.0, 5.01, 0.5)
    checked = 0
    for b, cells in enumerate(result["meander"]["by_mass"]):
        in_bin = mine[(mine.mass_kg >= edges[b]) & ((mine.mass_kg < edges[b + 1]) | (b == len(edges) - 2))]
        for method in METHODS:
            rows = in_bin[in_bin.method == method]
            st = cells["methods"].get(method)
            if rows.empty:
                assert st is None or st["runs"] == 0
                continue
            violating = rows.violations > 0
            assert st["runs"] == len(rows) and st["violating"]["count"] == violating.sum()
            assert st["drops"]["count"] == rows.dropped.sum()
            assert (st["violating"]["lo"], st["violating"]["hi"]) == pytest.approx(_wilson(violating.sum(), len(rows)))
            assert (st["drops"]["lo"], st["drops"]["hi"]) == pytest.approx(_wilson(rows.dropped.sum(), len(rows)))
            done = rows[~rows.dropped]
            reference = limit.loc[done.trial]
            ratio = (done.executed_time_s.to_numpy() / reference.executed_time_s.to_numpy())[~reference.dropped]
            assert st["time_over_limit"] == (pytest.approx(ratio.mean()) if len(ratio) else None)
            checked += 1
    assert checked >= mine.method.nunique()  # every method evaluated, in some bin


@pytest.mark.slow
def test_eval_on_both_plants_reports_each_against_its_limit(model: tuple[Path, Path]) -> None:
    fmu, run = model
    out = run / "eval"  # the default, so that `evoplan report RUN` reads it
    result = evoplan(
        "eval", "recipes/robust-quick.yaml", "--model", str(run), "--set", f"plant.fmu={fmu}",
        "--set", "eval.both_plants=true", "--set", "eval.trials=2", "--set", "eval.transfers=0",
        "--set", f"eval.methods=[{', '.join(METHODS)}]", "--set", "eval.workers=2",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = read_summary(out)
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert (summary["plant"], summary["limit"], list(summary["plants"])) == ("rigid", "oracle", ["rigid", "fmu"])
    assert episodes.groupby("plant").method.agg(lambda m: sorted(set(m))).to_dict() == {
        p: sorted(METHODS) for p in ("rigid", "fmu")
    }
    assert episodes.episode_index.is_unique and len(episodes) == 2 * len(METHODS) * 3  # 2 trials + the case
    for plant in ("rigid", "fmu"):
        _check_plant(summary, episodes, plant)
    assert summary["plants"]["rigid"]["meander"] == summary["path_sets"]["meander"]
    rigid = episodes[episodes.plant == "rigid"].set_index(["method", "trial"]).executed_time_s
    assert rigid["oracle-compliant"].to_numpy() == pytest.approx(rigid["oracle"].to_numpy())  # rigid: the oracle
    assert any(b["proposed_over_limit"] is not None for b in summary["ratios"])  # shear-budget over oracle
    report = evoplan("report", str(run))
    assert report.returncode == 0, report.stderr
    text = (run / "report.md").read_text()
    assert "### The rigid plant (limit `oracle`" in text and "### The fmu plant (limit `oracle-compliant`" in text
    assert (out / "figures" / "plants_by_mass.png").stat().st_size > 10_000


@pytest.mark.slow
def test_a_stiffness_setting_is_recorded_and_reported_against_oracle_compliant(
    model: tuple[Path, Path], tmp_path: Path
) -> None:
    fmu, run = model
    out = tmp_path / "k0.3"
    result = evoplan(
        "eval", "recipes/robust-quick.yaml", "--model", str(run), "--out", str(out), "--set", f"plant.fmu={fmu}",
        "--set", "eval.plant.kind=fmu", "--set", f"eval.plant.fmu={fmu}",
        "--set", "eval.plant.parameters.stiffness_lateral=12000", "--set", "eval.trials=1",
        "--set", "eval.transfers=0", "--set", "eval.methods=[shear-budget, oracle-compliant]",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = read_summary(out)
    assert (summary["plant"], summary["limit"], list(summary["plants"])) == ("fmu", "oracle-compliant", ["fmu"])
    assert summary["plants"]["fmu"]["parameters"] == {"stiffness_lateral": 12000.0}
    _check_plant(summary, pd.read_parquet(out / "episodes.parquet"), "fmu")
    assert "on the fmu plant (limit oracle-compliant)" in result.stdout


@pytest.mark.parametrize(
    ("override", "key"),
    [
        (
            "eval.both_plants=true",
            "eval.both_plants",
        ),  # eval.plant is the rigid strut, plant the FMU: fine; here both FMU
        ("eval.methods=[oracle, oracle]", "eval.methods"),
        ("eval.methods=[]", "eval.methods"),
        ("eval.methods=[fastest]", "eval.methods"),
    ],
)
def test_bad_plant_or_method_choices_exit_2_naming_the_key(override: str, key: str) -> None:
    both_fmu = ["--set", "eval.plant.kind=fmu", "--set", "eval.plant.fmu=fmus/suction_gripper.fmu"]
    extra = both_fmu if key == "eval.both_plants" else []
    code, _, err = evoplan_main("recipe", "check", "recipes/robust-quick.yaml", "--set", override, *extra)
    assert code == 2 and key in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.slow
def test_the_weights_study_compares_shear_budget_with_original_on_the_fmu_alone(
    model: tuple[Path, Path], tmp_path: Path
) -> None:
    """The weights study (paper Fig. 11) with the shear-budget model, on the FMU that it was trained on
    (robust-shaped-rv7fl.yaml's set-up): one plant, ``machine``; its table recomputed from the episodes."""
    fmu, run = model
    out = tmp_path / "study"
    weights = "{masses_kg: [1.25, 4.0], repeats: 1, methods: [original, shear-budget, oracle-compliant]}"
    result = evoplan(
        "eval", "recipes/robust-quick.yaml", "--model", str(run), "--out", str(out), "--set", f"plant.fmu={fmu}",
        "--set", f"eval.plant={{kind: fmu, fmu: {fmu}}}", "--set", f"eval.weights={weights}", "--set", "eval.workers=1",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads((out / "transfer_study.json").read_text())
    TransferStudy.model_validate(data)
    assert data["learned"] == "shear-budget" and list(data["plants"]) == ["machine"]
    assert data["plants"]["machine"]["plant"]["kind"] == "fmu"
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert set(episodes.method) == {"original", "shear-budget", "oracle-compliant"} and len(episodes) == 6
    assert_tables_recomputed(data, episodes)
    assert "drops original/shear-budget" in result.stdout
    report = evoplan("report", str(out))
    assert report.returncode == 0, report.stderr
    assert "## shear-budget against original by number of weights (Fig. 11)" in (out / "report.md").read_text()
    code, _, err = evoplan_main(
        "eval", "recipes/robust-quick.yaml", "--model", str(run), "--out", str(tmp_path / "bad"),
        "--set", f"plant.fmu={fmu}", "--set", f"eval.weights={weights.replace('shear-budget', 'proposed')}",
    )  # fmt: skip
    assert code == 2 and "eval.weights.methods" in err and len(err.strip().splitlines()) == 1, err
