"""Worker processes: they die with their parent (kill -9, SIGTERM, Ctrl-C), and a failing one fails the run.

Every command runs as a subprocess with a marker in its environment, which its workers (and theirs)
inherit: the survivors of a killed command are the processes whose ``/proc/PID/environ`` still holds it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
import yaml

from evoplan_cli.cell import Cell
from evoplan_cli.learning.train import train
from evoplan_cli.recipe import load_recipe

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").is_file(), reason="reads /proc")

MARKER = "EVOPLAN_PROCESS_TEST"
GONE_S = 5.0  # s within which every process of a killed command must have ended


def marked(token: str) -> list[int]:
    """Pids of the live processes whose environment holds ``MARKER=token`` (zombies have none)."""
    needle = f"{MARKER}={token}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if needle in (entry / "environ").read_bytes().split(b"\0"):
                    found.append(int(entry.name))
            except OSError:  # ended meanwhile, or not ours
                pass
    return found


def start(*args: str) -> tuple[subprocess.Popen, str]:
    """``evoplan ARGS`` in its own session (a process group, as a terminal gives it), with a fresh marker."""
    token = uuid.uuid4().hex
    process = subprocess.Popen(
        [sys.executable, "-m", "evoplan_cli.cli", *args],
        env={**os.environ, MARKER: token},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    return process, token


def wait_for(process: subprocess.Popen, token: str, count: int, timeout: float = 120.0) -> None:
    """Until ``count`` processes carry the marker (the command and its workers are up)."""
    deadline = time.monotonic() + timeout
    while len(marked(token)) < count:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, f"only {marked(token)} after {timeout} s"
        time.sleep(0.2)
    time.sleep(1.0)  # the workers past their imports, at work


def assert_all_gone(token: str) -> float:
    """Every marked process ends within GONE_S; returns how long that took, s."""
    started = time.monotonic()
    while marked(token):
        assert time.monotonic() - started < GONE_S, f"survivors: {marked(token)}"
        time.sleep(0.1)
    return time.monotonic() - started


@pytest.fixture(scope="module")
def model(tiny_recipe: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("model")
    train(Cell.from_recipe(load_recipe(tiny_recipe)), run_dir, progress=False)
    return run_dir


def _eval(tiny_recipe: Path, model: Path, out: Path) -> tuple[subprocess.Popen, str]:
    """An evaluation long enough to be killed in the middle, on two worker processes."""
    args = ["--set", "eval.workers=2", "--set", "eval.trials=30"]
    return start("eval", str(tiny_recipe), "--model", str(model), "--out", str(out), *args)


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_evaluation_workers_die_with_a_killed_parent(
    tiny_recipe: Path, model: Path, tmp_path: Path, signum: int
) -> None:
    process, token = _eval(tiny_recipe, model, tmp_path / "eval")
    wait_for(process, token, 3)  # the command and its two workers
    process.send_signal(signum)
    process.communicate(timeout=30)
    assert_all_gone(token)
    if signum == signal.SIGTERM:
        assert process.returncode == 128 + signal.SIGTERM


def test_ctrl_c_ends_the_whole_evaluation_with_one_line(tiny_recipe: Path, model: Path, tmp_path: Path) -> None:
    """SIGINT to the process group (what a terminal's Ctrl-C does): exit 130, one line, no worker left, no
    evaluation file written."""
    process, token = _eval(tiny_recipe, model, tmp_path / "eval")
    wait_for(process, token, 3)
    os.killpg(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["interrupted (SIGINT)"], stderr
    assert_all_gone(token)
    written = [p.name for p in (tmp_path / "eval").rglob("*") if p.is_file()] if (tmp_path / "eval").exists() else []
    assert not [name for name in written if name.endswith((".parquet", ".json"))], written


def test_sweep_workers_and_their_environment_workers_die_with_a_killed_parent(
    tiny_recipe: Path, tmp_path: Path
) -> None:
    """Two runs at once, each training on one environment worker process: four workers under the sweep."""
    recipe = yaml.safe_load(tiny_recipe.read_text())
    recipe["train"].update(workers=1, episodes=400)
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(recipe))
    process, token = start("sweep", str(path), "--seeds", "0-1", "--workers", "2", "--out", str(tmp_path / "out"))
    wait_for(process, token, 5)
    process.kill()
    process.communicate(timeout=30)
    assert_all_gone(token)
    assert not list((tmp_path / "out").rglob("done.json"))


FAILING_TRAINING = """
import json, os, signal, sys, multiprocessing
from pathlib import Path
from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.learning.train import train
from evoplan_cli.recipe import load_recipe

def kill_a_worker(episodes):
    os.kill(multiprocessing.active_children()[0].pid, signal.SIGKILL)

if __name__ == "__main__":
    recipe, out, failure = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    found = {}
    for workers in (0, 2):
        overrides = [f"train.workers={workers}"]
        if failure == "fmu":  # a file that is no FMU: the plant fails where the environments are built
            overrides += ["plant.kind=fmu", f"plant.fmu={out / 'bad.fmu'}"]
        hook = kill_a_worker if failure == "killed" and workers else None
        try:
            train(Cell.from_recipe(load_recipe(recipe, overrides)), out / "run", progress=False, on_round=hook)
            found[workers] = ["finished", ""]
        except (InputError, RunFailure) as e:
            found[workers] = [type(e).__name__, str(e)]
    print(json.dumps(found))
"""


def _failing_training(tiny_recipe: Path, tmp_path: Path, failure: str) -> dict:
    (tmp_path / "bad.fmu").write_text("not an FMU")
    script = tmp_path / "failing.py"
    script.write_text(FAILING_TRAINING)
    proc = subprocess.run(
        [sys.executable, str(script), str(tiny_recipe), str(tmp_path), failure],
        capture_output=True,
        text=True,
        timeout=300,  # a hanging parent fails the test here
    )
    assert proc.returncode == 0, proc.stderr
    return {int(k): v for k, v in json.loads(proc.stdout).items()}


def test_an_error_in_a_training_worker_is_raised_in_the_parent_as_without_workers(
    tiny_recipe: Path, tmp_path: Path
) -> None:
    found = _failing_training(tiny_recipe, tmp_path, "fmu")
    assert found[0][0] == "InputError" and "bad.fmu: not an FMU" in found[0][1]
    assert found[2] == found[0]


def test_a_training_worker_that_dies_is_a_run_failure(tiny_recipe: Path, tmp_path: Path) -> None:
    found = _failing_training(tiny_recipe, tmp_path, "killed")
    assert found[0] == ["finished", ""]
    assert found[2][0] == "RunFailure" and "worker process died (exit code -9" in found[2][1]
