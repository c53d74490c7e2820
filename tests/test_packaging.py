"""Installed as a wheel: the packaged plants, recipes and FMU sources, found from any working directory.

The wheel is built here from a clean copy of its sources and its file list is checked against the
checkout; `.ci/run` also installs it into a fresh virtual environment and runs it from an empty folder.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from evoplan_run import evoplan

from evoplan_cli.paths import FMUS_DIR, PLANTS_DIR, RECIPES_DIR, find_data
from evoplan_cli.plant.config import load_plant_config
from evoplan_cli.recipe import load_recipe

ROOT = Path(__file__).resolve().parent.parent
#: what the wheel is built from (as in .ci/run)
WHEEL_SOURCES = ("pyproject.toml", "README.md", "evoplan_cli", "plants", "recipes", "fmus")


def packaged_files() -> set[str]:
    """The checkout's files that the wheel must carry, as wheel paths: every module, all of plants/, the
    recipes, and of each FMU source folder what `evoplan fmu build` reads plus its README."""
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "evoplan_cli").rglob("*.py")}
    data = [p for p in (ROOT / "plants").rglob("*") if p.is_file()]
    data += (ROOT / "recipes").glob("*.yaml")
    for source in (ROOT / "fmus").glob("*/modelDescription.xml"):
        data += [
            source,
            *source.parent.glob("*.md"),
            *(p for p in (source.parent / "sources").rglob("*") if p.is_file()),
        ]
    return modules | {f"evoplan_cli/resources/{p.relative_to(ROOT).as_posix()}" for p in data}


def test_the_wheel_carries_the_plants_recipes_and_fmu_sources_but_no_built_fmu(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for name in WHEEL_SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, src / name)
    # a built FMU, its log and a CMake folder beside the sources stay out of the wheel
    (src / "fmus" / "suction_gripper.fmu").write_bytes(b"PK")
    (src / "fmus" / "suction_gripper.fmu.build.log").write_text("log")
    (src / "fmus" / "suction_gripper" / "build").mkdir()
    (src / "fmus" / "suction_gripper" / "build" / "CMakeCache.txt").write_text("cache")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path),
            str(src),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("evoplan-*.whl")
    names = {n for n in zipfile.ZipFile(wheel).namelist() if not n.startswith("evoplan-")}
    assert packaged_files() <= names, sorted(packaged_files() - names)
    for required in ("plants/ur5.yaml", "plants/rv7fl/rv7fl.urdf", "recipes/quickstart.yaml"):
        assert f"evoplan_cli/resources/{required}" in names
    assert "evoplan_cli/resources/fmus/suction_gripper/sources/suction_gripper.c" in names
    assert not [n for n in names if n.endswith((".fmu", ".log")) or "/build/" in n]
    assert not [n for n in names if not n.startswith("evoplan_cli/")]  # no stray top-level folders


def test_names_and_packaged_paths_resolve_from_any_working_directory(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert load_recipe("quickstart").source == RECIPES_DIR / "quickstart.yaml"
    assert load_recipe("recipes/quickstart.yaml").source == RECIPES_DIR / "quickstart.yaml"
    assert load_plant_config("plants/rv7fl.yaml").source == PLANTS_DIR / "rv7fl.yaml"
    assert load_plant_config("rv7fl").urdf_path() == PLANTS_DIR / "rv7fl" / "rv7fl.urdf"
    assert find_data("fmus/suction_gripper") == FMUS_DIR / "suction_gripper"
    # a file of the working directory comes first; a path the package lacks stays as given
    (tmp_path / "recipes").mkdir()
    (tmp_path / "recipes" / "quickstart.yaml").write_text((RECIPES_DIR / "quickstart.yaml").read_text())
    assert load_recipe("recipes/quickstart.yaml").source == Path("recipes/quickstart.yaml")
    assert find_data("plants/nothing.yaml") == Path("plants/nothing.yaml")
    assert find_data("other/ur5.yaml") == Path("other/ur5.yaml")


@pytest.mark.slow
def test_fmu_build_of_the_packaged_source_writes_into_the_working_directory(tmp_path: Path) -> None:
    packaged = {p: p.stat().st_mtime_ns for p in FMUS_DIR.iterdir()}
    result = evoplan("fmu", "build", "fmus/suction_gripper", "--json", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == {"fmu": "fmus/suction_gripper.fmu"}
    assert zipfile.is_zipfile(tmp_path / "fmus" / "suction_gripper.fmu")
    assert {p: p.stat().st_mtime_ns for p in FMUS_DIR.iterdir()} == packaged  # nothing written into the package
    result = evoplan("fmu", "build", "fmus/nothing", cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.strip() == "error: fmus/nothing: no such FMU source folder"
