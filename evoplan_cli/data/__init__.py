"""Data I/O: Parquet datasets written atomically, with a ``meta/info.json`` per dataset folder, and output
folders published whole under a lock, with a ``meta/manifest.json`` that readers verify."""

from evoplan_cli.data.folder import (
    MANIFEST,
    FileLock,
    FolderLock,
    has_result,
    publish,
    read_manifest,
    settle,
    verify_manifest,
    write_manifest,
)
from evoplan_cli.data.io import (
    META_FILE,
    SCHEMA_VERSION,
    atomic_write,
    list_column,
    pause_point,
    read_meta,
    read_table,
    table_from_columns,
    table_from_rows,
    write_meta,
    write_table,
)

__all__ = [
    "MANIFEST",
    "META_FILE",
    "SCHEMA_VERSION",
    "FileLock",
    "FolderLock",
    "atomic_write",
    "has_result",
    "list_column",
    "pause_point",
    "publish",
    "read_manifest",
    "read_meta",
    "read_table",
    "settle",
    "table_from_columns",
    "table_from_rows",
    "verify_manifest",
    "write_manifest",
    "write_meta",
    "write_table",
]
