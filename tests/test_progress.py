"""Progress of `evoplan train`: a tqdm bar with rate and ETA on a terminal, one summary line when stderr is
not one, nothing with --quiet; and the TensorBoard scalars of the run, read by tensorboard's EventAccumulator."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from evoplan_run import evoplan
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from evoplan_cli.progress import Progress

pytestmark = pytest.mark.slow
TINY = ["--set", "train.episodes=8", "--set", "train.checkpoint_every=8"]  # two rounds of the tiny recipe's 4 envs


def test_train_off_a_terminal_prints_one_summary_line_and_logs_tensorboard(tiny_recipe: Path, tmp_path: Path) -> None:
    proc = evoplan("train", str(tiny_recipe), "--out", str(tmp_path / "run"), *TINY)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "ETA" not in proc.stderr and "%|" not in proc.stderr
    assert [line for line in proc.stderr.splitlines() if line.startswith("train: ")] == [
        next(line for line in proc.stderr.splitlines() if line.startswith("train: 8/8 episodes in "))
    ]
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"))
    events.Reload()
    log = pd.read_parquet(tmp_path / "run" / "train_log.parquet")
    returns = events.Scalars("episode/return")
    assert [e.step for e in returns] == [4, 8]
    expected = [log["return"].iloc[:4].mean(), log["return"].iloc[4:].mean()]
    np.testing.assert_allclose([e.value for e in returns], expected, rtol=1e-6)  # float32 in the event file
    assert {"episode/violating", "episode/dropped", "train/epsilon", "train/loss"} <= set(events.Tags()["scalars"])


def test_train_quiet_prints_no_progress(tiny_recipe: Path, tmp_path: Path) -> None:
    sets = ["--set", "train.episodes=4", "--set", "train.tensorboard=false"]
    proc = evoplan("train", str(tiny_recipe), "--out", str(tmp_path / "run"), *sets, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "train: " not in proc.stderr and "\r" not in proc.stderr
    assert not (tmp_path / "run" / "tensorboard").exists()


def test_train_on_a_terminal_shows_a_bar_with_rate_and_eta(tiny_recipe: Path, tmp_path: Path) -> None:
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # a 120-column terminal
    sets = ["--set", "train.episodes=4", "--set", "train.tensorboard=false"]
    command = [
        sys.executable,
        "-m",
        "evoplan_cli.cli",
        "train",
        str(tiny_recipe),
        "--out",
        str(tmp_path / "run"),
        *sets,
    ]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the follower side closed: the process ended
            break
        if not chunk:
            break
        chunks.append(chunk)
    assert proc.wait(timeout=600) == 0
    os.close(leader)
    terminal = b"".join(chunks).decode(errors="replace")
    assert "train: 100%" in terminal and "4/4" in terminal and "episodes/s" in terminal and "<00:00" in terminal
    assert "train: 4/4 episodes in" not in terminal  # the bar, not the summary line


def test_progress_on_a_stream_that_is_not_a_terminal_is_one_line_at_the_end() -> None:
    stream = io.StringIO()
    with Progress("plan", 3, "queries", stream=stream) as progress:
        for done in range(1, 4):
            progress.update(done)
            assert stream.getvalue() == ""
    assert stream.getvalue().startswith("plan: 3/3 queries in ") and stream.getvalue().count("\n") == 1
    quiet = io.StringIO()
    with Progress("plan", 3, "queries", quiet=True, stream=quiet) as progress:
        progress.update(3)
    assert quiet.getvalue() == ""


def test_plan_prints_its_stage_line_off_a_terminal_and_nothing_with_global_quiet(
    tiny_recipe: Path, tmp_path: Path
) -> None:
    proc = evoplan("plan", str(tiny_recipe), "--out", str(tmp_path / "a"))
    assert proc.returncode == 0, proc.stderr
    assert [line for line in proc.stderr.splitlines() if line.startswith("plan: ")][0].startswith(
        "plan: 2/2 queries in "
    )
    quiet = evoplan("--quiet", "plan", str(tiny_recipe), "--out", str(tmp_path / "b"))
    assert quiet.returncode == 0, quiet.stderr
    assert "plan: " not in quiet.stderr and "\r" not in quiet.stderr


def test_tracked_prints_no_summary_when_the_work_fails() -> None:
    from evoplan_cli.progress import tracked

    stream = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("sys.stderr", stream)

        def failing():
            yield 1
            raise RuntimeError("broken")

        with pytest.raises(RuntimeError):
            list(tracked(failing(), "stage", 2, "items"))
        assert stream.getvalue() == ""
        assert list(tracked([1, 2], "stage", 2, "items")) == [1, 2]
    assert stream.getvalue().startswith("stage: 2/2 items in ")
