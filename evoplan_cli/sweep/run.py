"""`evoplan sweep`: a grid of runs (train + eval), on a local process pool or as Ray tasks.

Each run writes a complete run folder ``SWEEP/runs/<run>/`` (under its lock; the training run and
``eval/`` each published whole with a manifest) and, last, its ``done.json`` (atomic), so re-running a
sweep skips finished runs and redoes only the missing or interrupted ones; a failed run is
reported in ``sweep.json`` and does not stop the others. The finished runs' evaluation episodes merge
into one Parquet dataset partitioned by run (``SWEEP/dataset/run=<run>/...``, hive partitioning,
readable with ``pyarrow.dataset`` or ``pandas.read_parquet``), and ``summary.parquet`` holds, per
combination of swept settings, the mean and standard deviation across seeds of the evaluation figures;
``dataset/``, ``summary.parquet`` and ``sweep.json`` are published together (:func:`~evoplan_cli.data.publish`).
"""

from __future__ import annotations

import json
import traceback
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds

from evoplan_cli.cell import Cell
from evoplan_cli.data import FolderLock, atomic_write, publish, verify_manifest, write_table
from evoplan_cli.errors import InputError
from evoplan_cli.evaluation.pipeline import train_and_evaluate
from evoplan_cli.processes import WorkerPool, cores, ray_map
from evoplan_cli.progress import tracked
from evoplan_cli.recipe import Recipe, load_recipe
from evoplan_cli.sweep.grid import RunSpec

DONE = "done.json"


def run_folder(sweep_dir: Path, spec: RunSpec) -> Path:
    return Path(sweep_dir) / "runs" / spec.folder_name


def run_cpus(recipe: Recipe) -> int:
    """The cores one run keeps busy at once (training, then evaluation): the training's simulation
    workers or torch threads, the evaluation's workers (0, one per core, counts as 1: it takes the share
    it is given)."""
    return max(recipe.train.workers, recipe.train.threads, recipe.eval.workers, 1)


def sweep_budget(recipes: list[Recipe], runs: int, workers: int, available: int) -> tuple[int, int]:
    """(runs at once, cores per run) for ``runs`` runs of ``recipes`` on ``available`` cores, ``workers``
    runs at once (0: as many as fit): runs x cores per run never exceeds the cores when more than one
    run goes at once (an :class:`InputError` naming the settings if ``workers`` asks for more)."""
    need = max(run_cpus(recipe) for recipe in recipes)
    parallel = min(workers or max(1, available // need), max(runs, 1))
    if parallel > 1 and parallel * need > available:
        raise InputError(
            f"--workers {parallel}: {parallel} runs at once x {need} cores each (train.workers, train.threads, "
            f"eval.workers) exceed the {available} cores; lower --workers or those settings"
        )
    return parallel, max(need, available // parallel)


def execute_run(recipe_path: str, spec: RunSpec, sweep_dir: str, cpus: int = 1) -> dict:
    """One run of the grid, in whatever process or Ray worker it lands: train, evaluate, mark done;
    ``eval.workers: 0`` becomes ``cpus``, the cores the run was given."""
    folder = run_folder(Path(sweep_dir), spec)
    try:
        with FolderLock(folder):
            recipe = load_recipe(recipe_path, spec.overrides())
            if recipe.eval.workers == 0:
                recipe = recipe.model_copy(update={"eval": recipe.eval.model_copy(update={"workers": cpus})})
            summary = train_and_evaluate(Cell.from_recipe(recipe), folder)
            record = {
                "run_id": spec.run_id,
                "status": "done",
                "seed": spec.seed,
                "settings": dict(spec.settings),
                "summary": summary,
            }
            text = json.dumps(record, indent=2).encode()
            atomic_write(folder / DONE, lambda f: f.write(text))
    except Exception as e:  # a failed run is a row of the sweep report, never the end of the sweep
        last = traceback.format_exception_only(type(e), e)[-1].strip()
        return {"run_id": spec.run_id, "status": "failed", "error": last}
    return record


def _run_local(recipe_path: str, specs: list[RunSpec], sweep_dir: Path, workers: int, cpus: int) -> list[dict]:
    if workers <= 1:
        return [execute_run(recipe_path, spec, str(sweep_dir), cpus) for spec in specs]
    with WorkerPool(workers) as pool:
        n = len(specs)
        runs = pool.map(execute_run, [recipe_path] * n, specs, [str(sweep_dir)] * n, [cpus] * n)
        return list(tracked(runs, "sweep", n, "runs"))


def _run_ray(
    recipe_path: str, specs: list[RunSpec], sweep_dir: Path, address: str | None, workers: int, cpus: int
) -> list[dict]:
    """The runs as Ray tasks of ``cpus`` cores each (:func:`~evoplan_cli.processes.ray_map`): on a fresh
    local cluster of ``workers`` x ``cpus`` cores, or on the cluster at ``address``."""
    calls = [(recipe_path, spec, str(sweep_dir), cpus) for spec in specs]
    return list(ray_map(execute_run, calls, address, workers * cpus, cpus))


def merge_dataset(sweep_dir: Path, records: list[dict], into: Path) -> int:
    """Write the finished runs' evaluation episodes (each checked against its manifest) as one
    hive-partitioned dataset ``into/dataset``; returns its rows."""
    tables = []
    for record in sorted(records, key=lambda r: r["run_id"]):
        folder = run_folder(sweep_dir, RunSpec(record["seed"], tuple(record["settings"].items())))
        remedy = f"delete {folder} and run the sweep again"
        verify_manifest(folder / "eval", ["episodes.parquet"], remedy=remedy)
        table = pa.Table.from_pandas(pd.read_parquet(folder / "eval" / "episodes.parquet"), preserve_index=False)
        n = table.num_rows
        table = table.append_column("run_seed", pa.array([record["seed"]] * n, pa.int64()))
        for key, value in record["settings"].items():
            table = table.append_column(key, pa.array([str(value)] * n))
        tables.append(table.append_column("run", pa.array([record["run_id"]] * n)))
    if not tables:
        return 0
    merged = pa.concat_tables(tables, promote_options="default")
    ds.write_dataset(
        merged,
        Path(into) / "dataset",
        format="parquet",
        partitioning=["run"],
        partitioning_flavor="hive",
        existing_data_behavior="overwrite_or_ignore",
    )
    return merged.num_rows


def summary_table(records: list[dict]) -> pd.DataFrame:
    """Mean and standard deviation across seeds of each method's evaluation figures, per setting combination."""
    keys = [*records[0]["settings"], "method"] if records else []
    rows = [
        {
            **{k: str(v) for k, v in record["settings"].items()},
            "method": method,
            **{k: v for k, v in stats.items() if isinstance(v, (int, float)) and not isinstance(v, bool)},
        }
        for record in records
        for method, stats in record["summary"]["methods"].items()
    ]
    if not rows:
        return pd.DataFrame()
    frame = pd.DataFrame(rows)
    groups = frame.groupby(keys, sort=True)
    table = groups.agg(["mean", "std"])
    table.columns = [f"{figure}_{stat}" for figure, stat in table.columns]
    return table.assign(seeds=groups.size()).reset_index()


def run_sweep(
    recipe_path: str,
    specs: list[RunSpec],
    out: Path,
    executor: str = "local",
    address: str | None = None,
    workers: int = 0,
) -> dict:
    """Run the missing runs of the grid, merge, summarise; returns the sweep report (also ``sweep.json``)."""
    recipes = {spec.settings: load_recipe(recipe_path, spec.overrides()) for spec in specs}  # bad ones fail here
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    finished = {
        s.run_id: json.loads((run_folder(out, s) / DONE).read_text())
        for s in specs
        if (run_folder(out, s) / DONE).is_file()
    }
    missing = [s for s in specs if s.run_id not in finished]
    if executor == "ray" and address:  # the cluster's cores are its own: a run takes what it needs
        parallel, cpus = 0, max(run_cpus(recipe) for recipe in recipes.values())
    else:
        parallel, cpus = sweep_budget(list(recipes.values()), len(missing), workers, cores())
    if executor == "ray":
        results = _run_ray(recipe_path, missing, out, address, parallel, cpus)
    else:
        results = _run_local(recipe_path, missing, out, parallel, cpus)
    done = [*finished.values(), *(r for r in results if r["status"] == "done")]
    with publish(out) as staging:
        rows = merge_dataset(out, done, staging)
        table = summary_table(done)
        if len(table):
            write_table(staging / "summary.parquet", pa.Table.from_pandas(table, preserve_index=False))
        report = {
            "runs": len(specs),
            "skipped": sorted(finished),
            "executed": sorted(r["run_id"] for r in results),
            "failed": [{"run_id": r["run_id"], "error": r["error"]} for r in results if r["status"] == "failed"],
            "dataset_rows": rows,
            "executor": executor,
        }
        text = json.dumps(report, indent=2).encode()
        atomic_write(staging / "sweep.json", lambda f: f.write(text))
    return report


def report_text(report: dict, folder: Path) -> str:
    lines = [
        f"sweep of {report['runs']} runs: {len(report['executed'])} executed, {len(report['skipped'])} already done, "
        f"{len(report['failed'])} failed; {report['dataset_rows']} episodes merged into {folder / 'dataset'}"
    ]
    lines += [f"failed {f['run_id']}: {f['error']}" for f in report["failed"]]
    return "\n".join(lines)
