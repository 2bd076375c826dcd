"""Building blocks of the machine schema: quantities with units and parameters with provenance.

Every parameter of the machine file is declared with :func:`param`, which records its default,
its provenance tag (docs/model.md conventions: ``[T1]`` paper Table 1, ``[§3.1]`` paper section,
``[lit: ...]``, ``[derived: formula]``, ``[assumed]``, ``[calibrated: ...]``) and a one-line doc.
Dimensional parameters use :func:`quantity` types, which carry their SI unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

from tbmdyn.machine.units import parse_quantity


@dataclass(frozen=True)
class SIUnit:
    """Annotation marker: the SI unit a quantity field is stored in."""

    unit: str


def _to_si(unit: str, optional: bool):
    def convert(value: Any) -> Any:
        if optional and (value is None or (isinstance(value, str) and value.strip() in ("auto", "derived"))):
            return None
        return parse_quantity(value, unit)

    return convert


def quantity(unit: str) -> Any:
    """A float field stored in ``unit``; accepts a bare number or a string with a unit."""
    return Annotated[float, SIUnit(unit), BeforeValidator(_to_si(unit, optional=False))]


def optional_quantity(unit: str) -> Any:
    """Like :func:`quantity`, but absent (``None``, or ``"auto"``) means derived from others."""
    return Annotated[float | None, SIUnit(unit), BeforeValidator(_to_si(unit, optional=True))]


Mass = quantity("kg")
Length = quantity("m")
Stiffness = quantity("N/m")
TorsionalStiffness = quantity("N*m/rad")
Inertia = quantity("kg*m^2")
Stress = quantity("Pa")
Duration = quantity("s")
Power = quantity("W")
Force = quantity("N")
OptionalForce = optional_quantity("N")
Displacement = quantity("m")
OptionalInertia = optional_quantity("kg*m^2")


def param(default: Any, provenance: str, doc: str, **constraints: Any) -> Any:
    """A schema field with a default, its provenance tag and a one-line description."""
    return Field(default, description=doc, json_schema_extra={"provenance": provenance}, **constraints)


class Section(BaseModel):
    """Base of every machine-file section: unknown keys are errors, assignments re-validate,
    numbers must be finite (``inf``/``nan`` are refused)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)
