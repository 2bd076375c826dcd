"""Unit strings for machine-file values.

A dimensional value in a machine file is either a bare number, read in the field's SI unit
(the unit shown by ``tbmdyn params`` and in the file written by ``tbmdyn init``), or a string
``"<number> <unit>"`` such as ``"8.53 m"``, ``"4.09e6 N*m/rad"``, ``"5.6 rpm"`` or ``"26 deg"``,
converted with its dimension checked.

The string is parsed, never evaluated: one decimal number, then a unit made of unit names joined
by ``*``, ``/`` or spaces, each with an optional small integer power (``m^2``, ``m**2``, ``s^-1``)
and optional parentheses. Arithmetic (``"10**10**10 kg"``, ``"1/0 kg"``, ``"2*3 m"``) is refused.
Unit names come from :mod:`pint`, created lazily because most runs never need it.
"""

from __future__ import annotations

import functools
import math
import re

_NUMBER_TEXT = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d{1,4})?"
_NUMBER = re.compile(rf"^\s*{_NUMBER_TEXT}\s*$")
_VALUE = re.compile(rf"^\s*(?P<number>{_NUMBER_TEXT})\s*(?P<unit>\S.*?)\s*$")
_TOKEN = re.compile(r"\s*(?:(?P<name>[^\W\d][\w°µΩ]*|[°µΩ%][\w°µΩ]*)|(?P<power>(?:\^|\*\*)\s*(?P<exp>[-+]?\d+))"
                    r"|(?P<op>[*/·])|(?P<paren>[()])|(?P<one>1(?=\s*/)))")
MAX_POWER = 12
MAX_UNIT_CHARS = 64


@functools.cache
def _registry():
    import pint

    return pint.UnitRegistry()


class UnitError(ValueError):
    """A value's unit is missing, unknown or of the wrong dimension."""


def check_unit_text(unit: str) -> str:
    """``unit`` if it is a product of unit names with small integer powers, else UnitError."""
    if len(unit) > MAX_UNIT_CHARS:
        raise UnitError(f"unit {unit[:20]!r}... is longer than {MAX_UNIT_CHARS} characters")
    pos, depth, last = 0, 0, "op"
    while pos < len(unit):
        m = _TOKEN.match(unit, pos)
        if m is None or m.end() == pos:
            raise UnitError(f"cannot read {unit!r} as a unit (write a number and a unit, e.g. '17.4 t'; "
                            "arithmetic is not evaluated)")
        if m.group("power"):
            if last not in ("name", "paren)"):
                raise UnitError(f"a power in {unit!r} must follow a unit name")
            if abs(int(m.group("exp"))) > MAX_POWER:
                raise UnitError(f"power {m.group('exp')} in {unit!r} is out of range (|power| <= {MAX_POWER})")
            last = "power"
        elif m.group("paren"):
            depth += 1 if m.group("paren") == "(" else -1
            if depth < 0:
                raise UnitError(f"unbalanced parentheses in {unit!r}")
            last = "paren" + m.group("paren")
        elif m.group("op"):
            last = "op"
        else:
            last = "name"
        pos = m.end()
    if depth:
        raise UnitError(f"unbalanced parentheses in {unit!r}")
    return unit


def parse_quantity(value: object, si_unit: str) -> float:
    """Return ``value`` in ``si_unit`` as a float.

    ``value`` may be an int/float (already in ``si_unit``) or a string with a number and a unit.
    A string without a unit is refused: it is ambiguous in a file where units may vary.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a value with a unit (e.g. '1 {si_unit}'), got {value!r}")
    if isinstance(value, int):
        if abs(value) > 10**300:
            raise UnitError(f"{str(value)[:12]}... ({len(str(abs(value)))} digits) is out of range")
        return float(value)
    if isinstance(value, float):
        return value
    if not isinstance(value, str):
        raise UnitError(f"expected a number or a value with a unit (e.g. '1 {si_unit}'), got {value!r}")
    text = value.strip()
    if _NUMBER.match(text):
        raise UnitError(
            f"missing unit in {value!r}: write e.g. '{text} {si_unit}', or a bare number for {si_unit}"
        )
    m = _VALUE.match(text)
    if m is None and re.match(r"^[-+]?(inf|infinity|nan)\b", text, re.IGNORECASE):
        raise UnitError(f"{value!r} is not a finite number")
    if m is None:
        raise UnitError(f"cannot read {value!r} as a number and a unit (e.g. '17.4 t'; arithmetic is not "
                        "evaluated)")
    if not re.match(r"[^\W\d]|[(°µΩ%]|1\s*/", m.group("unit")):
        raise UnitError(f"cannot read {value!r} as a number and a unit (e.g. '17.4 t'; arithmetic is not "
                        "evaluated)")
    magnitude = float(m.group("number"))
    if not math.isfinite(magnitude):
        raise UnitError(f"{m.group('number')} in {value!r} is not a finite number")
    unit_text = check_unit_text(m.group("unit"))
    import pint

    ureg = _registry()
    try:
        units = ureg.parse_units(unit_text.replace("·", "*"))
        result = (magnitude * units).to(si_unit).magnitude
    except pint.errors.DimensionalityError:
        raise UnitError(f"{value!r} is not convertible to {si_unit}") from None
    except (pint.errors.PintError, ValueError, AttributeError, TypeError, AssertionError, KeyError,
            ArithmeticError, SyntaxError) as exc:
        reason = " ".join(str(exc).split())[:120]
        raise UnitError(f"cannot read {value!r} as a value with a unit ({reason})") from None
    try:
        out = float(result)
    except (TypeError, ValueError, OverflowError):
        raise UnitError(f"cannot read {value!r} as a value with a unit") from None
    if not math.isfinite(out):
        raise UnitError(f"{value!r} is out of range in {si_unit}")
    return out
