"""The RV-7FL transfer study (paper Section V): weights grid, two plants, Fig. 11 table and the gap.

End to end on a tiny variant of ``recipes/paper-rv7fl.yaml``: the FMU is built from a copy of
``fmus/suction_gripper`` in the test run, the policy trains on the Pinocchio RV-7FL with the
accelerometer masked, and the study runs on the FMU and on Pinocchio. Its outputs are checked against
the episodes recomputed here with plain pandas, and against the ticks.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan

from evoplan_cli.evaluation.transfer_study import TransferStudy, n_weights, weight_trials
from evoplan_cli.learning.policy import LearnedPolicy
from evoplan_cli.paths import FMUS_DIR, RECIPES_DIR
from evoplan_cli.plant import FEATURE_GROUPS
from evoplan_cli.recipe import load_recipe

MASSES = [1.25, 3.25, 5.0]
REPEATS = 2
METHODS = ["original", "proposed", "oracle"]


def tiny_recipe(fmu: Path, eval_plant: str | None = None) -> str:
    """A CI-sized paper-rv7fl.yaml: 2 transfers, a 4-point meander, 24 training episodes, 3 masses x 2 runs."""
    plant = eval_plant if eval_plant is not None else f"{{kind: fmu, fmu: {fmu}}}"
    return f"""
robot: rv7fl
seed: 1
planning: {{queries: 2, n_waypoints: 12}}
evaluation_path:
  height_m: 0.3
  points_xy_m: [[0.35, -0.30], [0.55, -0.30], [0.55, -0.15], [0.35, -0.15]]
  velocity_limit_rad_s: 3.14159
  acceleration_limit_rad_s2: 8.0
execution: {{feature_mask: [accel]}}
train: {{episodes: 24, n_envs: 4, learning_starts: 8, batch_size: 4, normalizer_episodes: 4, checkpoint_every: 12,
        epsilon_decay_episodes: 12}}
eval:
  plant: {plant}
  weights: {{masses_kg: {MASSES}, repeats: {REPEATS}, methods: {METHODS}}}
  workers: 1
"""


def one_line_error(result: subprocess.CompletedProcess, *named: str) -> None:
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr, result.stderr
    assert all(name in result.stderr for name in named), result.stderr


# --- the recipe and the trials, without simulation ----------------------------------------------


def test_number_of_weights_follows_the_weight_size() -> None:
    """The shipped grid gives the paper's Fig. 11 axis (1.25 kg is 0 weights, 5.0 kg is 7.5), and
    ``--set eval.weights.weight_kg`` changes the count: quarter-kilogram weights, twice as many."""
    weights = load_recipe(RECIPES_DIR / "paper-rv7fl.yaml").eval.weights
    masses = np.array(weights.masses_kg)
    assert n_weights(masses, weights)[[0, -1]].tolist() == [0.0, 7.5]
    quarter = load_recipe(RECIPES_DIR / "paper-rv7fl.yaml", ["eval.weights.weight_kg=0.25"]).eval.weights
    np.testing.assert_allclose(n_weights(masses, quarter), 2 * n_weights(masses, weights))


def test_trials_are_the_mass_grid_with_a_seed_per_run(tmp_path: Path) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(tiny_recipe(tmp_path / "x.fmu"))
    trials = weight_trials(load_recipe(path))
    assert [t.mass_kg for t in trials] == [m for m in MASSES for _ in range(REPEATS)]
    assert [t.index for t in trials] == list(range(len(MASSES) * REPEATS)) and not any(t.case for t in trials)
    assert len({t.seed for t in trials}) == len(trials)  # every run its own sensor-noise seed
    assert trials == weight_trials(load_recipe(path))  # seeded
    assert trials != weight_trials(load_recipe(path, ["eval.seed=7"]))


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("eval.weights.masses_kg=[2.0, 1.0]", "eval.weights.masses_kg"),
        ("eval.weights.methods=[original, oracle]", "eval.weights.methods"),
        ("eval.weights.methods=[original, proposed, shear-budget]", "eval.weights.methods"),  # one learned method
        ("eval.weights.repeats=0", "eval.weights.repeats"),
        ("eval.plant.kind=gazebo", "eval.plant.kind"),
        ("eval.plant={kind: fmu}", "eval.plant"),
    ],
)
def test_bad_study_sections_exit_2(tmp_path: Path, override: str, named: str) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(tiny_recipe(tmp_path / "x.fmu"))
    one_line_error(evoplan("run", str(path), "--out", str(tmp_path / "run"), "--set", override), named)


# --- end to end ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, subprocess.CompletedProcess]:
    folder = tmp_path_factory.mktemp("study")
    source = folder / "suction_gripper"  # the FMU's sources; the run builds suction_gripper.fmu beside them
    shutil.copytree(FMUS_DIR / "suction_gripper", source, ignore=shutil.ignore_patterns("build"))
    recipe = folder / "tiny-rv7fl.yaml"
    recipe.write_text(tiny_recipe(folder / "suction_gripper.fmu"))
    result = evoplan("run", str(recipe), "--out", str(folder / "run"))
    assert result.returncode == 0, result.stderr
    return recipe, folder / "run", result


@pytest.mark.slow
def test_run_builds_the_fmu_and_trains_on_pinocchio_with_accel_masked(study) -> None:
    recipe, run_dir, result = study
    assert (recipe.parent / "suction_gripper.fmu").is_file() and "fmu build" in result.stdout
    policy = LearnedPolicy.load(run_dir)
    assert policy.robot == "rv7fl" and tuple(policy.feature_mask) == ("accel",)
    steps = pd.read_parquet(run_dir / "steps.parquet")
    observations = np.vstack(steps["observation.state"].to_numpy())
    accel = list(FEATURE_GROUPS["accel"])
    assert np.all(observations[:, accel] == 0.0)  # the policy never saw the accelerometer
    assert np.abs(observations[:, list(FEATURE_GROUPS["force"])]).max() > 1.0  # but did see the F/T sensor


@pytest.mark.slow
def test_episodes_cover_both_plants_the_grid_and_the_repeats(study) -> None:
    _, run_dir, _ = study
    episodes = pd.read_parquet(run_dir / "eval" / "episodes.parquet")
    assert len(episodes) == 2 * len(METHODS) * len(MASSES) * REPEATS and episodes.episode_index.is_unique
    for (plant, method), runs in episodes.groupby(["plant", "method"]):
        assert sorted(runs.mass_kg) == sorted(m for m in MASSES for _ in range(REPEATS)), (plant, method)
        assert sorted(runs.repeat) == sorted(r for _ in MASSES for r in range(REPEATS))
    assert set(episodes.plant) == {"simulator", "machine"} and set(episodes.method) == set(METHODS)
    assert np.allclose(episodes.n_weights, (episodes.mass_kg - 1.25) / 0.5)
    runs = episodes.groupby(["mass_kg", "repeat"])
    assert runs.seed.nunique().eq(1).all()  # same seed on both plants and for every method
    assert episodes.groupby("mass_kg").seed.nunique().eq(REPEATS).all()  # different seeds across the runs
    ticks = pd.read_parquet(run_dir / "eval" / "ticks.parquet", columns=["episode_index", "timestamp", "force"])
    for row in episodes.itertuples():  # dense re-check of every episode from its own ticks
        mine = ticks[ticks.episode_index == row.episode_index]
        force = np.vstack(mine.force.to_numpy())
        assert np.abs(force[:, 0]).max() == pytest.approx(row.peak_fx_n)
        assert np.abs(force[:, 1]).max() == pytest.approx(row.peak_fy_n)
        assert mine.timestamp.iloc[-1] == pytest.approx(row.executed_time_s)
    original = episodes[(episodes.method == "original") & (episodes.mass_kg == 1.25)].set_index(["plant", "repeat"])
    shear = np.maximum(original.peak_fx_n, original.peak_fy_n)
    # the compliant FMU cup rings: on the same motion its peak shear is well above the rigid strut's
    assert (shear.loc["machine"] > 1.2 * shear.loc["simulator"]).all()


def assert_tables_recomputed(data: dict, episodes: pd.DataFrame) -> None:
    """Every plant's Fig. 11 table (the study's learned method against original) and per-method figures of
    ``transfer_study.json`` recomputed from ``episodes.parquet`` with plain pandas."""
    for role, plant in data["plants"].items():
        assert [r["mass_kg"] for r in plant["table"]] == data["masses_kg"]
        for row in plant["table"]:
            at = episodes[(episodes.plant == role) & (episodes.mass_kg == row["mass_kg"])]
            original, learned = at[at.method == "original"], at[at.method == data["learned"]]
            for axis in ("x", "y"):
                expected = 100 * (1 - learned[f"peak_f{axis}_n"].mean() / original[f"peak_f{axis}_n"].mean())
                assert row[f"force_reduction_{axis}_pct"] == pytest.approx(expected)
            reference = original[~original.dropped].executed_time_s.mean()
            if np.isnan(reference):
                reference = original.planned_time_s.iloc[0]
            done = learned[~learned.dropped].executed_time_s
            assert row["original_time_s"] == pytest.approx(reference)
            if len(done):
                assert row["time_increase_pct"] == pytest.approx(100 * (done.mean() / reference - 1))
            assert row["original_drops"] == original.dropped.sum() and row["learned_drops"] == learned.dropped.sum()
        for method, stats in plant["methods"].items():  # the gap's figures per plant and method
            mine = episodes[(episodes.plant == role) & (episodes.method == method)]
            assert stats["episodes"] == len(mine) and stats["drops"] == mine.dropped.sum()
            assert stats["violations"] == mine.violations.sum()
            assert stats["max_abs_fx_n"] == pytest.approx(mine.peak_fx_n.max())


@pytest.mark.slow
def test_table_is_the_episodes_recomputed(study) -> None:
    _, run_dir, _ = study
    data = json.loads((run_dir / "eval" / "transfer_study.json").read_text())
    TransferStudy.model_validate(data)
    assert set(data["plants"]) == {"simulator", "machine"}
    assert (
        data["plants"]["simulator"]["plant"]["kind"] == "pinocchio"
        and data["plants"]["machine"]["plant"]["kind"] == "fmu"
    )
    assert data["masses_kg"] == MASSES and data["repeats"] == REPEATS and data["learned"] == "proposed"
    assert_tables_recomputed(data, pd.read_parquet(run_dir / "eval" / "episodes.parquet"))
    heavy = [r["force_reduction_x_pct"] for r in data["plants"]["machine"]["table"] if r["mass_kg"] >= 2.25]
    force_x = next(c for c in data["comparisons"] if c["id"] == "force-x-heavy")
    assert force_x["measured"]["machine"] == pytest.approx(max(heavy)) and force_x["paper"] == "up to 30 %"


@pytest.mark.slow
def test_report_has_the_table_the_gap_and_the_figures(study) -> None:
    _, run_dir, _ = study
    report = (run_dir / "report.md").read_text()
    for text in (
        "paper (real RV-7FL)",
        "up to 30 %",
        "about 15 %",
        "at most 5 %",
        "### On the machine",
        "### On the simulator",
        "Sim-to-real gap",
    ):
        assert text in report, text
    for name in ("fig11_machine.png", "fig11_simulator.png", "sim_to_real_gap.png"):
        path = run_dir / "eval" / "figures" / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000, name
        image = plt.imread(path)
        assert image.shape[0] > 300 and image.std() > 0.05, name  # drawn, not blank
        assert f"eval/figures/{name}" in report


@pytest.mark.slow
def test_bad_evaluation_plant_exits_2_before_training(study, tmp_path: Path) -> None:
    recipe, run_dir, _ = study
    missing = tmp_path / "recipe.yaml"
    missing.write_text(tiny_recipe(tmp_path / "nowhere.fmu"))
    one_line_error(evoplan("run", str(missing), "--out", str(tmp_path / "run")), "eval.plant", "nowhere.fmu")
    assert not (tmp_path / "run" / "model.pt").exists()
    renamed = evoplan(
        "eval",
        str(recipe),
        "--model",
        str(run_dir),
        "--out",
        str(tmp_path / "eval"),
        "--set",
        "eval.plant.mapping.mass=payload_mass",
    )
    one_line_error(renamed, "eval.plant", "payload_mass")
