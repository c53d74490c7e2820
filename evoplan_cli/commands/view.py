"""`evoplan view`: a Rerun recording of one executed episode of a simulate or eval output (or a run's eval/).

The episode is ``--episode N`` (its ``episode_index``), or the episode of ``--method M`` whose mass is
nearest ``--mass KG``, or the first one. The recording goes to ``--out`` (default
``<dataset folder>/view/episode-<N>.rrd``); ``--spawn`` opens it in the Rerun viewer when one is installed.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
from pydantic import ValidationError

from evoplan_cli.cell import Cell
from evoplan_cli.commands.preflight import check_output_folder
from evoplan_cli.data import META_FILE, read_meta, read_table
from evoplan_cli.errors import InputError, validation_error
from evoplan_cli.export.recording import EpisodeView, write_recording
from evoplan_cli.export.ros import dataset_folder, verify_executed
from evoplan_cli.planning.scene import environment_boxes
from evoplan_cli.recipe import Recipe


def select_episode(episodes: pd.DataFrame, episode: int | None, method: str | None, mass: float | None) -> pd.Series:
    """The row of ``--episode``, or of ``--method`` nearest ``--mass``, or the first row."""
    if episode is not None:
        rows = episodes[episodes["episode_index"] == episode]
        if rows.empty:
            raise InputError(f"--episode: no episode {episode} (0..{int(episodes['episode_index'].max())})")
        return rows.iloc[0]
    if method is not None:
        rows = episodes[episodes["method"] == method]
        if rows.empty:
            raise InputError(f"--method: no episode of '{method}' ({', '.join(sorted(set(episodes['method'])))})")
        if mass is not None:
            rows = rows.iloc[[int(np.argmin(np.abs(rows["mass_kg"].to_numpy() - mass)))]]
        return rows.iloc[0]
    if mass is not None:
        raise InputError("--mass: needs --method")
    return episodes.iloc[0]


def _recipe(folder: Path) -> Recipe:
    data = read_meta(folder).get("recipe")
    if not isinstance(data, dict):
        raise InputError(f"{folder / META_FILE}: recipe: missing, not a simulate or eval output")
    try:
        return Recipe.model_validate({**data, "source": folder / META_FILE})
    except ValidationError as e:
        raise validation_error(e, folder / META_FILE) from None


def run(
    run_dir: Path,
    episode: int | None,
    method: str | None,
    mass: float | None,
    out: Path | None,
    spawn: bool,
) -> tuple[dict, str]:
    folder = dataset_folder(run_dir)
    verify_executed(folder)
    cell = Cell.from_recipe(_recipe(folder))
    row = select_episode(read_table(folder / "episodes.parquet").to_pandas(), episode, method, mass)
    index = int(row["episode_index"])
    target = Path(out) if out is not None else folder / "view" / f"episode-{index}.rrd"
    if target.is_dir():
        raise InputError(f"--out: {target}: is a folder, expected an .rrd file")
    check_output_folder(target.parent)
    ticks = read_table(folder / "ticks.parquet", filters=[("episode_index", "==", index)]).to_pandas()
    if ticks.empty:
        raise InputError(f"{folder / 'ticks.parquet'}: no ticks of episode {index}")
    actions = np.asarray(row["actions"] if "actions" in row.index else [], dtype=int)  # eval rows carry them
    view = EpisodeView(
        label=f"{folder.name}-episode-{index}",
        t=ticks["timestamp"].to_numpy(),
        q=np.stack(ticks["q"].to_numpy()),
        force=np.stack(ticks["force"].to_numpy()),
        scales=cell.actions.scales[actions],
        labels=[cell.actions.label(int(a)) for a in actions],
        waypoints=cell.meander.path.waypoints if row["path"] == "meander" else None,
        dropped=bool(row["dropped"]),
    )
    boxes = environment_boxes(cell.recipe.scene, float(row["obstacle_height_m"]))
    limits = cell.recipe.limits
    write_recording(target, cell.plant, boxes, view, limits.violation_n, limits.drop_n)
    text = (
        f"wrote {target}: episode {index} ({row['method']}, {row['mass_kg']:.2f} kg, {len(view.t)} ticks"
        f"{', dropped' if view.dropped else ''})"
    )
    if spawn:
        viewer = shutil.which("rerun")
        if viewer is None:
            text += "; no Rerun viewer on PATH (pip install rerun-sdk), open the file with `rerun FILE`"
        else:
            subprocess.Popen([viewer, str(target)], start_new_session=True)
            text += "; opened in the Rerun viewer"
    return {"out": str(target), "episode_index": index, "method": str(row["method"]), "ticks": len(view.t)}, text
