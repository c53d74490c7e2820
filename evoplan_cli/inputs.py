"""Input files and their field types: what every recipe, plant, payload and registry file shares.

A file that cannot be used is bad input, never a crash: missing, a folder, unreadable, larger than
:data:`MAX_INPUT_BYTES`, not UTF-8, not YAML or not a mapping is one
:class:`~evoplan_cli.errors.InputError` line naming the file. The pydantic models of those files
derive from :class:`InputModel` and spell their numbers with the types below, so that a value that
is not a finite number is refused with its key (:func:`~evoplan_cli.errors.validation_error`):

- :data:`Real`: a finite number; an integer or a numeric string (YAML reads ``3e-4`` as one) is
  accepted, a boolean is not;
- :data:`Integer`: an integer (``2.0`` and ``"2"`` are 2), not a boolean and not ``2.5``;
- :data:`Seed`: an integer in [0, 2^32 - 1], what numpy, torch and OMPL all take;
- :data:`Interval` with :class:`Ordered`: a range ``[low, high]`` with ``low <= high``, in a unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, GetCoreSchemaHandler
from pydantic_core import PydanticCustomError, core_schema

from evoplan_cli.errors import InputError

#: The largest input file read (bytes): recipes, plant files and registries are a few kB.
MAX_INPUT_BYTES = 1 << 20
#: The largest seed (numpy, torch and OMPL all take 32-bit seeds).
SEED_MAX = 2**32 - 1


@dataclass(frozen=True)
class NotBoolean:
    """A number field's rule: ``true`` is not 1 (pydantic's lax numbers take booleans)."""

    kind: Literal["number", "integer"]

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return core_schema.no_info_before_validator_function(self.check, handler(source))

    def check(self, value: Any) -> Any:
        if isinstance(value, bool):
            raise PydanticCustomError(f"boolean_{self.kind}", f"must be a {self.kind}, not a boolean")
        return value


Real = Annotated[float, NotBoolean("number"), AllowInfNan(False)]
Integer = Annotated[int, NotBoolean("integer")]
Seed = Annotated[Integer, Field(ge=0, le=SEED_MAX)]
NonNegative = Annotated[Real, Field(ge=0)]
Interval = tuple[Real, Real]  # (low, high); give it an Ordered rule


class InputModel(BaseModel):
    """Base of every model of an input file: unknown keys are errors, values are immutable and
    finite, and each field's docstring is its description (``evoplan recipe keys`` prints it)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True)


@dataclass(frozen=True)
class Ordered:
    """The rule of an :data:`Interval`: ``minimum <= low <= high`` (``low < high`` with ``strict``), in ``unit``.

    ``Annotated[Interval, Ordered("kg")]`` is a mass range of at least 0 kg; ``minimum=None`` allows
    negative bounds.
    """

    unit: str
    strict: bool = False
    minimum: float | None = 0.0

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return core_schema.no_info_after_validator_function(self.check, handler(source))

    def check(self, value: tuple[float, float]) -> tuple[float, float]:
        low, high = value
        if (self.minimum is not None and low < self.minimum) or high < low or (self.strict and high == low):
            raise ValueError(f"must satisfy {self}, got [{low:g}, {high:g}]")
        return value

    def __str__(self) -> str:
        bound = f"{self.minimum:g} <= " if self.minimum is not None else ""
        return f"{bound}low {'<' if self.strict else '<='} high ({self.unit})"


def read_text(path: str | Path, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the input file ``path``; any problem is an :class:`InputError` naming it."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory, expected a file")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with path.open("rb") as file:
            data = file.read(max_bytes + 1)
    except OSError as e:
        raise InputError(f"{path}: cannot be read ({e.strerror or type(e).__name__})") from None
    if len(data) > max_bytes:
        raise InputError(f"{path}: larger than {max_bytes // 1024} kB, not an input file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not UTF-8 text (byte {e.start})") from None


def read_yaml(path: str | Path) -> dict:
    """Read a YAML mapping; any problem becomes an :class:`InputError` naming the file."""
    path = Path(path)
    text = read_text(path)
    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise InputError(f"{path}: malformed YAML (nested too deeply)") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise InputError(f"{path}:{where} malformed YAML ({getattr(e, 'problem', None) or e})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a YAML mapping at the top level")
    return data
