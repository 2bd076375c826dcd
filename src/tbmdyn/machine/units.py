"""Unit strings for machine-file values.

A dimensional value in a machine file is either a bare number, read in the field's SI unit
(the unit shown by ``tbmdyn params`` and in the file written by ``tbmdyn init``), or a string
``"<number> <unit>"`` such as ``"8.53 m"`` or ``"4.09e6 N*m/rad"``, converted to SI with its
dimension checked. Conversion uses :mod:`pint`, created lazily because most runs never need it.
"""

from __future__ import annotations

import functools
import re

_NUMBER = re.compile(r"^\s*[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?\s*$")


@functools.cache
def _registry():
    import pint

    return pint.UnitRegistry()


class UnitError(ValueError):
    """A value's unit is missing, unknown or of the wrong dimension."""


def parse_quantity(value: object, si_unit: str) -> float:
    """Return ``value`` in ``si_unit`` as a float.

    ``value`` may be an int/float (already in ``si_unit``) or a string with a number and a unit.
    A string without a unit is refused: it is ambiguous in a file where units may vary.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a value with a unit (e.g. '1 {si_unit}'), got {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise UnitError(f"expected a number or a value with a unit (e.g. '1 {si_unit}'), got {value!r}")
    text = value.strip()
    if _NUMBER.match(text):
        raise UnitError(
            f"missing unit in {value!r}: write e.g. '{text} {si_unit}', or a bare number for {si_unit}"
        )
    import pint

    ureg = _registry()
    try:
        quantity = ureg.Quantity(text)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, ValueError,
            AttributeError, TypeError, AssertionError) as exc:
        raise UnitError(f"cannot read {value!r} as a value with a unit ({exc})") from None
    if not isinstance(quantity, pint.Quantity) or isinstance(quantity.magnitude, str):
        raise UnitError(f"cannot read {value!r} as a value with a unit")
    try:
        return float(quantity.to(si_unit).magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(f"{value!r} is not convertible to {si_unit}") from None
