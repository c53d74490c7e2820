"""Worker processes: they die with their parent (kill -9, SIGTERM, Ctrl-C), and a failing one fails the run.

Every command runs as a subprocess with a marker in its environment, which its workers (and theirs)
inherit: the survivors of a killed command are the processes whose ``/proc/PID/environ`` still holds it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest
import yaml

from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.learning.train import train
from evoplan_cli.processes import cores
from evoplan_cli.recipe import load_recipe
from evoplan_cli.sweep.run import run_cpus, sweep_budget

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


def assert_all_gone(token: str, within: float = GONE_S) -> float:
    """Every marked process ends within ``within`` s; returns how long that took, s."""
    started = time.monotonic()
    while marked(token):
        assert time.monotonic() - started < within, f"survivors: {marked(token)}"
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


RAY_AGENTS = ("dashboard/agent.py", "runtime_env/agent/main.py")  # the scripts of Ray's two agents


def agents(pids: list[int]) -> int:
    """How many of ``pids`` are Ray's agents: ``ray::DashboardAgent`` and ``ray::RuntimeEnvAgent``, or
    before they rename themselves, the command lines running their scripts."""
    found = 0
    for pid in pids:
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        found += (argv[0].startswith("ray::") and "Agent" in argv[0]) or any(a.endswith(RAY_AGENTS) for a in argv)
    return found


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_the_local_ray_cluster_of_a_killed_sweep_ends_with_it(
    tiny_recipe: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, signum: int
) -> None:
    """kill -9 (or SIGTERM) of `sweep --executor ray` once a run is at work and Ray's agents are up (or 30 s
    later; they outlived the command by a minute when it let ``ray.init`` start the cluster): head, GCS,
    raylet, agents and the run's worker all end within seconds; SIGTERM is exit 143 with one line."""
    pytest.importorskip("ray", reason="the ray extra is not installed")
    ray_tmp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths have a length limit
    monkeypatch.setenv("RAY_TMPDIR", str(ray_tmp))  # the cluster's session folder, left by a killed command
    recipe = yaml.safe_load(tiny_recipe.read_text())
    recipe["train"].update(episodes=20_000)  # never finishes here
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(recipe))
    out = tmp_path / "out"
    process, token = start("sweep", str(path), "--seeds", "0", "--executor", "ray", "--out", str(out))
    try:
        deadline = time.monotonic() + 300.0  # Ray starts slowly on a busy machine
        while not (out / "runs").is_dir():  # a run at work
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "no run started within 300 s"
            time.sleep(0.2)
        deadline = time.monotonic() + 30.0  # the agents, which Ray starts late and sometimes not at all
        while agents(marked(token)) < 2 and time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()
            time.sleep(0.2)
        process.send_signal(signum)
        _, err = process.communicate(timeout=30)
        if signum == signal.SIGTERM:
            assert process.returncode == 143, err
            assert err.strip().splitlines() == ["interrupted (SIGTERM)"], err
        assert_all_gone(token, within=10.0)
        assert not list(out.rglob("done.json"))
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)


FAILING_TRAINING = """
import json, os, signal, sys, multiprocessing
from pathlib import Path
from evoplan_cli.cell import Cell
from evoplan_cli.errors import InputError
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.learning.train import train
from evoplan_cli.processes import cores
from evoplan_cli.recipe import load_recipe
from evoplan_cli.sweep.run import run_cpus, sweep_budget

def kill_a_worker(episodes):
    os.kill(multiprocessing.active_children()[0].pid, signal.SIGKILL)

if __name__ == "__main__":
    recipe, out = sys.argv[1], Path(sys.argv[2])
    bad_fmu = ["plant.kind=fmu", f"plant.fmu={out / 'bad.fmu'}"]  # no FMU: fails where the environments are built
    found = {}
    for case, workers, overrides, hook in [
        ("fmu", 0, bad_fmu, None), ("fmu", 2, bad_fmu, None), ("killed", 2, [], kill_a_worker)
    ]:
        cell = Cell.from_recipe(load_recipe(recipe, [f"train.workers={workers}", *overrides]))
        try:
            train(cell, out / "run", progress=False, on_round=hook)
            found[f"{case}-{workers}"] = ["finished", ""]
        except (InputError, RunFailure) as e:
            found[f"{case}-{workers}"] = [type(e).__name__, str(e)]
    print(json.dumps(found))
"""


def test_a_failing_or_dying_training_worker_fails_the_run_as_it_would_without_workers(
    tiny_recipe: Path, model: Path, tmp_path: Path
) -> None:
    """A worker's exception is raised in the parent as itself (the same as with train.workers: 0); a
    worker killed mid-run is a RunFailure. A hanging parent fails at the subprocess timeout."""
    (tmp_path / "bad.fmu").write_text("not an FMU")
    shutil.copytree(model / "pools", tmp_path / "run" / "pools")  # planned already
    script = tmp_path / "failing.py"
    script.write_text(FAILING_TRAINING)
    proc = subprocess.run(
        [sys.executable, str(script), str(tiny_recipe), str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    assert found["fmu-0"][0] == "InputError" and "bad.fmu: not an FMU" in found["fmu-0"][1]
    assert found["fmu-2"] == found["fmu-0"]
    assert found["killed-2"][0] == "RunFailure" and "worker process died (exit code -9" in found["killed-2"][1]


def test_a_sweep_splits_the_cores_among_its_runs(tiny_recipe: Path) -> None:
    """Runs at once x cores per run never exceeds the cores; 0 takes as many runs as fit; eval.workers 0
    counts as one core (it gets the run's share); asking for more is refused naming the settings."""
    assert cores() == len(os.sched_getaffinity(0))
    plain = load_recipe(tiny_recipe, ["eval.workers=0"])  # training in-process, one torch thread
    two = load_recipe(tiny_recipe, ["train.workers=2", "eval.workers=0"])
    assert run_cpus(plain) == 1 and run_cpus(two) == 2 and run_cpus(load_recipe(tiny_recipe, ["eval.workers=3"])) == 3
    assert sweep_budget([plain], runs=10, workers=0, available=8) == (8, 1)
    assert sweep_budget([plain, two], runs=10, workers=0, available=8) == (4, 2)
    assert sweep_budget([plain], runs=3, workers=0, available=8) == (3, 2)  # fewer runs: more cores each
    assert sweep_budget([plain], runs=10, workers=2, available=8) == (2, 4)
    assert sweep_budget([two], runs=10, workers=0, available=1) == (1, 2)  # one run at a time: as `evoplan run`
    with pytest.raises(InputError, match=r"--workers 3: 3 runs at once x 2 cores each .* exceed the 4 cores"):
        sweep_budget([two], runs=10, workers=3, available=4)
