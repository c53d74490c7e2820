"""`evoplan compare`: a run against itself passes, a doctored regression fails (exit 1) and is named."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
from evoplan_run import evoplan

MEANDER = "evaluation_path.points_xy_m=[[0.35,-0.30],[0.55,-0.30],[0.55,-0.15]]"


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cmp") / "a"
    proc = evoplan(
        "simulate",
        "quickstart",
        "--method",
        "speed-adjust",
        "--mass",
        "1.2",
        "--mass",
        "4.4",
        "--out",
        str(out),
        "--set",
        MEANDER,
    )
    assert proc.returncode == 0, proc.stderr
    return out


def doctored(baseline: Path, folder: Path, slower: float = 1.0, violations: int = 0) -> Path:
    """A copy of ``baseline`` whose heavier episode is ``slower`` times slower and has ``violations``."""
    shutil.copytree(baseline, folder)
    episodes = pd.read_parquet(folder / "episodes.parquet")
    heavy = episodes["mass_kg"] > 4
    episodes.loc[heavy, "executed_time_s"] *= slower
    episodes.loc[heavy, "violations"] = violations
    episodes.to_parquet(folder / "episodes.parquet")
    return folder


def test_a_run_against_itself_passes(baseline: Path) -> None:
    proc = evoplan("compare", str(baseline), str(baseline))
    assert proc.returncode == 0, proc.stderr
    assert "0 regression(s)" in proc.stdout
    assert "speed-adjust" in proc.stdout and "4-4.5" in proc.stdout


def test_a_slower_violating_run_fails_and_names_the_bin(baseline: Path, tmp_path: Path) -> None:
    worse = doctored(baseline, tmp_path / "b", slower=1.10, violations=2)
    junit, markdown = tmp_path / "compare.xml", tmp_path / "compare.md"
    proc = evoplan("compare", str(baseline), str(worse), "--junit", str(junit), "--markdown", str(markdown))
    assert proc.returncode == 1, proc.stderr
    assert "2 regression(s)" in proc.stderr and "Traceback" not in proc.stderr
    regressed = [line for line in proc.stdout.splitlines() if "REGRESSED" in line]
    assert len(regressed) == 2 and all("4-4.5" in line for line in regressed)
    assert any("+10.0 %" in line for line in regressed)
    suite = ET.parse(junit).getroot()
    assert suite.get("failures") == "2"
    failed = [case.get("name") for case in suite.iter("testcase") if case.find("failure") is not None]
    assert sorted(failed) == ["meander/speed-adjust/4kg/time", "meander/speed-adjust/4kg/violations"]
    assert "| meander | speed-adjust | 4-4.5 | time |" in markdown.read_text()


def test_tolerance_and_fail_on_select_what_gates(baseline: Path, tmp_path: Path) -> None:
    worse = doctored(baseline, tmp_path / "b", slower=1.04, violations=1)
    assert evoplan("compare", str(baseline), str(worse), "--fail-on", "time").returncode == 1  # 4 % > 2 %
    tolerant = evoplan("compare", str(baseline), str(worse), "--fail-on", "time", "--tolerance", "time=0.05")
    assert tolerant.returncode == 0, tolerant.stderr
    loose = evoplan("compare", str(baseline), str(worse), "--tolerance", "time=0.05", "--tolerance", "violations=1")
    assert loose.returncode == 0, loose.stderr


@pytest.mark.parametrize(
    "args, names",
    [
        (["--tolerance", "speed=0.1"], "--tolerance: unknown metric 'speed'"),
        (["--tolerance", "time=nan"], "--tolerance: time must be a finite number >= 0"),
        (["--tolerance", "time"], "--tolerance: expected METRIC=NUMBER"),
    ],
)
def test_bad_tolerances_exit_2_with_one_line(baseline: Path, args: list[str], names: str) -> None:
    proc = evoplan("compare", str(baseline), str(baseline), *args)
    assert proc.returncode == 2 and names in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_folder_without_episodes_exits_2(baseline: Path, tmp_path: Path) -> None:
    proc = evoplan("compare", str(baseline), str(tmp_path))
    assert proc.returncode == 2 and "no episodes.parquet" in proc.stderr
