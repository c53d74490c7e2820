"""`evoplan train`: train the recipe's LSTM-Q policy into a run folder."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import claim_output, preflight
from evoplan_cli.learning.env import VecEnv, training_seed
from evoplan_cli.learning.transfers import unplanned_pool
from evoplan_cli.progress import set_quiet
from evoplan_cli.recipe import Recipe, load_recipe


def default_run_dir(recipe: Recipe) -> Path:
    """``runs/<recipe stem>`` (relative to the working directory)."""
    return Path("runs") / recipe.source.stem


def run(recipe_path: str, overrides: list[str], out: Path | None, resume: bool, quiet: bool) -> tuple[dict, str]:
    recipe = load_recipe(recipe_path, overrides)
    run_dir = Path(out) if out is not None else default_run_dir(recipe)
    if quiet:
        set_quiet(True)  # the pool's planning too, not only the training's bar
    with claim_output(run_dir):
        cell = Cell.from_recipe(recipe)
        preflight(cell, out=run_dir)
        cfg = cell.recipe.train
        # the environment workers start, and plan a fresh run's pool, while this process imports torch (seconds)
        envs = VecEnv(cfg.n_envs, cell, cfg.workers) if cfg.algorithm == "lstm-dqn" else None
        planning = None if resume else unplanned_pool(run_dir, cell, training_seed(recipe), 0)
        if envs is not None and planning is not None:
            envs.start_planning(planning)
        from evoplan_cli.learning.train import summary_text, train

        summary = train(cell, run_dir, resume=resume, progress=False if quiet else None, envs=envs)
    return summary, summary_text(summary)
