"""Data I/O: Parquet datasets written atomically, with a ``meta/info.json`` per dataset folder."""

from evoplan_cli.data.io import (
    META_FILE,
    SCHEMA_VERSION,
    atomic_write,
    list_column,
    read_meta,
    read_table,
    table_from_columns,
    table_from_rows,
    write_meta,
    write_table,
)

__all__ = [
    "META_FILE",
    "SCHEMA_VERSION",
    "atomic_write",
    "list_column",
    "read_meta",
    "read_table",
    "table_from_columns",
    "table_from_rows",
    "write_meta",
    "write_table",
]
