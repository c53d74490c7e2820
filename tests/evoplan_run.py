"""The command line as the user runs it: ``evoplan ARGS`` in a fresh interpreter (shared by the tests)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def evoplan(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m evoplan_cli.cli ARGS``: exit code, stdout and stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", "evoplan_cli.cli", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )
