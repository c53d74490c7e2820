"""Errors that the command line turns into exit codes (DESIGN.md command-line contract)."""

from __future__ import annotations

import math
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


def shown(value: object) -> str:
    """A value as the user wrote it in YAML: ``nan``, ``-inf``, ``true``, ``'text'``, ``[1, 2]``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


#: pydantic's error types reworded (the input is appended), the others keep pydantic's message
_MESSAGES = {
    "finite_number": "must be a finite number",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "boolean_number": "must be a number",
    "boolean_integer": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
}


def validation_error(error: ValidationError, source: Path | str) -> InputError:
    """One line for the first problem pydantic found, naming the file and the key path.

    Unknown keys are reported first: a misspelt key usually explains the other complaints too.
    """
    problems = sorted(error.errors(), key=lambda e: e["type"] != "extra_forbidden")
    first = problems[0]
    where = ".".join(str(p) for p in first["loc"]) or "(top level)"
    if first["type"] == "extra_forbidden":
        message = "unknown key"
    elif first["type"] in _MESSAGES:
        message = f"{_MESSAGES[first['type']]}, got {shown(first['input'])}"
    else:
        message = first["msg"].removeprefix("Value error, ")
    return InputError(f"{source}: {where}: {message}")
