"""The `evoplan` command line: parses the options and calls :mod:`evoplan_cli.commands`; no physics here.

Exit codes (DESIGN.md): 0 success, 2 bad usage or bad input (one line naming the field or file),
1 runtime failure.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import click

from evoplan_cli import __version__
from evoplan_cli.errors import InputError, RunFailure
from evoplan_cli.inputs import SEED_MAX
from evoplan_cli.processes import Interrupted, signals_raise


def _floats(text: str | None, name: str) -> list[float] | None:
    """Parse ``"0.1,0.2,..."`` into finite floats (None stays None)."""
    if text is None:
        return None
    try:
        values = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise InputError(f"--{name}: expected comma-separated numbers, got '{text}'") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"--{name}: every value must be a finite number, got '{text}'")
    return values


class Finite(click.ParamType):
    """A finite number (``nan``, ``inf`` refused), optionally ``> 0``: one line naming the option."""

    name = "number"

    def __init__(self, positive: bool = False) -> None:
        self.positive = positive

    def convert(self, value: object, param: click.Parameter | None, ctx: click.Context | None) -> float:
        option = param.opts[0] if param is not None else "value"
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise InputError(f"{option}: expected a number, got '{value}'") from None
        if not math.isfinite(number) or (self.positive and number <= 0):
            raise InputError(f"{option}: must be a finite number{' > 0' if self.positive else ''}, got {value}")
        return number


SEED = click.IntRange(0, SEED_MAX)
RECIPE_OVERRIDES = click.option(
    "--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable)."
)


def _emit(output: tuple[dict, str], as_json: bool) -> None:
    """Print a command's output: its JSON payload with ``--json``, else its text."""
    payload, text = output
    click.echo(json.dumps(payload, indent=2) if as_json else text)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="evoplan")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars or per-stage summary lines on stderr.")
def cli(quiet: bool) -> None:
    """evoplan: learn per-waypoint acceleration reductions that keep an unknown payload's strut force
    under a limit while the transfer stays fast (batch experiments, Parquet datasets)."""
    from evoplan_cli.progress import set_quiet

    set_quiet(quiet)


@cli.group()
def plant() -> None:
    """Inspect robot plants (Pinocchio models with the payload at the flange)."""


@plant.command("info")
@click.argument("robot")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plant_info_cmd(robot: str, as_json: bool) -> None:
    """Joints, limits, frames, payload and reach of ROBOT (ur5, rv7fl or a plant YAML)."""
    from evoplan_cli.commands import plant as command

    _emit(command.info(robot), as_json)


@plant.command("wrench")
@click.argument("robot")
@click.option("--mass", type=Finite(), required=True, help="Object mass, kg.")
@click.option("--com", default="0,0,0", show_default=True, help="Centre-of-mass offset x,y,z in m (sensor frame).")
@click.option("--q", "q_text", required=True, help="Joint angles, rad, comma-separated.")
@click.option("--v", "v_text", default=None, help="Joint velocities, rad/s (default 0).")
@click.option("--a", "a_text", default=None, help="Joint accelerations, rad/s^2 (default 0).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plant_wrench_cmd(
    robot: str, mass: float, com: str, q_text: str, v_text: str | None, a_text: str | None, as_json: bool
) -> None:
    """Strut wrench (sensor frame), sensor features and joint torques at one joint state."""
    from evoplan_cli.commands import plant as command

    q, v, a = _floats(q_text, "q"), _floats(v_text or None, "v"), _floats(a_text or None, "a")
    _emit(command.wrench(robot, mass, _floats(com, "com"), q, v, a), as_json)


@cli.command("plan")
@click.argument("recipe")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Output folder (default datasets/plan-<recipe stem>).",
)
@click.option("--seed", type=SEED, default=None, help="Override the recipe's seed.")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a recipe value, e.g. --set planning.queries=8 (value parsed as YAML); repeatable.",
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable summary.")
def plan_cmd(recipe: str, out: Path | None, seed: int | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Plan RECIPE's pool of pallet -> conveyor transfers (RRT, dense check, time parameterization).

    Writes plans.parquet (one row per query, failed ones with a reason), trajectories.parquet (the
    original waypoints t, q, qd, qdd) and meta/info.json.
    """
    from evoplan_cli.commands import plan as command

    _emit(command.run(recipe, [*overrides, *([f"seed={seed}"] if seed is not None else [])], out), as_json)


@cli.command("simulate")
@click.argument("recipe")
@click.option(
    "--method", required=True, help="original, speed-adjust, speed-adjust-worst-case, oracle, identify-oracle."
)
@click.option("--mass", "masses", type=Finite(), multiple=True, help="Object mass, kg (repeatable; default 4.89).")
@click.option(
    "--path",
    "path_kind",
    type=click.Choice(["meander", "rrt"]),
    default="meander",
    show_default=True,
    help="The recipe's evaluation meander, or one RRT transfer planned with --seed.",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="RRT query and sensor-noise seed.")
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Output folder (default datasets/simulate-<method>)."
)
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def simulate_cmd(
    recipe: str,
    method: str,
    masses: tuple[float, ...],
    path_kind: str,
    seed: int,
    out: Path | None,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Execute one method at 1 kHz on the evaluation path; writes episodes.parquet and ticks.parquet."""
    from evoplan_cli.commands import simulate as command

    _emit(command.run(recipe, list(overrides), method, list(masses), path_kind, seed, out), as_json)


@cli.command("train")
@click.argument("recipe")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Run folder (default runs/<recipe stem>).",
)
@click.option("--resume", is_flag=True, help="Continue from the run folder's last checkpoint.")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a recipe value, e.g. --set train.lr=3e-4 (value parsed as YAML); repeatable.",
)
@click.option("--quiet", is_flag=True, help="No progress line (it is shown only on a terminal anyway).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable summary.")
def train_cmd(
    recipe: str, out: Path | None, resume: bool, overrides: tuple[str, ...], quiet: bool, as_json: bool
) -> None:
    """Train RECIPE's LSTM-Q policy on simulated RRT transfers (paper III-B, III-D).

    Writes model.pt, checkpoints/, train_log.parquet, steps.parquet, meta/info.json and the cached
    transfer pool (pools/) into the run folder.
    """
    from evoplan_cli.commands import train as command

    _emit(command.run(recipe, list(overrides), out, resume, quiet), as_json)


@cli.command("eval")
@click.argument("recipe")
@click.option(
    "--model",
    "models",
    required=True,
    multiple=True,
    metavar="RUN | NAME=RUN",
    help="Run folder of `evoplan train` (any train.algorithm), evaluated as 'proposed'; NAME=RUN (repeatable) "
    "evaluates another model beside it as the method NAME.",
)
@click.option(
    "--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="Output folder (default MODEL/eval)."
)
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Print summary.json.")
def eval_cmd(recipe: str, models: tuple[str, ...], out: Path | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Evaluate on the meander (paper IV): original, proposed, speed-adjust (per mass and worst case), oracle,
    identify-oracle on the same trials; writes episodes.parquet, ticks.parquet and summary.json. With
    eval.weights in the recipe: the weights study on the training and evaluation plants (paper V),
    transfer_study.json instead of summary.json."""
    from evoplan_cli.commands import eval as command

    _emit(command.run(recipe, list(overrides), models, out), as_json)


@cli.command("report")
@click.argument("run_dir", type=click.Path(path_type=Path))
def report_cmd(run_dir: Path) -> None:
    """Write RUN_DIR/report.md (claims, tables, figures) from the evaluation in RUN_DIR/eval or RUN_DIR."""
    from evoplan_cli.commands import report as command

    _emit(command.run(run_dir), as_json=False)


@cli.command("compare")
@click.argument("run_a", type=click.Path(path_type=Path))
@click.argument("run_b", type=click.Path(path_type=Path))
@click.option(
    "--tolerance",
    "tolerances",
    multiple=True,
    metavar="METRIC=VALUE",
    help="Allowed worsening: time (relative, default 0.02), violations and drops (runs, default 0). Repeatable.",
)
@click.option(
    "--fail-on",
    "fail_on",
    multiple=True,
    type=click.Choice(["time", "violations", "drops", "claims"]),
    help="Metrics whose regression fails the command (repeatable; default all).",
)
@click.option("--markdown", type=click.Path(path_type=Path), default=None, help="Also write a Markdown summary.")
@click.option("--junit", type=click.Path(path_type=Path), default=None, help="Also write a JUnit XML summary.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def compare_cmd(
    run_a: Path,
    run_b: Path,
    tolerances: tuple[str, ...],
    fail_on: tuple[str, ...],
    markdown: Path | None,
    junit: Path | None,
    as_json: bool,
) -> None:
    """Compare the evaluation of RUN_B with RUN_A per path, method and mass bin; exit 1 if RUN_B regressed."""
    from evoplan_cli.commands import compare as command

    payload, text = command.run(run_a, run_b, list(tolerances), list(fail_on), markdown, junit)
    _emit((payload, text), as_json)
    if payload["regressions"]:
        raise RunFailure(f"{payload['regressions']} regression(s) of {run_b} against {run_a}")


@cli.command("run")
@click.argument("recipe")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Run folder (default runs/<recipe stem>).",
)
@RECIPE_OVERRIDES
def run_cmd(recipe: str, out: Path | None, overrides: tuple[str, ...]) -> None:
    """Plan, train, evaluate and report RECIPE in one run folder: the main job."""
    from evoplan_cli.commands import run as command

    command.run(recipe, list(overrides), out, echo=click.echo)


@cli.command("export")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["ros", "rosbag2", "lerobot"]),
    default="ros",
    show_default=True,
    help="ros: trajectory_msgs/JointTrajectory, one YAML/JSON message per episode; rosbag2: one ROS 2 bag "
    "(JointTrajectory per episode, JointState and strut WrenchStamped at 1 kHz); lerobot: LeRobot v3.0 "
    "datasets steps/ (a training run's decisions) and ticks/ (the executed 1 kHz ticks).",
)
@click.option("--encoding", type=click.Choice(["yaml", "json"]), default="yaml", show_default=True)
@click.option(
    "--storage",
    type=click.Choice(["mcap", "sqlite3"]),
    default="mcap",
    show_default=True,
    help="Bag storage (rosbag2 only).",
)
@click.option(
    "--rate",
    "rate_hz",
    type=Finite(positive=True),
    default=100.0,
    show_default=True,
    help="Points per second of motion in the JointTrajectory messages.",
)
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Output folder (default RUN_DIR/export-FORMAT)."
)
def export_cmd(run_dir: Path, fmt: str, encoding: str, storage: str, rate_hz: float, out: Path | None) -> None:
    """Write the executed trajectories of RUN_DIR (a simulate or eval output, or a run folder) for ROS / MoveIt
    replay, or its learning steps and executed ticks as LeRobot datasets."""
    from evoplan_cli.commands import export as command

    _emit(command.run(run_dir, fmt, encoding, rate_hz, out, storage), as_json=False)


@cli.command("view")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--episode", type=click.IntRange(min=0), default=None, help="The episode_index to show.")
@click.option("--method", default=None, help="Show an episode of this method (with --mass: the nearest mass).")
@click.option("--mass", type=Finite(), default=None, help="With --method: the episode whose mass is nearest, kg.")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The .rrd to write (default <dataset folder>/view/episode-N.rrd).",
)
@click.option("--spawn", is_flag=True, help="Open the recording in the Rerun viewer when one is installed.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def view_cmd(
    run_dir: Path,
    episode: int | None,
    method: str | None,
    mass: float | None,
    out: Path | None,
    spawn: bool,
    as_json: bool,
) -> None:
    """A Rerun recording of one executed episode of RUN_DIR (a simulate or eval output, or a run folder):
    the arm (URDF meshes), strut, object and cell animated on the episode's timeline, the strut force F_x,
    F_y with the violation and drop lines, the action chosen at each waypoint, the drop."""
    if episode is not None and (method is not None or mass is not None):
        raise InputError("--episode: give either --episode or --method/--mass, not both")
    from evoplan_cli.commands import view as command

    _emit(command.run(run_dir, episode, method, mass, out, spawn), as_json)


@cli.command("depalletize")
@click.argument("recipe")
@click.option(
    "--registry",
    "registry_file",
    required=True,
    type=click.Path(path_type=Path),
    help="Registered objects with their tuned acceleration overrides (YAML, `evoplan registry tune`).",
)
@click.option(
    "--model", "model_dir", required=True, type=click.Path(path_type=Path), help="Run folder of `evoplan train`."
)
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Output folder (default MODEL/depalletize).")
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def depalletize_cmd(
    recipe: str, registry_file: Path, model_dir: Path, out: Path | None, overrides: tuple[str, ...], as_json: bool
) -> None:
    """A shift of picks from a mixed pallet: registered objects at their tuned speed, unknown ones with
    the learned policy; compared with every object at the worst-case manual speed and with the oracle."""
    from evoplan_cli.commands import depalletize as command

    _emit(command.run(recipe, list(overrides), registry_file, model_dir, out), as_json)


@cli.group()
def registry() -> None:
    """The object registry of a depalletizing cell."""


@registry.command("tune")
@click.argument("recipe")
@click.option(
    "--registry",
    "registry_file",
    required=True,
    type=click.Path(path_type=Path),
    help="Registered objects (YAML) whose acceleration overrides are tuned.",
)
@click.option(
    "--model",
    "model_dir",
    type=click.Path(path_type=Path),
    default=None,
    help="Run folder whose transfer pools the shift avoids, as `evoplan depalletize --model` (default: none).",
)
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Registry file to write (default REGISTRY.tuned.yaml)."
)
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def registry_tune_cmd(
    recipe: str,
    registry_file: Path,
    model_dir: Path | None,
    out: Path | None,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Tune each registered object's acceleration override on the cell's own shift transfers (held-out RRT
    paths): the slowest override any of them needs, so that the registered objects never violate on the shift."""
    from evoplan_cli.commands import registry as command

    _emit(command.run(recipe, list(overrides), registry_file, model_dir, out), as_json)


@cli.command("sweep")
@click.argument("recipe")
@click.option("--seeds", required=True, help="Seeds, e.g. 0-4 or 0,2,7.")
@click.option("--set", "grid", multiple=True, metavar="KEY=V1,V2", help="A swept setting (repeatable).")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--address", default=None, help="Ray cluster to join (default: start a local one).")
@click.option(
    "--workers",
    type=click.IntRange(min=0),
    default=0,
    help="Runs at once (0: as many as the cores allow, each with the cores it uses).",
)
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Sweep folder (default runs/sweep-<recipe stem>)."
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def sweep_cmd(
    recipe: str,
    seeds: str,
    grid: tuple[str, ...],
    executor: str,
    address: str | None,
    workers: int,
    out: Path | None,
    as_json: bool,
) -> None:
    """Train and evaluate every combination of seeds and settings; merge the results into one dataset."""
    from evoplan_cli.commands import sweep as command

    _emit(command.run(recipe, seeds, list(grid), executor, address, workers, out), as_json)


@cli.group("suite")
def suite_group() -> None:
    """The frozen benchmark suite: build it once, score any policy on it."""


@suite_group.command("build")
@click.argument("recipe")
@click.option("--transfers", type=click.IntRange(min=1), required=True, help="RRT transfers (held-out stream).")
@click.option("--masses", type=click.IntRange(min=1), required=True, help="Masses per transfer (stratified).")
@click.option("--seed", type=SEED, default=None, help="Seed of the transfers and cases (default: the recipe's).")
@click.option(
    "--com-fraction",
    type=Finite(),
    default=0.5,
    show_default=True,
    help="Centre-of-mass offsets drawn within this fraction of the object's radius and half height.",
)
@click.option("--workers", type=click.IntRange(min=0), default=0, help="Processes for the limits (0: one per core).")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Suite folder (default datasets/suite-<recipe stem>-<N>x<M>).",
)
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Print suite.json.")
def suite_build_cmd(
    recipe: str,
    transfers: int,
    masses: int,
    seed: int | None,
    com_fraction: float,
    workers: int,
    out: Path | None,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Freeze a suite: TRANSFERS RRT transfers x MASSES masses of RECIPE, each case with its limit time
    (oracle; oracle-compliant on the FMU); Parquet, suite.json and a manifest."""
    from evoplan_cli.commands import suite as command

    _emit(command.build(recipe, list(overrides), transfers, masses, seed, com_fraction, workers, out), as_json)


@suite_group.command("score")
@click.argument("suite", type=click.Path(path_type=Path))
@click.option("--model", type=click.Path(path_type=Path), default=None, help="Run folder of `evoplan train`.")
@click.option("--policy", default=None, metavar="MODULE:CALLABLE", help="An external policy (Gymnasium API).")
@click.option("--method", default=None, help="A built-in method (original, speed-adjust, oracle, ...).")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(min=0), default=0, help="Processes or Ray cores (0: one per core).")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Score folder (default SUITE/scores/<kind>-<name>).",
)
@click.option("--json", "as_json", is_flag=True, help="Print score.json.")
def suite_score_cmd(
    suite: Path,
    model: Path | None,
    policy: str | None,
    method: str | None,
    executor: str,
    workers: int,
    out: Path | None,
    as_json: bool,
) -> None:
    """Score one policy on every case of SUITE: score.json (time over the limit, per mass bin, violating
    runs and drops with 95 % Wilson intervals, episodes/s) and cases.parquet."""
    from evoplan_cli.commands import suite as command

    _emit(command.score(suite, model, policy, method, executor, workers, out), as_json)


@cli.group("recipe")
def recipe_group() -> None:
    """The recipe schema, and a recipe checked without running it."""


@recipe_group.command("keys")
@click.argument("section", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def recipe_keys_cmd(section: str | None, as_json: bool) -> None:
    """Every recipe key (or SECTION's, e.g. train or scene.start) with its type, default, unit and doc."""
    from evoplan_cli.commands import recipe as command

    _emit(command.keys(section), as_json)


@recipe_group.command("check")
@click.argument("recipe_file", metavar="RECIPE")
@RECIPE_OVERRIDES
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def recipe_check_cmd(recipe_file: str, overrides: tuple[str, ...], as_json: bool) -> None:
    """Load and check RECIPE and every file it names (plant, URDF, meshes, FMUs, evaluation path) as a run
    would, without planning or training: exit 0 if `evoplan run` would start, 2 with the first problem."""
    from evoplan_cli.commands import recipe as command

    _emit(command.check(recipe_file, list(overrides)), as_json)


@cli.group()
def fmu() -> None:
    """Build, inspect and check FMU plant models (FMI 2.0 Co-Simulation, e.g. fmus/suction_gripper)."""


@fmu.command("build")
@click.argument("source", type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The .fmu to write (default SOURCE.fmu, e.g. fmus/suction_gripper.fmu).",
)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def fmu_build_cmd(source: Path, out: Path | None, as_json: bool) -> None:
    """Compile the FMU source folder SOURCE (modelDescription.xml + sources/) with fmpy's CMake build."""
    from evoplan_cli.commands import fmu as command

    _emit(command.build(source, out), as_json)


@fmu.command("info")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def fmu_info_cmd(path: Path, as_json: bool) -> None:
    """Interfaces, platforms and variables of the FMU at PATH."""
    from evoplan_cli.commands import fmu as command

    _emit(command.info(path), as_json)


@fmu.command("check")
@click.argument("path", type=click.Path(path_type=Path))
@click.option(
    "--recipe",
    default=None,
    help="Robot, plant.mapping and plant.parameters from this recipe (default: UR5, default mapping).",
)
@click.option("--mass", type=Finite(), default=2.5, show_default=True, help="Object mass for the short simulation, kg.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def fmu_check_cmd(path: Path, recipe: str | None, mass: float, as_json: bool) -> None:
    """fmpy's validation of PATH plus a short simulation through the FMU plant."""
    from evoplan_cli.commands import fmu as command

    _emit(command.check(path, recipe, mass), as_json)


#: what str.splitlines() breaks at, each shown as its escape
_LINE_BREAKS = {ord(c): repr(c)[1:-1] for c in "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"}


def _one_line(message: str) -> str:
    """``message`` on one line: line breaks a user typed (a file name, a --set value) shown escaped."""
    return message.translate(_LINE_BREAKS)


def main() -> None:
    """Console entry point: turns :class:`InputError` and usage errors into exit code 2 with one line,
    SIGINT and SIGTERM (:class:`Interrupted`) into exit code 128 + signal with one line."""
    with signals_raise():
        _main()


def _main() -> None:
    try:
        cli.main(standalone_mode=False)
    except Interrupted as e:
        click.echo(f"interrupted ({e})", err=True)
        sys.exit(e.exit_code)
    except InputError as e:
        click.echo(f"error: {_one_line(str(e))}", err=True)
        sys.exit(2)
    except RunFailure as e:
        click.echo(f"failed: {_one_line(str(e))}", err=True)
        sys.exit(1)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(1)
    except click.UsageError as e:
        if isinstance(e, click.exceptions.NoArgsIsHelpError):
            e.show()  # the help text
        else:
            hint = f" (see '{e.ctx.command_path} --help')" if e.ctx is not None else ""
            click.echo(f"error: {_one_line(e.format_message())}{hint}", err=True)
        sys.exit(e.exit_code)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    sys.exit(0)


if __name__ == "__main__":
    main()
