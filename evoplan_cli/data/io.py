"""Parquet datasets: atomic table writes, list columns, and the ``meta/info.json`` of a dataset folder.

Every file is written to a temporary file in the same folder, flushed to disk (fsync) and renamed
over the target (``os.replace``), so an interrupted run leaves either the old file or the new one,
never half of one (DESIGN.md). Array-valued columns (q, qd, qdd, forces, observations) are Arrow
``list<float64>`` (or ``list<float>`` for float32 data), one list per row.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from evoplan_cli import __version__
from evoplan_cli.errors import InputError
from evoplan_cli.inputs import read_text

SCHEMA_VERSION = 1
META_FILE = Path("meta") / "info.json"
PAUSE_ENV = "EVOPLAN_TEST_PAUSE_AT"  # the test hook of :func:`pause_point`


def pause_point(name: str) -> None:
    """Test hook for the fault-injection tests: when ``$EVOPLAN_TEST_PAUSE_AT`` is ``name``, say so on
    stderr and wait there for good (for the test to kill the process). Points: ``wrote:<file name>``
    after each file written (:func:`atomic_write`), ``locked``, ``committed`` and ``replaced:<path>``
    (:mod:`evoplan_cli.data.folder`)."""
    if os.environ.get(PAUSE_ENV) == name:
        print(f"evoplan: paused at {name} (pid {os.getpid()})", file=sys.stderr, flush=True)
        while True:
            time.sleep(60)


def fsync_dir(folder: str | Path) -> None:
    """Make the entries of ``folder`` (renames, new files) durable."""
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, fsync it, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual mode
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)  # make the rename itself durable
    pause_point(f"wrote:{path.name}")
    return path


def list_column(values: np.ndarray) -> pa.ListArray:
    """(N, k) array -> Arrow list column of N lists of k values (dtype kept: float64 or float32)."""
    values = np.ascontiguousarray(values)
    n, k = values.shape
    offsets = pa.array(np.arange(0, (n + 1) * k, k, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, pa.array(values.reshape(-1)))


def table_from_columns(columns: Mapping[str, Any], schema: pa.Schema | None = None) -> pa.Table:
    """Build a table from column arrays: 2-D arrays become list columns, everything else plain."""
    arrays = {
        name: list_column(v) if isinstance(v, np.ndarray) and v.ndim == 2 else pa.array(v)
        for name, v in columns.items()
    }
    table = pa.table(arrays)
    return table.cast(schema) if schema is not None else table


def table_from_rows(rows: Iterable[Mapping[str, Any]], schema: pa.Schema | None = None) -> pa.Table:
    """Build a table from row dicts; numpy arrays in a row become list values."""
    plain = [{k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in row.items()} for row in rows]
    return pa.Table.from_pylist(plain, schema=schema)


def write_table(
    path: str | Path, data: pa.Table | Iterable[Mapping[str, Any]], schema: pa.Schema | None = None
) -> Path:
    """Write a Parquet file atomically from a pyarrow table or from row dicts (``schema`` fixes the
    column types, and is needed for a table with no rows)."""
    table = data if isinstance(data, pa.Table) else table_from_rows(data, schema)
    return atomic_write(path, lambda file: pq.write_table(table, file))


def write_meta(folder: str | Path, recipe: Any, feature_names: Iterable[str] = (), **extra: Any) -> Path:
    """Write ``folder/meta/info.json``: schema version, code version, the recipe as a dict, feature
    names and any further JSON-serialisable fields (e.g. the tables the folder holds)."""
    info = {
        "schema_version": SCHEMA_VERSION,
        "code_version": __version__,
        "recipe": recipe.model_dump(mode="json") if hasattr(recipe, "model_dump") else dict(recipe),
        "feature_names": list(feature_names),
        **extra,
    }
    text = json.dumps(info, indent=2, sort_keys=False).encode()
    return atomic_write(Path(folder) / META_FILE, lambda file: file.write(text))


def read_meta(folder: str | Path) -> dict:
    """The ``meta/info.json`` of a dataset folder; a missing or broken one is an :class:`InputError`."""
    path = Path(folder) / META_FILE
    try:
        info = json.loads(read_text(path))
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not a dataset description (invalid JSON: {e.msg})") from None
    if not isinstance(info, dict):
        raise InputError(f"{path}: not a dataset description (expected a JSON object)")
    return info


def read_table(path: str | Path, **options: Any) -> pa.Table:
    """A Parquet file (``options`` as for ``pyarrow.parquet.read_table``: columns, filters); a missing,
    truncated or foreign file is an :class:`InputError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {'is a directory, expected a file' if path.is_dir() else 'no such file'}")
    try:
        return pq.read_table(path, **options)
    except (pa.ArrowException, OSError) as e:
        reason = (str(e).splitlines() or [type(e).__name__])[0]
        raise InputError(f"{path}: not a readable Parquet file ({reason})") from None
