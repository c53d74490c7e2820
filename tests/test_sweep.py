"""`evoplan sweep`: local pool and Ray give the same merged dataset; re-runs do only what is missing."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import pandas as pd
import pytest
from evoplan_run import evoplan


def _sweep(recipe: Path, out: Path, *args: str) -> dict:
    proc = evoplan("sweep", str(recipe), "--out", str(out), "--json", *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _dataset(out: Path) -> pd.DataFrame:
    frame = pd.read_parquet(out / "dataset")
    frame["run"] = frame["run"].astype(str)
    return frame.sort_values(["run", "method", "episode_index"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def recipe(tiny_recipe: Path) -> Path:
    return tiny_recipe


@pytest.fixture(scope="module")
def local_sweep(recipe: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("local")
    return out, _sweep(recipe, out, "--seeds", "0-1", "--workers", "2")


def test_local_sweep_merges_every_run(local_sweep: tuple[Path, dict]) -> None:
    out, report = local_sweep
    assert report["executed"] == ["seed=0", "seed=1"] and not report["failed"]
    frame = _dataset(out)
    assert set(frame["run"]) == {"seed=0", "seed=1"} and len(frame) == report["dataset_rows"]
    assert set(frame["run_seed"]) == {0, 1}
    summary = pd.read_parquet(out / "summary.parquet")
    assert set(summary["method"]) >= {"original", "proposed", "oracle"} and (summary["seeds"] == 2).all()
    trials = frame[
        (frame.method == "proposed") & ~frame.case & (frame.path_set == "meander")
    ]  # summary.json: meander trials
    mean_time = summary.set_index("method").loc["proposed", "mean_time_s_mean"]
    per_run = trials.groupby("run")["executed_time_s"].mean()
    assert mean_time == pytest.approx(per_run.mean(), abs=1e-3)  # summary.json rounds times to 1 ms


def test_a_sweep_run_folder_is_a_model(local_sweep: tuple[Path, dict], recipe: Path, tmp_path: Path) -> None:
    """``runs/seed=0`` has a ``=`` in its name: ``eval --model`` takes an existing folder as the RUN, not NAME=RUN,
    and evaluates it to the run's own figures (the same recipe, seed 0)."""
    out, _ = local_sweep
    proc = evoplan("eval", str(recipe), "--model", str(out / "runs" / "seed=0"), "--out", str(tmp_path / "eval"))
    assert proc.returncode == 0, proc.stderr
    columns = ["episode_index", "method", "mass_kg", "executed_time_s", "violations", "dropped"]
    again, own = (
        pd.read_parquet(folder / "episodes.parquet")[columns].sort_values("episode_index").reset_index(drop=True)
        for folder in (tmp_path / "eval", out / "runs" / "seed=0" / "eval")
    )
    assert len(own) > 0
    pd.testing.assert_frame_equal(again, own)


def test_ray_local_mode_gives_the_same_dataset(
    recipe: Path, local_sweep: tuple[Path, dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a fresh local cluster, even where Ray's current-cluster file names a cluster stopped without
    `ray stop` (Ray would join it, and refuse the local cluster's num_cpus)."""
    pytest.importorskip("ray", reason="the ray extra is not installed")
    ray_tmp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a length limit
    (ray_tmp / "ray" / "ray_current_cluster").parent.mkdir()
    (ray_tmp / "ray" / "ray_current_cluster").write_text("127.0.0.1:1\n")  # nothing listens there
    monkeypatch.setenv("RAY_TMPDIR", str(ray_tmp))
    try:
        report = _sweep(recipe, tmp_path, "--seeds", "0-1", "--executor", "ray", "--workers", "2")
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)
    assert report["executed"] == ["seed=0", "seed=1"] and report["executor"] == "ray"
    pd.testing.assert_frame_equal(_dataset(tmp_path), _dataset(local_sweep[0]))


def test_rerun_after_a_kill_completes_only_the_missing_run(
    recipe: Path, local_sweep: tuple[Path, dict], tmp_path: Path
) -> None:
    shutil.copytree(local_sweep[0], tmp_path, dirs_exist_ok=True)
    # a sweep killed while seed=1 was running: its folder exists, its done marker does not
    (tmp_path / "runs" / "seed=1" / "done.json").unlink()
    finished = (tmp_path / "runs" / "seed=0" / "done.json").stat().st_mtime_ns
    report = _sweep(recipe, tmp_path, "--seeds", "0-1")
    assert report["skipped"] == ["seed=0"] and report["executed"] == ["seed=1"]
    assert (tmp_path / "runs" / "seed=0" / "done.json").stat().st_mtime_ns == finished
    pd.testing.assert_frame_equal(_dataset(tmp_path), _dataset(local_sweep[0]))


def test_a_failed_run_is_reported_and_the_others_finish(recipe: Path, tmp_path: Path) -> None:
    """A run that fails while it runs (no transfer can be planned in one collision check) is reported; the other
    finishes."""
    report = _sweep(recipe, tmp_path, "--seeds", "0", "--set", "planning.max_checks=100000,1", "--workers", "1")
    assert report["executed"] == ["seed=0,planning.max_checks=1", "seed=0,planning.max_checks=100000"]
    assert [f["run_id"] for f in report["failed"]] == ["seed=0,planning.max_checks=1"]
    assert "no transfer of pool 0 could be planned" in report["failed"][0]["error"]
    assert set(_dataset(tmp_path)["run"]) == {"seed=0,planning.max_checks=100000"}


def test_a_bad_setting_anywhere_in_the_grid_is_refused_before_any_run(recipe: Path, tmp_path: Path) -> None:
    proc = evoplan("sweep", str(recipe), "--out", str(tmp_path / "s"), "--seeds", "0", "--set", "train.episodes=24,-5")
    assert proc.returncode == 2 and "train.episodes" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize(
    "args, fragment", [(["--seeds", "a-b"], "--seeds"), (["--seeds", "0", "--set", "train.lr"], "--set")]
)
def test_bad_sweep_arguments_exit_2(recipe: Path, tmp_path: Path, args: list[str], fragment: str) -> None:
    proc = evoplan("sweep", str(recipe), "--out", str(tmp_path), *args)
    assert proc.returncode == 2 and fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
