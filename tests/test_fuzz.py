"""Property-based fuzzing of the command line (issue 15): mutated recipes, ``--set`` values and the
arguments of the cheap commands exit 0, or 2 with one line naming the problem, never with a traceback,
within a time bound.

The cases run in this interpreter through the console entry point (``evoplan_main``): an exception
that escapes ``main`` is a traceback the user would see, and fails the test. ``evoplan recipe check``
runs what every command runs before its first stage (the preflight: plant file, URDF, meshes,
payload, planning box, FMUs, evaluation path), so the fuzzing reaches all of it without planning or
training. Hypothesis is derandomized (the same cases on every run, no example database) with a fixed
number of examples and a deadline per case; a handful of cases then run as the user runs them, in a
fresh process.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import zipfile
from datetime import timedelta
from pathlib import Path

import pytest
import yaml
from evoplan_run import evoplan_main
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from evoplan_cli.plant.config import load_plant_config
from evoplan_cli.recipe_keys import REQUIRED, SECTION, recipe_keys

REPO = Path(__file__).resolve().parent.parent
BASES = {name: yaml.safe_load((REPO / "recipes" / f"{name}.yaml").read_text()) for name in ("quickstart", "paper-ur5")}
KEYS = [k.path for k in recipe_keys()]
DEFAULTS = {k.path: k.default for k in recipe_keys() if k.default not in (REQUIRED, SECTION)}


def fuzz(examples: int) -> settings:
    return settings(
        max_examples=examples,
        deadline=timedelta(seconds=10),  # the time bound of one case (they take 10-200 ms)
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Files of every wrong kind, by name."""
    root = tmp_path_factory.mktemp("kinds")
    (root / "folder").mkdir()
    (root / "binary.yaml").write_bytes(bytes(range(256)))
    (root / "empty.yaml").write_text("")
    (root / "list.yaml").write_text("- 1\n- 2\n")
    (root / "scalar.yaml").write_text("42\n")
    (root / "fake.fmu").write_text("not a zip archive\n")
    with zipfile.ZipFile(root / "empty.fmu", "w") as archive:
        archive.writestr("readme.txt", "no model description")
    config = load_plant_config("ur5")
    shutil.copy(config.urdf_path(), root / "ur5.urdf")  # its meshes stay behind
    plant = yaml.safe_load((REPO / "plants" / "ur5.yaml").read_text())
    plant.update(urdf={"file": "ur5.urdf"}, payload=str(REPO / "plants" / "payload.yaml"))
    (root / "meshless.yaml").write_text(yaml.safe_dump(plant))
    (root / "dataset" / "meta").mkdir(parents=True)
    for name in ("episodes.parquet", "ticks.parquet"):
        (root / "dataset" / name).write_bytes(b"PAR1" + bytes(100) + b"PAR1")
    (root / "dataset" / "meta" / "info.json").write_text('{"recipe": {"robot": ')
    kinds = {p.name: str(p) for p in root.iterdir()}
    return {**kinds, "missing": str(root / "missing.yaml"), "ur5": "ur5", "rv7fl": "rv7fl", "proc": "/proc/1/x"}


ARGV_TEXT = st.text(st.characters(exclude_characters="\x00"), max_size=10)  # a command line cannot hold NUL
NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 2**64, -1, 0, 0.5, 1, 3, 7, 1e6])
NUMBER_TEXT = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "-0", "0", "1", "2.5", "4.99", "5", "50", "-1", "abc", "", "true"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
YAML_TEXT = st.one_of(
    st.sampled_from(
        [
            ".nan",
            ".inf",
            "-.inf",
            "1e999",
            "true",
            "null",
            "~",
            "[",
            "{",
            "[1, 2",
            "&a [*a]",
            "0x10",
            "1_000",
            "!!python/object/apply:os.system [ls]",
            "[.nan, 0]",
            "{a: 1}",
            "99999999999999999999999",
            "'x'",
            "[]",
            "-",
        ]
    ),
    ARGV_TEXT,
)


def values(files: dict[str, str]) -> st.SearchStrategy:
    leaf = st.one_of(NUMBERS, st.booleans(), st.none(), st.text(max_size=6), st.sampled_from(sorted(files.values())))
    return st.one_of(
        leaf,
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(2**70), 2**70),
        st.lists(NUMBERS, max_size=7),
        st.lists(st.lists(NUMBERS, max_size=3), max_size=3),
        st.dictionaries(st.sampled_from(["kind", "fmu", "x", "low"]), leaf, max_size=2),
    )


def near(value: object) -> st.SearchStrategy:
    """Values near a valid one: the same shape, each number scaled by 0, 1/2, 1, 2, 10 or -1."""
    if isinstance(value, bool) or value is None:
        return st.just(value)
    if isinstance(value, (int, float)):
        return st.sampled_from([0, 0.5, 1, 2, 10, -1]).map(lambda k: type(value)(value * k))
    if isinstance(value, list):
        return st.tuples(*map(near, value)).map(list)
    return st.just(value)


def one_line_or_ok(code: int, err: str) -> None:
    """Exit 0, or 2 with one line ``error: ...``: never a traceback, never another exit code."""
    event(f"exit {code}")  # pytest --hypothesis-show-statistics: how many cases passed, how many were refused
    assert code in (0, 2), err
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), err


def _set(data: dict, path: str, value: object) -> None:
    *parents, leaf = path.split(".")
    node = data
    for part in parents:
        child = node.get(part)
        node[part] = child = child if isinstance(child, dict) else {}
        node = child
    node[leaf] = value


def _delete(data: dict, path: str) -> None:
    *parents, leaf = path.split(".")
    node = data
    for part in parents:
        node = node.get(part) if isinstance(node, dict) else None
    if isinstance(node, dict):
        node.pop(leaf, None)


@fuzz(200)
@given(data=st.data())
def test_mutated_recipes_pass_or_are_refused_in_one_line(files: dict[str, str], tmp_path_factory, data) -> None:
    recipe = json.loads(json.dumps(BASES[data.draw(st.sampled_from(sorted(BASES)))]))
    for _ in range(data.draw(st.sampled_from([1, 1, 2, 3]))):
        operation = data.draw(st.sampled_from(["set", "set", "delete", "unknown"]))
        path = data.draw(st.sampled_from(KEYS))
        if operation == "set" and path in DEFAULTS and data.draw(st.booleans()):
            _set(recipe, path, data.draw(near(DEFAULTS[path])))
        elif operation == "set":
            _set(recipe, path, data.draw(values(files)))
        elif operation == "delete":
            _delete(recipe, path)
        else:
            _set(recipe, f"{path.rpartition('.')[0]}.bogus_key".lstrip("."), 1)
    path = tmp_path_factory.getbasetemp() / "fuzzed.yaml"
    path.write_text(yaml.safe_dump(recipe))
    code, out, err = evoplan_main("recipe", "check", str(path))
    one_line_or_ok(code, err)
    if code == 0:  # a recipe that passes holds only finite numbers
        json.dumps(yaml.safe_load(path.read_text()), allow_nan=False)


@fuzz(200)
@given(data=st.data())
def test_set_values_pass_or_are_refused_in_one_line(files: dict[str, str], data) -> None:
    keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(["", ".", "a..b", "train.", "seed.x", "=", "plant.fmu"]))
    texts = st.one_of(YAML_TEXT, values(files).map(json.dumps))
    plausible = st.sampled_from(sorted(DEFAULTS)).flatmap(lambda k: near(DEFAULTS[k]).map(lambda v: (k, json.dumps(v))))
    overrides = data.draw(st.lists(st.one_of(st.tuples(keys, texts), plausible), min_size=1, max_size=3))
    args = [arg for key, text in overrides for arg in ("--set", f"{key}={text}")]
    code, _, err = evoplan_main("recipe", "check", data.draw(st.sampled_from(sorted(BASES))), *args)
    one_line_or_ok(code, err)


@fuzz(200)
@given(data=st.data())
def test_plant_wrench_arguments_pass_or_are_refused_in_one_line(files: dict[str, str], data) -> None:
    robot = data.draw(
        st.sampled_from(["ur5", "ur5", "rv7fl", files["meshless.yaml"], files["folder"], files["missing"]])
    )
    number = st.one_of(st.floats(-3.0, 3.0).map(repr), st.floats(-3.0, 3.0).map(repr), NUMBER_TEXT)
    joints = st.one_of(st.lists(number, min_size=6, max_size=6), st.lists(number, max_size=8)).map(",".join)
    mass = st.one_of(st.floats(0.0, 5.0).map(repr), NUMBER_TEXT)
    args = ["plant", "wrench", robot, "--mass", data.draw(mass), "--q", data.draw(joints), "--json"]
    for option in ("--v", "--a"):
        if data.draw(st.booleans()):
            args += [option, data.draw(joints)]
    if data.draw(st.booleans()):
        offsets = st.one_of(st.floats(-0.03, 0.03).map(repr), NUMBER_TEXT)
        args += ["--com", data.draw(st.lists(offsets, min_size=2, max_size=4).map(",".join))]
    code, out, err = evoplan_main(*args)
    one_line_or_ok(code, err)
    if code == 0:  # every printed number is finite
        json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in the wrench of {args}"))


@fuzz(100)
@given(data=st.data())
def test_cheap_commands_on_every_kind_of_file_pass_or_are_refused_in_one_line(files: dict[str, str], data) -> None:
    target = data.draw(st.one_of(st.sampled_from(sorted(files.values())), ARGV_TEXT))
    command = data.draw(st.sampled_from(["plant info", "recipe keys", "recipe check", "report", "export", "fmu info"]))
    args = [*command.split(), target]
    if command == "export":
        args += ["--rate", data.draw(NUMBER_TEXT), "--out", data.draw(st.sampled_from(sorted(files.values())))]
    code, _, err = evoplan_main(*args)
    one_line_or_ok(code, err)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["recipe", "check", "quickstart", "--set", "train.lr=.inf"], "train.lr: must be a finite number, got inf"),
        (["plant", "wrench", "ur5", "--mass", "nan", "--q", "0,0,0,0,0,0"], "--mass: must be a finite number"),
        (["simulate", "quickstart", "--method", "original", "--seed", "-5"], "'--seed': -5 is not in the range"),
        (["plan", str(REPO / "recipes")], "recipes: is a directory"),
        (["recipe", "keys", "trian"], "no recipe key 'trian'"),
    ],
)
def test_the_console_script_prints_one_line_and_no_traceback(args: list[str], fragment: str) -> None:
    import subprocess

    script = shutil.which("evoplan")
    command = [script] if script else [sys.executable, "-m", "evoplan_cli.cli"]
    proc = subprocess.run([*command, *args], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and fragment in lines[0], proc.stderr
