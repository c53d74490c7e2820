"""The frozen benchmark suite (`evoplan suite build / score`) on a small quickstart suite: 3 transfers x 2 masses."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from evoplan_cli.baselines.oracle import oracle_trajectory
from evoplan_cli.cell import Cell, heldout_seed
from evoplan_cli.evaluation.schema import wilson_interval
from evoplan_cli.planning.pool import waypoint_hash
from evoplan_cli.plant.checks import check_com_offset
from evoplan_cli.recipe import load_recipe
from evoplan_cli.suite.frozen import SUITE_STREAM, draw_cases, read_suite
from evoplan_cli.suite.score import suite_id
from tests.evoplan_run import evoplan, evoplan_main

REPO = Path(__file__).resolve().parents[1]
TRANSFERS, MASSES = 3, 2
#: a training run of seconds: the quickstart with two planned transfers and 24 episodes
TINY_TRAIN = [
    "planning.queries=2",
    "train.episodes=24",
    "train.n_envs=4",
    "train.workers=0",
    "train.learning_starts=8",
    "train.batch_size=4",
    "train.normalizer_episodes=4",
    "train.checkpoint_every=12",
    "train.epsilon_decay_episodes=12",
    "train.velocity_scalings=[1.0]",
    "train.tensorboard=false",
]


def one_line_error(result: tuple[int, str, str], code: int) -> str:
    """The single stderr line of a failed command (:func:`evoplan_main`'s result) with exit ``code``."""
    returncode, _, stderr = result
    assert returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("suite") / "suite"
    result = evoplan(
        "suite", "build", "quickstart", "--transfers", str(TRANSFERS), "--masses", str(MASSES), "--out", str(folder),
        "--workers", "2", cwd=REPO,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return folder


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("run") / "run"
    args = [arg for key in TINY_TRAIN for arg in ("--set", key)]
    result = evoplan("--quiet", "train", "quickstart", "--out", str(folder), *args, cwd=REPO)
    assert result.returncode == 0, result.stderr
    return folder


def score(suite: Path, out: Path, *entrant: str, **options: str) -> dict:
    """Score an entrant on the suite into ``out``; score.json with the per-case table under ``cases``."""
    args = [arg for key, value in options.items() for arg in (f"--{key}", value)]
    result = evoplan("--quiet", "suite", "score", str(suite), *entrant, "--out", str(out), *args, cwd=REPO)
    assert result.returncode == 0, result.stderr
    found = json.loads((out / "score.json").read_text())
    return found | {"cases_table": pd.read_parquet(out / "cases.parquet")}


def test_the_suite_holds_its_cases_with_their_limits(suite: Path) -> None:
    frozen = read_suite(suite)
    info, cases = frozen.info, frozen.cases
    assert (info.transfers, info.masses, info.cases, len(cases)) == (TRANSFERS, MASSES, 6, 6)
    assert info.limit == "oracle" and info.planning_seed == heldout_seed(0, SUITE_STREAM)
    cell = Cell.from_recipe(load_recipe("recipes/quickstart.yaml"))
    payload = cell.plant.payload_config
    # stratified masses: case j of each transfer in the j-th half of the payload's 0-5 kg
    assert list(cases.transfer) == [0, 0, 1, 1, 2, 2]
    stratum = (cases.case % MASSES).to_numpy()
    assert np.all(cases.mass_kg >= 2.5 * stratum) and np.all(cases.mass_kg < 2.5 * (stratum + 1))
    for offset in cases.com_offset_m:
        check_com_offset("case", list(offset), payload)  # inside the object
        assert np.hypot(offset[0], offset[1]) <= 0.5 * 0.05 and abs(offset[2]) <= 0.5 * 0.025  # com_fraction 0.5
    assert len(set(cases.seed)) == len(cases)
    # the same draws again, and another seed draws others
    again = draw_cases(cell, TRANSFERS, MASSES, 0, 0.5)
    assert [t.mass_kg for _, t in again] == list(cases.mass_kg)
    assert [t.mass_kg for _, t in draw_cases(cell, TRANSFERS, MASSES, 1, 0.5)] != list(cases.mass_kg)
    # transfers: of the suite's own stream, none of them a held-out transfer of the evaluation
    names = [tr.name for tr in frozen.transfers]
    assert all(name.startswith("suite-") for name in names)
    evaluation = cell.heldout_transfers(TRANSFERS, "eval.transfers")
    suite_hashes = {waypoint_hash(tr.path.waypoints) for tr in frozen.transfers}
    assert len(suite_hashes) == TRANSFERS and not suite_hashes & set(evaluation.hashes)
    # the limit: the oracle planned for the true mass and centre of mass, executed at 1 kHz: its executed
    # time is the planned duration to a tick, and it stays under 15 N
    for row in cases.itertuples():
        transfer = frozen.transfers[row.transfer]
        body = cell.plant.payload_body(frozen.trials(row.transfer)[row.case % MASSES].payload)
        planned, _ = oracle_trajectory(cell.plant, transfer, body, 15.0)
        assert row.limit_time_s == row.oracle_time_s == pytest.approx(planned.duration, abs=1.5e-3)
        assert row.oracle_peak_shear_n <= 15.0 and not row.oracle_dropped
        assert np.isnan(row.compliant_time_s)


def test_the_built_in_methods_score_against_the_limit(suite: Path, tmp_path: Path) -> None:
    oracle = score(suite, tmp_path / "oracle", "--method", "oracle", workers="1")
    assert oracle["time_ratio"] == 1.0 and oracle["violating"]["count"] == 0 and oracle["drops"]["count"] == 0
    assert np.all(oracle["cases_table"].time_ratio == 1.0)  # the oracle is its own limit, case by case
    adjusted = score(suite, tmp_path / "speed-adjust", "--method", "speed-adjust", workers="2")
    assert np.all(adjusted["cases_table"].time_ratio >= 1.0 - 1e-9) and adjusted["violating"]["count"] == 0
    original = score(suite, tmp_path / "original", "--method", "original", workers="2")
    table = original["cases_table"]
    assert original["cases"] == 6 and original["method"] == "original"
    violating = int((table.violations > 0).sum())
    lo, hi = wilson_interval(violating, 6)
    assert original["violating"] == {"count": violating, "runs": 6, "rate": violating / 6, "lo": lo, "hi": hi}
    # per 0.5 kg bin: the mean ratio of the bin's completed cases
    for b in original["by_mass"]:
        inside = table[(table.mass_kg >= b["mass_lo_kg"]) & (table.mass_kg < b["mass_hi_kg"])]
        assert b["cases"] == len(inside)
        if len(inside):
            assert b["time_ratio"] == pytest.approx(inside.time_ratio.mean())
    assert original["throughput"]["episodes_per_s"] > 0 and original["throughput"]["workers"] == 2


def test_an_external_policy_scores_like_the_model_it_wraps_and_random_actions_differ(
    suite: Path, model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--policy`` runs through the Gymnasium environment, ``--model`` through the evaluation's runner:
    the trained model wrapped as an external policy gives the same episodes, a random policy others."""
    trained = score(suite, tmp_path / "model", "--model", str(model), workers="2")
    assert trained["method"] == "proposed" and trained["transfers_in_training_pools"] == 0
    monkeypatch.setenv("EVOPLAN_TEST_MODEL", str(model))
    wrapped = score(suite, tmp_path / "wrapped", "--policy", "tests.suite_policies:trained", workers="1")
    columns = ["case", "executed_time_s", "violations", "dropped", "peak_fx_n", "peak_fy_n"]
    pd.testing.assert_frame_equal(trained["cases_table"][columns], wrapped["cases_table"][columns])
    assert [list(a) for a in trained["cases_table"].actions] == [list(a) for a in wrapped["cases_table"].actions]
    random = score(suite, tmp_path / "random", "--policy", "tests.suite_policies:random_policy", workers="2")
    again = score(suite, tmp_path / "random-1", "--policy", "tests.suite_policies:random_policy", workers="1")
    assert random["time_ratio"] == again["time_ratio"]  # reset(case) seeds it: the same on any worker count
    assert [list(a) for a in random["cases_table"].actions] != [list(a) for a in trained["cases_table"].actions]
    assert random["time_ratio"] != trained["time_ratio"]


def test_ray_scores_the_same_as_local(suite: Path, model: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="the ray extra is not installed")
    local = score(suite, tmp_path / "local", "--model", str(model), workers="1")
    ray = score(suite, tmp_path / "ray", "--model", str(model), executor="ray", workers="2")
    for result in (local, ray):
        result.pop("throughput"), result.pop("suite")
    pd.testing.assert_frame_equal(local.pop("cases_table"), ray.pop("cases_table"))
    assert local == ray


def test_a_changed_suite_file_is_refused(suite: Path, tmp_path: Path) -> None:
    changed = tmp_path / "changed"
    shutil.copytree(suite, changed)
    table = pq.read_table(changed / "cases.parquet").to_pandas()
    table.loc[0, "mass_kg"] = 0.1
    table.to_parquet(changed / "cases.parquet")
    line = one_line_error(evoplan_main("suite", "score", str(changed), "--method", "original"), 2)
    assert "cases.parquet" in line and "does not match" in line
    assert not (changed / "scores").exists()


@pytest.mark.parametrize(
    ("policy", "workers", "code", "words"),
    [
        ("raising", "2", 1, "raised ValueError: this policy is broken (case 0, waypoint 0)"),  # in a worker process
        ("out_of_range", "2", 2, "returned 6 at case 0, not an action of Discrete(6)"),
        ("first_waypoint_float", "1", 2, "returned 0.0 at case 0"),  # in this process
    ],
)
def test_a_failing_policy_is_one_line_and_writes_no_score(
    suite: Path, tmp_path: Path, policy: str, workers: str, code: int, words: str
) -> None:
    out = tmp_path / "out"
    entrant = ["--policy", f"tests.suite_policies:{policy}", "--workers", workers]
    assert words in one_line_error(evoplan_main("suite", "score", str(suite), *entrant, "--out", str(out)), code)
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["score", "{suite}"], "give exactly one of --model RUN, --policy module:callable, --method NAME (got 0)"),
        (["score", "{suite}", "--method", "oracle", "--policy", "a:b"], "(got 2)"),
        (["score", "{suite}", "--method", "fastest"], "--method: unknown method 'fastest'"),
        (["score", "{suite}", "--policy", "no_colon"], "expected module:callable"),
        (["score", "{suite}", "--policy", "no_such_module_here:f"], "cannot import no_such_module_here"),
        (["score", "{suite}", "--model", "{tmp}/nothing"], "no trained model here"),
        (["score", "{tmp}/missing", "--method", "oracle"], "no such suite folder"),
        (["score", "{suite}", "--method", "oracle", "--executor", "dask"], "'dask' is not one of"),
        (["build", "quickstart", "--transfers", "0", "--masses", "2"], "--transfers"),
        (["build", "quickstart", "--transfers", "2", "--masses", "2", "--com-fraction", "2"], "--com-fraction"),
        (["build", "quickstart", "--transfers", "2"], "Missing option '--masses'"),
        (["build", "nope.yaml", "--transfers", "2", "--masses", "2"], "nope.yaml"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_before_any_work(
    suite: Path, tmp_path: Path, args: list[str], words: str
) -> None:
    filled = [a.format(suite=suite, tmp=tmp_path) for a in args]
    assert words in one_line_error(evoplan_main("suite", *filled, "--out", str(tmp_path / "out")), 2)
    assert not (tmp_path / "out").exists()


def test_on_the_fmu_the_limit_is_the_compliant_oracle(tmp_path: Path) -> None:
    """With the FMU as the recipe's plant every case also runs ``oracle-compliant``, and that is the limit."""
    fmu = tmp_path / "suction_gripper.fmu"
    assert evoplan("fmu", "build", "fmus/suction_gripper", "--out", str(fmu), cwd=REPO).returncode == 0
    folder = tmp_path / "suite"
    plant = ["--set", "plant.kind=fmu", "--set", f"plant.fmu={fmu}"]
    result = evoplan(
        "suite", "build", "quickstart", "--transfers", "1", "--masses", "1", "--workers", "1", "--out", str(folder),
        *plant, cwd=REPO,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    frozen = read_suite(folder)
    assert (frozen.info.plant, frozen.info.limit) == ("fmu", "oracle-compliant")
    case = frozen.cases.iloc[0]
    assert case.limit_time_s == case.compliant_time_s and case.compliant_peak_shear_n <= 15.0
    assert not case.compliant_dropped and case.oracle_time_s > 0


def test_the_published_suite_matches_its_manifest_and_its_recipe() -> None:
    """The shipped 1000 x 10 paper-ur5 suite: every file as its manifest lists it, every transfer's
    waypoints as hashed at build, its recipe the shipped paper-ur5 recipe (but for ``train``: how a model is
    trained is not part of a suite), 10 masses per transfer."""
    suite = read_suite(Path("benchmarks/suites/ur5-1000x10"))
    assert (suite.info.transfers, suite.info.masses, suite.info.cases) == (1000, 10, 10_000)
    assert len(suite.transfers) == 1000 and len(suite.cases) == 10_000
    assert suite.cases.groupby("transfer").size().eq(10).all()
    shipped = load_recipe("recipes/paper-ur5.yaml").model_dump(mode="json", exclude={"source", "train"})
    # the frozen recipe read by today's schema (keys added since the build take their defaults)
    assert suite.cell.recipe.model_dump(mode="json", exclude={"source", "train"}) == shipped


def test_the_leaderboard_scores_are_of_the_published_suite_and_agree_with_their_bins() -> None:
    """Each row of the README's leaderboard keeps its score.json in benchmarks/results: scored on the
    shipped suite (its suite_id), every case once, and the overall rates the sums of the per-bin counts."""
    published = Path("benchmarks/suites/ur5-1000x10")
    scores = sorted(Path("benchmarks/results/suite-ur5-1000x10").glob("*.json"))
    assert {p.stem for p in scores} >= {"method-oracle", "method-jerk-limited", "model-paper-ur5"}
    for path in scores:
        score = json.loads(path.read_text())
        assert score["suite_id"] == suite_id(published), path
        assert score["cases"] == 10_000 == sum(b["cases"] for b in score["by_mass"]), path
        for rate in ("violating", "drops"):
            assert score[rate]["count"] == sum(b[rate]["count"] for b in score["by_mass"]), (path, rate)
