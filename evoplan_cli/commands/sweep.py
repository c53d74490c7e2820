"""`evoplan sweep`: train and evaluate every combination of seeds and settings, merged into one dataset."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.commands.preflight import check_sweep, claim_output
from evoplan_cli.recipe import resolve_recipe_path
from evoplan_cli.sweep.grid import expand, parse_grid, parse_seeds
from evoplan_cli.sweep.run import report_text, run_sweep


def default_out(recipe_path: str) -> Path:
    """``runs/sweep-<recipe stem>`` (relative to the working directory)."""
    return Path("runs") / f"sweep-{resolve_recipe_path(recipe_path).stem}"


def run(
    recipe_path: str,
    seeds: str,
    grid: list[str],
    executor: str,
    address: str | None,
    workers: int,
    out: Path | None,
) -> tuple[dict, str]:
    specs = expand(parse_seeds(seeds), parse_grid(grid))
    folder = Path(out) if out is not None else default_out(recipe_path)
    with claim_output(folder):
        check_sweep(recipe_path, specs, folder)
        report = run_sweep(recipe_path, specs, folder, executor, address, workers)
    return report, report_text(report, folder)
