"""Output folders: complete-old or complete-new after kill -9 at any point, readers refuse broken ones,
one command per folder (issue 15 items 1-3).

The fault injection runs the real command in a subprocess with ``EVOPLAN_TEST_PAUSE_AT=<point>``
(:func:`evoplan_cli.data.pause_point`): it stops at the point, the test kills its process group with
SIGKILL and looks at the folder.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pandas as pd
import pytest
from evoplan_run import evoplan, evoplan_main

from evoplan_cli.data import MANIFEST, FolderLock, publish, verify_manifest, write_manifest
from evoplan_cli.data.io import PAUSE_ENV
from evoplan_cli.errors import InputError
from evoplan_cli.learning.policy import LearnedPolicy


def paused(point: str, argv: list[str], timeout: float = 300) -> subprocess.Popen:
    """``python ARGV`` started in its own process group, returned once it waits at ``point``."""
    proc = subprocess.Popen(
        [sys.executable, *argv],
        env={**os.environ, PAUSE_ENV: point},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    watchdog = threading.Timer(timeout, lambda: os.killpg(proc.pid, signal.SIGKILL))
    watchdog.start()
    try:
        lines = []
        for line in proc.stderr:  # type: ignore[union-attr]
            lines.append(line)
            if f"paused at {point}" in line:
                return proc
    finally:
        watchdog.cancel()
    raise AssertionError(f"never paused at {point} (exit {proc.wait()}): {''.join(lines)[-2000:]}")


def kill9(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def evoplan_paused(point: str, *args: str) -> subprocess.Popen:
    return paused(point, ["-m", "evoplan_cli.cli", *args])


def contents(folder: Path) -> dict[str, bytes]:
    """Every non-hidden file of ``folder`` (relative path -> bytes)."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.relative_to(folder).parts[0].startswith(".")
    }


# --- the mechanism, in process and with a killed writer ------------------------------------------

PUBLISH = """
import sys
from pathlib import Path
from evoplan_cli.data import publish
with publish(sys.argv[1]) as staging:
    (staging / "a.txt").write_text("new a")
    (staging / "sub").mkdir()
    (staging / "sub" / "b.txt").write_text("new b")
"""


def _old_result(folder: Path) -> dict[str, bytes]:
    with publish(folder) as staging:
        (staging / "a.txt").write_text("old a")
        (staging / "gone.txt").write_text("only in the old result")
    (folder / "user.txt").write_text("not part of any result")
    return contents(folder)


def test_publish_replaces_the_old_result_and_leaves_other_files(tmp_path: Path) -> None:
    old = _old_result(tmp_path / "out")
    assert set(verify_manifest(tmp_path / "out")) == {"a.txt", "gone.txt"}
    with publish(tmp_path / "out") as staging:
        (staging / "a.txt").write_text("new a")
    assert contents(tmp_path / "out").keys() == {"a.txt", "user.txt", MANIFEST}
    assert (tmp_path / "out" / "a.txt").read_text() == "new a" and old["user.txt"] == b"not part of any result"
    with pytest.raises(RuntimeError), publish(tmp_path / "out") as staging:
        (staging / "a.txt").write_text("never published")
        raise RuntimeError
    assert (tmp_path / "out" / "a.txt").read_text() == "new a"
    assert [p.name for p in (tmp_path / "out").iterdir() if p.name.startswith(".")] == []  # no staging, no lock


@pytest.mark.parametrize(
    ("point", "complete"),
    [("wrote:manifest.json", "old"), ("committed", "new"), ("replaced:a.txt", "new"), ("replaced:sub/b.txt", "new")],
)
def test_a_writer_killed_at_any_point_leaves_the_old_or_the_new_result(
    tmp_path: Path, point: str, complete: str
) -> None:
    folder = tmp_path / "out"
    old = _old_result(folder)
    kill9(paused(point, ["-c", PUBLISH, str(folder)]))
    verify_manifest(folder)  # a reader finishes a commit that the killed writer left
    if complete == "old":
        assert contents(folder) == old
        assert any(p.name.startswith(".staging-") for p in folder.iterdir())  # the dead writer's
    else:
        assert contents(folder).keys() == {"a.txt", "sub/b.txt", "user.txt", MANIFEST}
        assert (folder / "a.txt").read_text() == "new a" and (folder / "sub" / "b.txt").read_text() == "new b"
    with FolderLock(folder):  # the next writer: the lock is free, stale staging folders go
        assert not [p for p in folder.iterdir() if p.name.startswith(".staging-")]


def test_a_hand_corrupted_missing_or_unlisted_file_fails_verification(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    _old_result(folder)
    data = bytearray((folder / "a.txt").read_bytes())
    data[0] ^= 1  # same size, one bit
    (folder / "a.txt").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"out: a.txt: does not match meta/manifest.json"):
        verify_manifest(folder)
    (folder / "a.txt").unlink()
    with pytest.raises(InputError, match=r"a.txt: no such file, yet meta/manifest.json lists it"):
        verify_manifest(folder)
    write_manifest(folder)
    with pytest.raises(InputError, match=r"model.pt: not part of the result"):
        verify_manifest(folder, ["model.pt"])
    (folder / MANIFEST).unlink()
    with pytest.raises(InputError, match=r"out: no meta/manifest.json .*re-run"):
        verify_manifest(folder)
    (folder / MANIFEST).write_text(json.dumps({"format": "evoplan-manifest/1", "files": {"../x": {}}}))
    with pytest.raises(InputError, match="not an evoplan manifest"):
        verify_manifest(folder)


def test_a_held_lock_names_its_holder_and_dies_with_it(tmp_path: Path) -> None:
    holder = paused(
        "locked",
        [
            "-c",
            "import sys\nfrom evoplan_cli.data import FolderLock\nFolderLock(sys.argv[1]).__enter__()",
            str(tmp_path),
        ],
    )
    with pytest.raises(InputError, match=rf"{tmp_path}: in use by pid {holder.pid} on .*started"):
        FolderLock(tmp_path).__enter__()
    kill9(holder)
    with FolderLock(tmp_path):
        pass


# --- the commands --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tiny_recipe: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny training run with its evaluation in ``eval/`` (2 trials)."""
    run_dir = tmp_path_factory.mktemp("trained") / "run"
    for args in (
        ["train", str(tiny_recipe), "--out", str(run_dir)],
        ["eval", str(tiny_recipe), "--model", str(run_dir)],
    ):
        done = evoplan(*args)
        assert done.returncode == 0, done.stderr
    return run_dir


def test_a_second_command_on_the_same_out_exits_2_naming_the_first(tiny_recipe: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "sim")
    first = evoplan_paused("locked", "simulate", str(tiny_recipe), "--method", "original", "--out", out)
    second = evoplan("simulate", str(tiny_recipe), "--method", "original", "--out", out)
    assert second.returncode == 2 and second.stderr.count("\n") == 1, second.stderr
    assert f"in use by pid {first.pid}" in second.stderr and "evoplan simulate" in second.stderr
    kill9(first)
    third = evoplan("simulate", str(tiny_recipe), "--method", "original", "--out", out)
    assert third.returncode == 0, third.stderr  # kill -9 left no stale lock
    verify_manifest(tmp_path / "sim", ["episodes.parquet", "ticks.parquet"])


def test_eval_killed_after_writing_episodes_leaves_the_old_result_for_report_and_export(
    tiny_recipe: Path, trained: Path, tmp_path: Path
) -> None:
    """Issue 15 item 1: eval into an existing folder with another trial count, killed once the new
    episodes.parquet is written; report and export must see the complete old evaluation."""
    folder = tmp_path / "eval"
    shutil.copytree(trained / "eval", folder)
    old = contents(folder)
    args = ["eval", str(tiny_recipe), "--model", str(trained), "--out", str(folder), "--set", "eval.trials=3"]
    kill9(evoplan_paused("wrote:episodes.parquet", *args))
    assert evoplan_main("report", str(folder))[0] == 0
    assert {k: v for k, v in contents(folder).items() if not k.startswith("figures/") and k != "report.md"} == old
    code, _, err = evoplan_main("export", str(folder), "--out", str(tmp_path / "ros"))
    assert code == 0, err
    old_episodes = pd.read_parquet(folder / "episodes.parquet")
    old_episodes = old_episodes[old_episodes.path_set == "meander"]  # the runs with ticks (none off the meander)
    assert len(list((tmp_path / "ros").glob("episode_*.yaml"))) == len(old_episodes)

    kill9(evoplan_paused("replaced:episodes.parquet", *args))  # past the commit: the new result, finished by report
    assert evoplan_main("report", str(folder))[0] == 0
    new_episodes = pd.read_parquet(folder / "episodes.parquet")
    new_episodes = new_episodes[new_episodes.path_set == "meander"]
    assert len(new_episodes) > len(old_episodes)
    assert set(pd.read_parquet(folder / "ticks.parquet").episode_index) == set(new_episodes.episode_index)
    assert json.loads((folder / "summary.json").read_text())["trials"] == 3


def test_report_and_export_refuse_a_corrupted_or_pre_manifest_evaluation(trained: Path, tmp_path: Path) -> None:
    corrupted, legacy = tmp_path / "corrupted", tmp_path / "legacy"
    for copy in (corrupted, legacy):
        shutil.copytree(trained / "eval", copy)
    ticks = corrupted / "ticks.parquet"
    ticks.write_bytes(ticks.read_bytes()[:-9] + b"x" + ticks.read_bytes()[-8:])  # one byte, same size
    (legacy / MANIFEST).unlink()
    for folder, problem in ((corrupted, "ticks.parquet: does not match"), (legacy, "no meta/manifest.json")):
        for args in (["report", str(folder)], ["export", str(folder), "--out", str(tmp_path / "x")]):
            code, _, err = evoplan_main(*args)
            assert code == 2 and err.count("\n") == 1, err
            assert str(folder) in err and problem in err and "re-run" in err


def test_retrain_killed_after_its_first_checkpoint_keeps_the_old_model_then_resumes(
    tiny_recipe: Path, trained: Path, tmp_path: Path
) -> None:
    """Issue 15 item 2: the old model.pt stays the one its train_log belongs to until the new run is
    published; a model.pt from another run is refused by eval --model."""
    run_dir = tmp_path / "run"
    shutil.copytree(trained, run_dir)
    old = contents(run_dir)
    args = ["train", str(tiny_recipe), "--out", str(run_dir), "--set", "train.seed=5"]
    kill9(evoplan_paused("wrote:episode-0000012.pt", *args))
    for name in ("model.pt", "train_log.parquet", "steps.parquet", "meta/info.json", MANIFEST):
        assert (run_dir / name).read_bytes() == old[name], name
    LearnedPolicy.load(run_dir)
    done = evoplan(*args, "--resume")
    assert done.returncode == 0, done.stderr
    assert (run_dir / "model.pt").read_bytes() != old["model.pt"]
    LearnedPolicy.load(run_dir)
    shutil.copy(trained / "model.pt", run_dir / "model.pt")  # the other run's model beside this run's log
    for args in (
        ["eval", str(tiny_recipe), "--model", str(run_dir)],
        ["depalletize", str(tiny_recipe), "--registry", "recipes/registry.yaml", "--model", str(run_dir)],
    ):
        code, _, err = evoplan_main(*args, "--out", str(tmp_path / "e"))
        assert code == 2 and err.count("\n") == 1, err
        assert "model.pt: does not match meta/manifest.json" in err and not (tmp_path / "e").exists()


def test_a_cached_pool_that_does_not_match_its_manifest_is_refused(
    tiny_recipe: Path, trained: Path, tmp_path: Path
) -> None:
    """Issue 15 item 3: training reuses pools/000 only if it is the complete result of one planning."""
    run_dir = tmp_path / "run"
    shutil.copytree(trained / "pools", run_dir / "pools")
    plans = run_dir / "pools" / "000" / "plans.parquet"
    plans.write_bytes(plans.read_bytes() + b"\0")
    done = evoplan("train", str(tiny_recipe), "--out", str(run_dir))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "pools/000: plans.parquet: does not match" in done.stderr and "delete the folder" in done.stderr


def test_plan_killed_while_writing_keeps_the_previous_pool(tiny_recipe: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan"
    assert evoplan("plan", str(tiny_recipe), "--out", str(out)).returncode == 0
    old = contents(out)
    kill9(evoplan_paused("wrote:trajectories.parquet", "plan", str(tiny_recipe), "--out", str(out), "--seed", "1"))
    assert contents(out) == old
    verify_manifest(out, ["plans.parquet", "trajectories.parquet"])


def test_a_sweep_rerun_killed_while_merging_keeps_the_previous_merge(tiny_recipe: Path, tmp_path: Path) -> None:
    """Finished runs are kept (each a complete run folder); the merged top level is published whole."""
    args = ["sweep", str(tiny_recipe), "--seeds", "0", "--workers", "1", "--out", str(tmp_path)]
    done = evoplan(*args)
    assert done.returncode == 0, done.stderr
    run_dir = tmp_path / "runs" / "seed=0"
    verify_manifest(run_dir, ["model.pt", "train_log.parquet"])
    verify_manifest(run_dir / "eval", ["episodes.parquet", "summary.json"])
    first = json.loads((tmp_path / "sweep.json").read_text())
    kill9(evoplan_paused("wrote:sweep.json", *args))  # a re-run: the run is skipped, the merge redone
    assert json.loads((tmp_path / "sweep.json").read_text()) == first
    verify_manifest(tmp_path, ["sweep.json", "summary.parquet"])
    kill9(evoplan_paused("replaced:sweep.json", *args))
    verify_manifest(tmp_path, ["sweep.json", "summary.parquet"])  # the commit is finished here
    assert json.loads((tmp_path / "sweep.json").read_text())["skipped"] == ["seed=0"] != first["skipped"]
