"""`evoplan suite build` and `evoplan suite score`: the frozen benchmark suite."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.data import publish
from evoplan_cli.errors import InputError
from evoplan_cli.recipe import load_recipe, resolve_recipe_path
from evoplan_cli.suite.executor import EXECUTORS
from evoplan_cli.suite.frozen import build_suite, read_suite
from evoplan_cli.suite.score import Entrant, check_entrant, default_label, score_suite


def default_suite_out(recipe_path: str, transfers: int, masses: int) -> Path:
    """``datasets/suite-<recipe stem>-<N>x<M>`` (relative to the working directory)."""
    return Path("datasets") / f"suite-{resolve_recipe_path(recipe_path).stem}-{transfers}x{masses}"


def build(
    recipe_path: str,
    overrides: list[str],
    transfers: int,
    masses: int,
    seed: int | None,
    com_fraction: float,
    workers: int,
    out: Path | None,
) -> tuple[dict, str]:
    recipe = load_recipe(recipe_path, overrides)
    if not 0.0 <= com_fraction <= 1.0:
        raise InputError(
            f"--com-fraction: must be within 0-1 (of the object's radius and half height), got {com_fraction:g}"
        )
    folder = Path(out) if out is not None else default_suite_out(recipe_path, transfers, masses)
    with claim_output(folder):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=folder)
        with publish(folder) as staging:
            info = build_suite(
                cell, transfers, masses, recipe.seed if seed is None else seed, com_fraction, staging, workers
            )
    text = (
        f"suite of {info['transfers']} transfers x {info['masses']} masses = {info['cases']} cases "
        f"(limit: {info['limit']}, recipe {info['recipe_hash'][:12]})\nwrote {folder}"
    )
    return {**info, "out": str(folder)}, text


def parse_entrant(model: Path | None, policy: str | None, method: str | None) -> Entrant:
    """Exactly one of ``--model``, ``--policy``, ``--method``."""
    given = [(kind, value) for kind, value in (("model", model), ("policy", policy), ("method", method)) if value]
    if len(given) != 1:
        raise InputError(f"give exactly one of --model RUN, --policy module:callable, --method NAME (got {len(given)})")
    kind, value = given[0]
    return Entrant(kind, str(value), str(Path.cwd()))  # type: ignore[arg-type]


def score(
    suite: Path,
    model: Path | None,
    policy: str | None,
    method: str | None,
    executor: str,
    workers: int,
    out: Path | None,
) -> tuple[dict, str]:
    entrant = parse_entrant(model, policy, method)
    if executor not in EXECUTORS:
        raise InputError(f"--executor: {executor}: expected one of {', '.join(EXECUTORS)}")
    frozen = read_suite(suite)
    check_entrant(frozen, entrant)  # before the output folder is made
    folder = Path(out) if out is not None else Path(suite) / "scores" / default_label(entrant)
    with claim_output(folder), publish(folder) as staging:
        result = score_suite(frozen, entrant, staging, executor, workers)
    ratio = "–" if result["time_ratio"] is None else f"{result['time_ratio']:.4f}"
    v, d, t = result["violating"], result["drops"], result["throughput"]
    text = (
        f"{result['method']} on {result['cases']} cases: T/{result['limit']} {ratio}, violating runs "
        f"{v['count']}/{v['runs']} [{100 * v['lo']:.1f}-{100 * v['hi']:.1f} %], drops {d['count']}/{d['runs']} "
        f"[{100 * d['lo']:.1f}-{100 * d['hi']:.1f} %]; {t['episodes_per_s']:.2f} episodes/s\nwrote {folder}"
    )
    return {**result, "out": str(folder)}, text
