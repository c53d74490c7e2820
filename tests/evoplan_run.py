"""The command line as the user runs it: ``evoplan ARGS`` in a fresh interpreter, or in this one (shared by the tests)."""

from __future__ import annotations

import io
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from unittest import mock


def evoplan(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m evoplan_cli.cli ARGS``: exit code, stdout and stderr as text."""
    return subprocess.run(
        [sys.executable, "-m", "evoplan_cli.cli", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def evoplan_main(*args: str) -> tuple[int, str, str]:
    """``evoplan ARGS`` in this interpreter, through the console entry point :func:`evoplan_cli.cli.main`
    (its exit code, stdout and stderr): the same handling of errors, without starting a process.
    Any exception that escapes ``main`` (a traceback for the user) escapes this too."""
    from evoplan_cli.cli import main

    out, err = io.StringIO(), io.StringIO()
    with mock.patch.object(sys, "argv", ["evoplan", *args]), redirect_stdout(out), redirect_stderr(err):
        try:
            main()
        except SystemExit as e:
            return int(e.code or 0), out.getvalue(), err.getvalue()
    raise AssertionError("main() returned without sys.exit")
