"""The `evoplan` command line: parses arguments and delegates; no physics here.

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


def _floats(text: str, name: str, n: int | None = None) -> list[float]:
    """Parse ``"0.1,0.2,..."`` into finite floats; ``n`` checks the count."""
    try:
        values = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise InputError(f"--{name}: expected comma-separated numbers, got '{text}'") from None
    if n is not None and len(values) != n:
        raise InputError(f"--{name}: expected {n} values, got {len(values)}")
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


def _emit(payload: dict, as_json: bool, text: str) -> None:
    click.echo(json.dumps(payload, indent=2) if as_json else text)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="evoplan")
def cli() -> None:
    """evoplan: learn per-waypoint acceleration reductions that keep an unknown payload's strut force
    under a limit while the transfer stays fast (batch experiments, Parquet datasets)."""


@cli.group()
def plant() -> None:
    """Inspect robot plants (Pinocchio models with the payload at the flange)."""


@plant.command("info")
@click.argument("robot")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def plant_info_cmd(robot: str, as_json: bool) -> None:
    """Joints, limits, frames, payload and reach of ROBOT (ur5, rv7fl or a plant YAML)."""
    from evoplan_cli.plant.info import plant_info, plant_info_text

    info = plant_info(robot)
    _emit(info, as_json, plant_info_text(info))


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
    from evoplan_cli.plant.info import wrench_report, wrench_text
    from evoplan_cli.plant.model import load_plant
    from evoplan_cli.preflight import check_wrench_state

    p = load_plant(robot)
    n = p.nq
    q = _floats(q_text, "q", n)
    v = _floats(v_text, "v", n) if v_text else [0.0] * n
    a = _floats(a_text, "a", n) if a_text else [0.0] * n
    offset = _floats(com, "com", 3)
    check_wrench_state(p, mass, offset, q, v, a)
    report = wrench_report(p, mass, offset, q, v, a)
    _emit(report, as_json, wrench_text(report))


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
    from evoplan_cli.planning.pool import run_plan, summary_text
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded = load_recipe(recipe, [*overrides, *([f"seed={seed}"] if seed is not None else [])])
    preflight(loaded, out=out)
    summary = run_plan(loaded, out)
    _emit(summary, as_json, summary_text(summary))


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
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable).")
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
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe
    from evoplan_cli.simulation.simulate import episode_line, run_simulate

    loaded = load_recipe(recipe, overrides)
    folder = out if out is not None else Path("datasets") / f"simulate-{method}"
    preflight(loaded, out=folder, evaluation_path=path_kind == "meander", masses_kg=list(masses) or [4.89])
    rows = run_simulate(loaded, method, list(masses) or [4.89], path_kind, seed, folder)
    _emit({"out": str(folder), "episodes": rows}, as_json, "\n".join([*map(episode_line, rows), f"wrote {folder}"]))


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
    from evoplan_cli.learning.train import summary_text, train
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded = load_recipe(recipe, overrides)
    preflight(loaded, out=out)
    summary = train(loaded, out, resume=resume, progress=False if quiet else None)
    _emit(summary, as_json, summary_text(summary))


@cli.command("eval")
@click.argument("recipe")
@click.option(
    "--model", "model_dir", required=True, type=click.Path(path_type=Path), help="Run folder of `evoplan train`."
)
@click.option(
    "--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="Output folder (default MODEL/eval)."
)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json.")
def eval_cmd(recipe: str, model_dir: Path, out: Path | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Evaluate on the meander (paper IV): original, proposed, speed-adjust (per mass and worst case), oracle,
    identify-oracle on the same trials; writes episodes.parquet, ticks.parquet and summary.json. With
    eval.weights in the recipe: the weights study on the training and evaluation plants (paper V),
    transfer_study.json instead of summary.json."""
    from evoplan_cli.evaluation.pipeline import evaluate
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded = load_recipe(recipe, overrides)
    preflight(loaded, out=out if out is not None else model_dir / "eval", evaluation_path=True, model_dir=model_dir)
    result, text = evaluate(loaded, model_dir, out)
    _emit(result, as_json, f"{text}\nwrote {result['out']}")


@cli.command("report")
@click.argument("run_dir", type=click.Path(path_type=Path))
def report_cmd(run_dir: Path) -> None:
    """Write RUN_DIR/report.md (claims, tables, figures) from the evaluation in RUN_DIR/eval or RUN_DIR."""
    from evoplan_cli.evaluation.report import run_report

    click.echo(f"wrote {run_report(run_dir)}")


@cli.command("run")
@click.argument("recipe")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Run folder (default runs/<recipe stem>).",
)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable).")
def run_cmd(recipe: str, out: Path | None, overrides: tuple[str, ...]) -> None:
    """Plan, train, evaluate and report RECIPE in one run folder: the main job."""
    from evoplan_cli.evaluation.pipeline import run_pipeline
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded = load_recipe(recipe, overrides)
    preflight(loaded, out=out, evaluation_path=True, builds_fmus=True)
    run_pipeline(loaded, out, echo=click.echo)


@cli.command("export")
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["ros"]),
    default="ros",
    show_default=True,
    help="ros: trajectory_msgs/JointTrajectory, one message per episode.",
)
@click.option("--encoding", type=click.Choice(["yaml", "json"]), default="yaml", show_default=True)
@click.option(
    "--rate",
    "rate_hz",
    type=Finite(positive=True),
    default=100.0,
    show_default=True,
    help="Points per second of motion.",
)
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Output folder (default RUN_DIR/export-ros)."
)
def export_cmd(run_dir: Path, fmt: str, encoding: str, rate_hz: float, out: Path | None) -> None:
    """Write the executed trajectories of RUN_DIR (a simulate or eval output) for ROS / MoveIt replay."""
    from evoplan_cli.export.ros import export_ros
    from evoplan_cli.preflight import check_output_folder

    folder = out if out is not None else run_dir / f"export-{fmt}"
    check_output_folder(folder)
    files = export_ros(run_dir, folder, encoding, rate_hz)
    click.echo(f"wrote {len(files)} JointTrajectory messages to {folder}")


@cli.command("depalletize")
@click.argument("recipe")
@click.option(
    "--registry",
    "registry_file",
    required=True,
    type=click.Path(path_type=Path),
    help="Registered objects with their hand-tuned acceleration overrides (YAML).",
)
@click.option(
    "--model", "model_dir", required=True, type=click.Path(path_type=Path), help="Run folder of `evoplan train`."
)
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Output folder (default MODEL/depalletize).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def depalletize_cmd(
    recipe: str, registry_file: Path, model_dir: Path, out: Path | None, overrides: tuple[str, ...], as_json: bool
) -> None:
    """A shift of picks from a mixed pallet: registered objects at their hand-tuned speed, unknown ones with
    the learned policy; compared with every object at the worst-case manual speed and with the oracle."""
    from evoplan_cli.depalletize.registry import load_registry
    from evoplan_cli.depalletize.shift import report_text, run_depalletize
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded, registry = load_recipe(recipe, overrides), load_registry(registry_file)
    folder = out if out is not None else model_dir / "depalletize"
    preflight(loaded, out=folder, model_dir=model_dir, registry_file=registry_file)
    report = run_depalletize(loaded, registry, model_dir, folder)
    _emit(report, as_json, report_text(report, folder))


@cli.command("sweep")
@click.argument("recipe")
@click.option("--seeds", required=True, help="Seeds, e.g. 0-4 or 0,2,7.")
@click.option("--set", "grid", multiple=True, metavar="KEY=V1,V2", help="A swept setting (repeatable).")
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--address", default=None, help="Ray cluster to join (default: start a local one).")
@click.option("--workers", type=click.IntRange(min=0), default=0, help="Parallel runs (0: one per CPU core).")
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
    from evoplan_cli.preflight import check_sweep
    from evoplan_cli.recipe import resolve_recipe_path
    from evoplan_cli.sweep.grid import expand, parse_grid, parse_seeds
    from evoplan_cli.sweep.run import report_text, run_sweep

    specs = expand(parse_seeds(seeds), parse_grid(grid))
    folder = out if out is not None else Path("runs") / f"sweep-{resolve_recipe_path(recipe).stem}"
    check_sweep(recipe, specs, folder)
    report = run_sweep(recipe, specs, folder, executor, address, workers)
    _emit(report, as_json, report_text(report, folder))


@cli.group("recipe")
def recipe_group() -> None:
    """The recipe schema, and a recipe checked without running it."""


@recipe_group.command("keys")
@click.argument("section", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def recipe_keys_cmd(section: str | None, as_json: bool) -> None:
    """Every recipe key (or SECTION's, e.g. train or scene.start) with its type, default, unit and doc."""
    from evoplan_cli.recipe_keys import keys_json, keys_text, recipe_keys

    keys = recipe_keys(section)
    click.echo(json.dumps(keys_json(keys), indent=2) if as_json else keys_text(keys))


@recipe_group.command("check")
@click.argument("recipe_file", metavar="RECIPE")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a recipe value (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def recipe_check_cmd(recipe_file: str, overrides: tuple[str, ...], as_json: bool) -> None:
    """Load and check RECIPE and every file it names (plant, URDF, meshes, FMUs, evaluation path) as a run
    would, without planning or training: exit 0 if `evoplan run` would start, 2 with the first problem."""
    from evoplan_cli.preflight import preflight
    from evoplan_cli.recipe import load_recipe

    loaded = load_recipe(recipe_file, overrides)
    preflight(loaded, evaluation_path=loaded.evaluation_path is not None, builds_fmus=True)
    meander = "" if loaded.evaluation_path is not None else " (no evaluation_path: plan and train only)"
    _emit({"recipe": str(loaded.source), "ok": True}, as_json, f"{loaded.source}: ok{meander}")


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
    from evoplan_cli.fmu.build import build_fmu

    target = build_fmu(source, out)
    _emit({"fmu": str(target)}, as_json, f"built {target}")


@fmu.command("info")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def fmu_info_cmd(path: Path, as_json: bool) -> None:
    """Interfaces, platforms and variables of the FMU at PATH."""
    from evoplan_cli.fmu.info import fmu_info, fmu_info_text

    info = fmu_info(path)
    _emit(info, as_json, fmu_info_text(info))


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
    from evoplan_cli.fmu.check import check_fmu, check_text
    from evoplan_cli.recipe import load_recipe

    report = check_fmu(path, load_recipe(recipe) if recipe is not None else None, mass)
    _emit(report, as_json, check_text(report))


#: what str.splitlines() breaks at, each shown as its escape
_LINE_BREAKS = {ord(c): repr(c)[1:-1] for c in "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"}


def _one_line(message: str) -> str:
    """``message`` on one line: line breaks a user typed (a file name, a --set value) shown escaped."""
    return message.translate(_LINE_BREAKS)


def main() -> None:
    """Console entry point: turns :class:`InputError` and usage errors into exit code 2 with one line."""
    try:
        cli.main(standalone_mode=False)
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
