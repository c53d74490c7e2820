"""`evoplan report`: ``report.md`` with the claims, tables and figures of an evaluation."""

from __future__ import annotations

from pathlib import Path

from evoplan_cli.evaluation.report import run_report


def run(run_dir: Path) -> tuple[dict, str]:
    """Draw the figures into the evaluation folder and write ``RUN_DIR/report.md``."""
    path = run_report(Path(run_dir))
    return {"report": str(path)}, f"wrote {path}"
