"""Errors that the command line turns into exit codes (DESIGN.md command-line contract)."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError


class InputError(Exception):
    """Bad usage or bad input: a recipe, plant file, FMU or checkpoint that cannot be used.

    The CLI prints ``str(error)`` as one line and exits with code 2. The message must name the
    offending field or file.
    """


class RunFailure(RuntimeError):
    """A run that could not finish for a reason worth one line (an infeasible optimisation, a failed
    build). The CLI prints ``str(error)`` and exits with code 1."""


def validation_error(error: ValidationError, source: Path | str) -> InputError:
    """One line for the first problem pydantic found, naming the file and the key path.

    Unknown keys are reported first: a misspelt key usually explains the other complaints too.
    """
    problems = sorted(error.errors(), key=lambda e: e["type"] != "extra_forbidden")
    first = problems[0]
    where = ".".join(str(p) for p in first["loc"]) or "(top level)"
    message = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
    return InputError(f"{source}: {where}: {message}")
