"""Cost of publishing an output folder whole (staging, commit, manifest) and of checking its manifest,
beside plain atomic writes of the same Parquet files, measured in the same run. Prints JSON.

    python benchmarks/bench_manifest.py [--mb 64]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
from timer import best_time

from evoplan_cli.data import publish, verify_manifest, write_table


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--mb", type=float, default=64.0, help="Size of the data, MB (two Parquet files).")
    args = parser.parse_args()
    rows = int(args.mb * 1e6 / 8 / 2)
    rng = np.random.default_rng(0)
    tables = [pa.table({"x": rng.standard_normal(rows)}) for _ in range(2)]
    with tempfile.TemporaryDirectory(dir=".") as scratch:
        plain, published = Path(scratch) / "plain", Path(scratch) / "published"

        def write_plain() -> None:
            for i, table in enumerate(tables):
                write_table(plain / f"t{i}.parquet", table)

        def write_published() -> None:
            with publish(published) as staging:
                for i, table in enumerate(tables):
                    write_table(staging / f"t{i}.parquet", table)

        t_plain, t_published = best_time(write_plain, 3), best_time(write_published, 3)
        t_verify = best_time(lambda: verify_manifest(published), 3)
        size = sum(p.stat().st_size for p in published.glob("*.parquet")) / 1e6
    print(
        json.dumps(
            {
                "data_mb": round(size, 1),
                "plain_atomic_writes_s": round(t_plain, 4),
                "published_s": round(t_published, 4),
                "ratio_published_to_plain": round(t_published / t_plain, 3),
                "verify_s": round(t_verify, 4),
                "verify_mb_per_s": round(size / t_verify, 1),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
