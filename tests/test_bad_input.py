"""Bad input is refused before any work, in one line naming the field or file (issue 15, items 7-9).

Each case here was a traceback, a silently wrong run, or an error after minutes of work, before the
checks of :mod:`evoplan_cli.inputs` and :mod:`evoplan_cli.commands.preflight`. The commands run in this
interpreter (``evoplan_main``) through the console entry point, so a traceback fails the test.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
import yaml
from evoplan_run import evoplan_main

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import check_output_folder, preflight
from evoplan_cli.depalletize.registry import load_registry
from evoplan_cli.errors import InputError
from evoplan_cli.inputs import MAX_INPUT_BYTES, SEED_MAX, Ordered, read_yaml
from evoplan_cli.plant.config import load_payload_config, load_plant_config
from evoplan_cli.recipe import load_recipe
from evoplan_cli.sweep.grid import MAX_RUNS, expand, parse_grid, parse_seeds

REPO = Path(__file__).resolve().parent.parent
QUICKSTART = str(REPO / "recipes" / "quickstart.yaml")
Q_HOME = "0,-1.5708,1.5708,-1.5708,-1.5708,0"


def assert_override_refused(override: str, message: str) -> None:
    with pytest.raises(InputError) as info:
        load_recipe(QUICKSTART, [override])
    assert message in str(info.value)


def refused(code: int, err: str, *fragments: str) -> bool:
    """Exit 2 with one line ``error: ...`` that holds every fragment."""
    lines = err.strip().splitlines()
    return code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and all(f in lines[0] for f in fragments)


@pytest.fixture(scope="module")
def meshless_plant(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The UR5 plant with its URDF copied away from its meshes: the plant file and URDF load, the meshes do not."""
    folder = tmp_path_factory.mktemp("meshless")
    config = load_plant_config("ur5")
    shutil.copy(config.urdf_path(), folder / "ur5.urdf")
    data = yaml.safe_load((REPO / "plants" / "ur5.yaml").read_text())
    data.update(urdf={"file": "ur5.urdf"}, payload=str(REPO / "plants" / "payload.yaml"))
    (folder / "plant.yaml").write_text(yaml.safe_dump(data))
    return folder / "plant.yaml"


# --- item 8: non-finite and absurd numbers ------------------------------------------------------


@pytest.mark.parametrize(
    "command, override, key",
    [
        ("train", "train.lr=.inf", "train.lr: must be a finite number, got inf"),  # trained a NaN model
        ("train", "train.updates_per_episode=.inf", "train.updates_per_episode: must be a finite number"),  # overflow
        ("train", "train.episodes=true", "train.episodes: must be an integer, got true"),  # was 1 episode
        ("train", "limits.violation_n=true", "limits.violation_n: must be a number, got true"),
        ("plan", "planning.joint_lower_rad=[.nan, -3, -3, -3, -3, -3]", "planning.joint_lower_rad.0: must be a finite"),
        ("plan", "scene.obstacle_height_m=[0.0, .inf]", "scene.obstacle_height_m.1: must be a finite number"),
        ("plan", "seed=-1", "seed"),
        ("plan", f"seed={SEED_MAX + 1}", "seed"),
        ("train", "train.mass_range_kg=[0.0, 50.0]", "train.mass_range_kg: must be within the payload's mass range"),
        ("train", "train.com_offset_max_m=[0.2, 0.0, 0.0]", "train.com_offset_max_m: must lie inside the object"),
    ],
)
def test_non_finite_boolean_and_unphysical_settings_are_refused(tmp_path, command, override, key) -> None:
    code, _, err = evoplan_main(command, QUICKSTART, "--set", override, "--out", str(tmp_path / "out"))
    assert refused(code, err, "quickstart.yaml", key), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--mass", "nan", "--q", Q_HOME], "--mass: must be a finite number, got nan"),  # a C++ traceback
        (["--mass", "inf", "--q", Q_HOME], "--mass: must be a finite number, got inf"),
        (["--mass", "50", "--q", Q_HOME], "--mass: must be within the payload's mass range 0-5 kg"),
        (["--mass", "1", "--q", "nan,0,0,0,0,0"], "--q: every value must be a finite number"),  # printed NaN torques
        (["--mass", "1", "--q", Q_HOME, "--a", "0,0,0,inf,0,0"], "--a: every value must be a finite number"),
        (["--mass", "1", "--q", Q_HOME, "--com", "nan,0,0"], "--com: every value must be a finite number"),
        (["--mass", "1", "--q", Q_HOME, "--com", "0.1,0,0"], "--com: must lie inside the object"),
        (["--mass", "1", "--q", "7,0,0,0,0,0"], "--q: shoulder_pan_joint must be within"),
        (["--mass", "1", "--q", Q_HOME, "--v", "10,0,0,0,0,0"], "--v: shoulder_pan_joint must be within"),
        (["--mass", "abc", "--q", Q_HOME], "--mass: expected a number, got 'abc'"),
    ],
)
def test_plant_wrench_refuses_non_finite_and_impossible_states(args, fragment) -> None:
    code, out, err = evoplan_main("plant", "wrench", "ur5", *args)
    assert refused(code, err, fragment), err
    assert "nan" not in out.lower()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--mass", "nan"], "--mass: must be a finite number, got nan"),  # a C++ "inertia should be symmetric"
        (["--mass", "50"], "--mass: must be within the payload's mass range"),
        (["--seed", "-5"], "'--seed': -5 is not in the range"),  # a numpy traceback
    ],
)
def test_simulate_refuses_bad_numbers(tmp_path, args, fragment) -> None:
    code, _, err = evoplan_main("simulate", QUICKSTART, "--method", "original", *args, "--out", str(tmp_path / "o"))
    assert refused(code, err, fragment), err
    assert not (tmp_path / "o").exists()


def test_plant_files_refuse_non_finite_numbers(tmp_path) -> None:
    data = yaml.safe_load((REPO / "plants" / "ur5.yaml").read_text())
    data["limits"]["velocity"][2] = math.nan  # was accepted: min([.., nan, ..]) <= 0 is False
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    code, _, err = evoplan_main("plant", "info", str(path))
    assert refused(code, err, "robot.yaml: limits.velocity.2: must be a finite number, got nan"), err
    data = yaml.safe_load((REPO / "plants" / "payload.yaml").read_text())
    data["strut"]["mass_kg"] = math.inf
    (tmp_path / "payload.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=r"payload.yaml: strut.mass_kg: must be a finite number, got inf"):
        load_payload_config(tmp_path / "payload.yaml")


@pytest.mark.parametrize(
    "objects, fragment",
    [
        ("[{name: a, mass_kg: .nan, acceleration_override: 0.5}]", "objects.0.mass_kg: must be a finite number"),
        (
            "[{name: a, mass_kg: 1.0, com_offset_m: [.nan, 0, 0], acceleration_override: 0.5}]",
            "objects.0.com_offset_m.0: must be a finite number",
        ),
        ("[{name: a, mass_kg: 1.0, acceleration_override: true}]", "objects.0.acceleration_override: must be a number"),
    ],
)
def test_registries_refuse_non_finite_numbers(tmp_path, objects, fragment) -> None:
    path = tmp_path / "registry.yaml"
    path.write_text(f"objects: {objects}\n")
    with pytest.raises(InputError, match=rf"registry.yaml: {fragment}"):
        load_registry(path)


def test_registered_masses_lie_in_the_payload_definition(tmp_path) -> None:
    path = tmp_path / "registry.yaml"
    objects = [
        {"name": name, "mass_kg": mass, "acceleration_override": 0.5} for name, mass in [("a", 1.0), ("b", 12.0)]
    ]
    path.write_text(yaml.safe_dump({"objects": objects}))
    with pytest.raises(InputError, match=r"registry.yaml: objects.1.mass_kg: must be within the payload's mass range"):
        preflight(Cell.from_recipe(load_recipe(QUICKSTART)), registry_file=path)


def test_sweep_seeds_are_bounded() -> None:
    assert parse_seeds("0-2,7") == [0, 1, 2, 7]
    for text in ["0-100000000000", f"0-{MAX_RUNS}", f"{SEED_MAX}-{SEED_MAX + 1}", "5-3", "-1"]:
        with pytest.raises(InputError, match="--seeds"):
            parse_seeds(text)  # the first was a list of 10^11 seeds
    with pytest.raises(InputError, match=f"more than {MAX_RUNS} runs"):
        expand(parse_seeds("0-99"), parse_grid(["train.lr=" + ",".join(["0.001"] * 200)]))


# --- item 9: every remaining traceback is one line ----------------------------------------------


def test_unusable_recipe_files_are_one_line(tmp_path) -> None:
    binary = tmp_path / "latin1.yaml"
    binary.write_bytes("robot: ur5\n# caf\xe9\n".encode("latin-1"))  # a UnicodeDecodeError traceback
    large = tmp_path / "large.yaml"
    large.write_text("seed: 0\n" + "#" * (5 * 1024 * 1024) + "\n")  # 5 MB: read whole
    nested = tmp_path / "nested.yaml"
    nested.write_text("seed: " + "[" * 5000 + "]" * 5000 + "\n")  # a RecursionError traceback
    folder = tmp_path / "recipe.yaml"
    folder.mkdir()  # was "no such file"
    for path, fragment in [
        (binary, "not UTF-8 text"),
        (large, f"larger than {MAX_INPUT_BYTES // 1024} kB"),
        (nested, "nested too deeply"),
        (folder, "is a directory"),
    ]:
        code, _, err = evoplan_main("plan", str(path), "--out", str(tmp_path / "out"))
        assert refused(code, err, str(path), fragment), err
    registry = tmp_path / "registry.yaml"
    registry.write_bytes(b"objects:\n  - {name: \xff\xfe, mass_kg: 1.0, acceleration_override: 0.5}\n")
    with pytest.raises(InputError, match="registry.yaml: not UTF-8 text"):
        load_registry(registry)


def test_an_unreadable_recipe_is_one_line(tmp_path, monkeypatch) -> None:
    path = tmp_path / "secret.yaml"
    path.write_text("seed: 0\n")
    real_open = Path.open

    def denied(self: Path, *args, **kwargs):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))  # what chmod 000 gives a non-root user
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", denied)
    code, _, err = evoplan_main("plan", str(path))
    assert refused(code, err, "secret.yaml: cannot be read (Permission denied)"), err


# --- item 7: the whole recipe and every argument, before the first stage ------------------------


def test_a_missing_mesh_is_refused_before_planning(meshless_plant: Path, tmp_path) -> None:
    code, _, err = evoplan_main("plan", QUICKSTART, "--set", f"robot={meshless_plant}", "--out", str(tmp_path / "o"))
    assert refused(code, err, "plant.yaml: urdf: Mesh", "could not be found"), err  # a pinocchio traceback
    assert not (tmp_path / "o").exists()
    code, _, err = evoplan_main("plant", "info", str(meshless_plant))  # exited 0
    assert refused(code, err, "plant.yaml: urdf: Mesh"), err


def test_an_unreachable_evaluation_path_is_refused_before_simulating(tmp_path) -> None:
    code, _, err = evoplan_main(
        "simulate", QUICKSTART, "--method", "original", "--set", "evaluation_path.height_m=5", "--out", str(tmp_path)
    )
    assert refused(code, err, "quickstart.yaml: evaluation_path: target"), err  # an IKError traceback


def test_a_missing_fmu_is_refused_before_the_pool_is_planned(tmp_path) -> None:
    out = tmp_path / "run"
    code, _, err = evoplan_main(
        "train", QUICKSTART, "--set", "plant.kind=fmu", "--set", f"plant.fmu={tmp_path / 'none.fmu'}", "--out", str(out)
    )
    assert refused(code, err, "quickstart.yaml: plant: ", "none.fmu: no such file"), err
    assert not out.exists()


def test_a_missing_shift_plant_fmu_is_refused_before_the_shift(tmp_path) -> None:
    out, fmu = tmp_path / "shift", tmp_path / "none.fmu"
    sets = ["--set", "depalletize.plant.kind=fmu", "--set", f"depalletize.plant.fmu={fmu}"]
    args = ["--registry", str(REPO / "recipes" / "registry.yaml"), "--model", str(tmp_path), "--out", str(out)]
    code, _, err = evoplan_main("depalletize", QUICKSTART, *sets, *args)
    assert refused(code, err, "quickstart.yaml: depalletize.plant: ", "none.fmu: no such file"), err
    assert not out.exists()


@pytest.mark.parametrize("command", ["plan", "simulate"])
def test_an_unwritable_or_file_out_is_refused_before_work(tmp_path, command) -> None:
    method = ["--method", "original"] if command == "simulate" else []
    code, _, err = evoplan_main(command, QUICKSTART, *method, "--out", "/proc/1/evoplan-out")  # planned, then failed
    assert refused(code, err, "--out: /proc/1/evoplan-out: cannot write in /proc/1"), err
    target = tmp_path / "results"
    target.write_text("keep me\n")
    code, _, err = evoplan_main(command, QUICKSTART, *method, "--out", str(target))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "results" in err and "is a file" in err, err
    assert target.read_text() == "keep me\n"


def test_output_folders_are_checked_without_leaving_anything(tmp_path) -> None:
    check_output_folder(tmp_path / "a" / "b")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "file").write_text("x")
    for path, fragment in [
        (tmp_path / "file", "is a file, not a folder"),
        (tmp_path / "file" / "sub", "is a file, not a folder"),
        (Path("/proc/1/x"), "cannot write in /proc/1"),
    ]:
        with pytest.raises(InputError, match=fragment):
            check_output_folder(path)
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    with pytest.raises(InputError, match="broken symbolic link"):
        check_output_folder(tmp_path / "link" / "run")


def test_every_sweep_setting_is_checked_before_the_first_run(tiny_recipe: Path, tmp_path) -> None:
    out = tmp_path / "sweep"
    code, _, err = evoplan_main(
        "sweep", str(tiny_recipe), "--seeds", "0", "--set", "train.lr=0.001,-1", "--out", str(out)
    )
    assert refused(code, err, "train.lr"), err  # was: the first run trained, the second failed, exit 0
    assert not (out / "runs").exists()
    code, _, err = evoplan_main(
        "sweep", str(tiny_recipe), "--seeds", "0", "--set", "robot=ur5,nowhere.yaml", "--out", str(out)
    )
    assert refused(code, err, "nowhere.yaml"), err


# --- the range type -----------------------------------------------------------------------------


def test_one_range_type_checks_order_minimum_and_strictness(tmp_path) -> None:
    rule = Ordered("kg", strict=True)
    assert rule.check((0.0, 1.0)) == (0.0, 1.0)
    for bad in [(1.0, 0.5), (-0.1, 1.0), (2.0, 2.0)]:
        with pytest.raises(ValueError, match=r"must satisfy 0 <= low < high \(kg\)"):
            rule.check(bad)
    assert Ordered("m", minimum=None).check((-1.0, -1.0)) == (-1.0, -1.0)
    for override, key in [
        ("scene.obstacle_height_m=[0.8, 0.2]", "scene.obstacle_height_m: must satisfy 0 <= low <= high (m)"),
        ("train.mass_range_kg=[-1, 2]", "train.mass_range_kg: must satisfy 0 <= low <= high (kg)"),
        ("depalletize.unknown_mass_range_kg=[3, 2]", "depalletize.unknown_mass_range_kg: must satisfy"),
        ("eval.mass_range_kg=[2, 2]", "eval.mass_range_kg: must satisfy 0 <= low < high (kg), got [2, 2]"),
    ]:
        assert_override_refused(override, key)
    payload = yaml.safe_load((REPO / "plants" / "payload.yaml").read_text()) | {"mass_range_kg": [5, 1]}
    (tmp_path / "payload.yaml").write_text(yaml.safe_dump(payload))
    with pytest.raises(InputError, match=r"mass_range_kg: must satisfy 0 <= low <= high \(kg\), got \[5, 1\]"):
        load_payload_config(tmp_path / "payload.yaml")


def test_read_yaml_names_the_file(tmp_path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_yaml(tmp_path / "none.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(InputError, match="list.yaml: expected a YAML mapping"):
        read_yaml(tmp_path / "list.yaml")


def test_numbers_yaml_reads_as_strings_still_count_but_booleans_do_not() -> None:
    recipe = load_recipe(QUICKSTART, ["train.lr=3e-4", "train.episodes=2.0", "seed=7"])  # YAML 1.1: 3e-4 is a string
    assert (recipe.train.lr, recipe.train.episodes, recipe.seed) == (3e-4, 2, 7)
    for override, message in [
        ("train.lr=1e999", "train.lr: must be a finite number, got '1e999'"),
        ("train.episodes=2.5", "train.episodes: must be an integer, got 2.5"),
        ("seed=false", "seed: must be an integer, got false"),
    ]:
        assert_override_refused(override, message)
