"""The object registry of a depalletizing cell (paper Fig. 1, Fig. 3 Phase 2).

Objects whose weight is known and whose speed is tuned on the cell's own motions (``evoplan registry
tune``: the slowest uniform override any shift transfer needs); every other object on the pallet is
unknown and gets the learned policy. Validated like recipes (unknown keys, wrong types,
out-of-range values: one line naming the file and key).

    objects:
      - name: detergent-case
        mass_kg: 4.2
        com_offset_m: [0.0, 0.01, 0.0]   # optional
        acceleration_override: 0.421     # the tuned uniform acceleration scale, (0, 1]
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, ValidationError, field_validator

from evoplan_cli.errors import validation_error
from evoplan_cli.inputs import InputModel, Real, read_yaml
from evoplan_cli.plant import Payload


class RegisteredObject(InputModel):
    """An object whose weight is known and whose speed is tuned (``evoplan registry tune``)."""

    name: str = Field(min_length=1)
    """Unique name of the object."""
    mass_kg: Real = Field(ge=0)
    """Mass of the object, kg (within the plant's payload definition, ``mass_range_kg``)."""
    com_offset_m: tuple[Real, Real, Real] = (0.0, 0.0, 0.0)
    """Centre-of-mass offset from the object's geometric centre, m (sensor frame)."""
    acceleration_override: Real = Field(gt=0, le=1)
    """The tuned uniform acceleration scale, (0, 1]."""

    @property
    def payload(self) -> Payload:
        return Payload(self.mass_kg, self.com_offset_m)


class Registry(InputModel):
    """The registered objects of a cell."""

    objects: list[RegisteredObject] = Field(min_length=1)

    @field_validator("objects")
    @classmethod
    def _unique(cls, v: list[RegisteredObject]) -> list[RegisteredObject]:
        names = [o.name for o in v]
        if len(set(names)) != len(names):
            raise ValueError("object names must be unique")
        return v


def load_registry(path: str | Path) -> Registry:
    path = Path(path)
    data = read_yaml(path)
    try:
        return Registry.model_validate(data)
    except ValidationError as e:
        raise validation_error(e, path) from None


__all__ = ["RegisteredObject", "Registry", "load_registry"]
