"""`evoplan recipe keys`: every recipe key with its type, default, unit and description.

Generated from the pydantic models of :mod:`evoplan_cli.recipe` (field types and constraints, the
defaults, the attribute docstrings), so the listing is what the loader accepts and cannot drift from
it. A key is a dotted path (``train.lr``, ``scene.start.spread_m``), as for ``--set``; sections are
keys too, followed by theirs. The unit is the SI unit the key's name ends with (``_m``, ``_kg``, ...).
"""

from __future__ import annotations

import json
import types
import typing
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from annotated_types import Ge, Gt, Le, Lt, MaxLen, MinLen
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from evoplan_cli.errors import InputError
from evoplan_cli.inputs import Ordered
from evoplan_cli.recipe import Recipe

#: Unit of a key, from the suffix of its name (longest first).
UNITS = (
    ("_rad_s2", "rad/s^2"),
    ("_rad_s", "rad/s"),
    ("_rad", "rad"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_m", "m"),
    ("_s", "s"),
    ("_n", "N"),
)
REQUIRED = "(required)"
SECTION = "(section)"  # the default of a section: its keys' defaults


@dataclass(frozen=True)
class Key:
    """One recipe key: dotted path, type with its constraints, default (JSON), unit and description;
    ``required``: the key must be given whenever its section is (its default is the section's)."""

    path: str
    type: str
    default: Any
    unit: str
    doc: str
    required: bool = False


def unit_of(name: str) -> str:
    """The SI unit a key's name ends with (``time_limit_s`` -> ``s``), or ``""``."""
    return next((unit for suffix, unit in UNITS if name.endswith(suffix)), "")


def _constraints(metadata: list[Any]) -> list[str]:
    words = {Gt: "> {}", Ge: ">= {}", Lt: "< {}", Le: "<= {}"}
    parts = []
    for item in metadata:
        if isinstance(item, FieldInfo):
            parts += _constraints(item.metadata)
        elif type(item) in words:
            bound = getattr(item, type(item).__name__.lower())
            parts.append(words[type(item)].format(f"{bound:g}" if isinstance(bound, float) else bound))
        elif isinstance(item, MinLen):
            parts.append(f"(at least {item.min_length})")
        elif isinstance(item, MaxLen):
            parts.append(f"(at most {item.max_length})")
        elif isinstance(item, Ordered):
            parts.append(str(item))
    return parts


def type_text(annotation: Any, metadata: list[Any] = ()) -> str:  # type: ignore[assignment]
    """A readable type, e.g. ``number > 0``, ``[number, number] 0 <= low <= high (kg)``, ``free | level``."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return type_text(args[0], [*args[1:], *metadata])
    if origin in (typing.Union, types.UnionType):
        named = [type_text(a, metadata) for a in args if a is not type(None)]
        return " or ".join(named) + (" or null" if type(None) in args else "")
    if origin is Literal:
        text = " | ".join(str(a) for a in args)
    elif origin is tuple:
        text = "[" + ", ".join(type_text(a) for a in args) + "]"
    elif origin is list:
        text = f"list of {type_text(args[0])}"
    elif origin is dict:
        text = f"map of {type_text(args[0])} to {type_text(args[1])}"
    elif isinstance(annotation, type) and issubclass(annotation, BaseModel):
        text = "section"
    else:
        names = {float: "number", int: "integer", bool: "true | false", str: "string", Path: "path"}
        text = names.get(annotation, getattr(annotation, "__name__", str(annotation)))
    constraints = _constraints(list(metadata))
    return f"{text} {', '.join(constraints)}" if constraints else text


def _section(annotation: Any) -> type[BaseModel] | None:
    """The section model of a field (``Section`` or ``Section | None``), or None."""
    for candidate in (annotation, *typing.get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def _plain(value: Any) -> Any:
    """A default as JSON: tuples as lists, paths as strings, a section as its keys."""
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    return json.loads(json.dumps(value, default=str))


def _walk(model: type[BaseModel], prefix: str, defaults: BaseModel | None) -> typing.Iterator[Key]:
    for name, field in model.model_fields.items():
        if field.exclude:
            continue
        path = f"{prefix}{name}"
        if defaults is not None:
            default = getattr(defaults, name)
        else:
            default = REQUIRED if field.is_required() else field.get_default(call_default_factory=True)
        doc = " ".join((field.description or "").split())
        section = _section(field.annotation)
        if section is None:
            kind = type_text(field.annotation, field.metadata)
            yield Key(path, kind, _plain(default), unit_of(name), doc, field.is_required())
            continue
        yield Key(path, type_text(field.annotation), None if default is None else SECTION, "", doc)
        yield from _walk(section, f"{path}.", default if isinstance(default, BaseModel) else None)


def recipe_keys(section: str | None = None) -> list[Key]:
    """Every key of a recipe, or those of ``section`` (a dotted path: ``train``, ``scene.start``)."""
    keys = list(_walk(Recipe, "", Recipe()))
    if section is None:
        return keys
    chosen = [k for k in keys if k.path == section or k.path.startswith(f"{section}.")]
    if not chosen:
        top = ", ".join(k.path for k in keys if "." not in k.path)
        raise InputError(f"SECTION: no recipe key '{section}' (top-level keys: {top})")
    return chosen


def keys_json(keys: list[Key]) -> list[dict]:
    return [asdict(k) for k in keys]


def keys_text(keys: list[Key]) -> str:
    """Two lines per key: path, type, default and unit; then its description."""
    lines = []
    for key in keys:
        default = (
            ""
            if key.default == SECTION
            else f" = {key.default if key.default == REQUIRED else json.dumps(key.default)}"
        )
        unit = f"  [{key.unit}]" if key.unit else ""
        required = " (required in its section)" if key.required and key.default != REQUIRED else ""
        lines.append(f"{key.path}: {key.type}{default}{required}{unit}")
        if key.doc:
            lines.append(f"    {key.doc}")
    return "\n".join(lines)
