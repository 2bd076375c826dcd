"""Sweep cases: the parameters varied, their values, and the machine and seed of each case.

Grammar
-------
``vary=["PATH=V1,V2,..."]`` (``--vary``)
    the listed values of one parameter; each value is read as a TOML value (``8.9e7``,
    ``"4 rpm"``, ``[0, 45, 90]``; commas inside brackets or quotes do not split).
``vary=["PATH=START:STOP:N"]``
    ``N`` evenly spaced values from START to STOP inclusive (numbers; integers stay integers when
    every value is integral).

Several ``vary`` entries make the Cartesian grid; a cases CSV (``--cases``) gives an explicit list
instead (one column per parameter path, one row per case, cells read like ``vary`` values); both
together make the product. ``PATH`` is a machine-file path (``operation.speed_rpm``) or a
pseudo-parameter:

* ``mass-fraction`` - the center block's share of the cutterhead mass (a fraction, 0.4 = 40 %),
  keeping the cutterhead total at 64 000 kg [T5]; the splits share the rest equally.

Each case is seeded by :func:`case_seed`: 31 bits of SHA-256 of the base seed and the case's
sorted ``PATH=VALUE`` text, so a result does not depend on where or in which order it ran.
"""

from __future__ import annotations

import copy
import csv
import difflib
import hashlib
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tbmdyn.errors import InputError
from tbmdyn.files import read_input_text
from tbmdyn.machine.loader import apply_overrides, machine_data, parameter_paths, parse_value, validate_machine
from tbmdyn.machine.schema import Machine

__all__ = ["CUTTERHEAD_TOTAL_MASS", "MAX_CASES", "PSEUDO_PARAMETERS",
           "Case", "PseudoParameter", "build_cases", "case_machine",
           "case_seed", "check_path", "grid_cases", "make_case", "parse_vary", "read_cases_csv", "toml_value"]

CUTTERHEAD_TOTAL_MASS = 64_000.0
"""kg, the cutterhead of paper Table 5 (center block + four splits)."""
MAX_CASES = 100_000
"""Most cases one sweep takes (a grid, a cases file, or their product)."""
VARY = "vary"
"""What a bad ``vary`` text's error names (the CLI shows ``--vary``)."""

def toml_value(value: Any) -> str:
    """Canonical TOML text of a value (floats by ``repr``: exact and platform independent)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise InputError(f"cannot use a value of type {type(value).__name__}", source=VARY)


def _split_top(raw: str, sep: str) -> list[str]:
    """Split at ``sep`` outside brackets, braces and quotes."""
    parts, depth, quote, buf = [], 0, "", []
    for ch in raw:
        if quote:
            buf.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append("".join(buf))
            buf = []
            continue
        buf.append(ch)
    parts.append("".join(buf))
    return parts


@dataclass(frozen=True)
class PseudoParameter:
    """A named parameter that sets several machine values (e.g. ``mass-fraction``)."""

    name: str
    doc: str
    expand: Callable[[Any, Machine], list[tuple[str, Any]]]


def _mass_fraction(value: Any, base: Machine, total: float = CUTTERHEAD_TOTAL_MASS) -> list[tuple[str, Any]]:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"needs a number, got {value!r}", source=VARY, key="mass-fraction")
    f = float(value)
    if not 0.0 < f < 1.0:
        raise InputError(f"is the center block's share as a fraction in (0, 1) (0.4 = 40 %), got {f:g}",
                         source=VARY, key="mass-fraction")
    n = base.cutterhead.split_count
    if n < 1:
        raise InputError("needs at least one split (cutterhead.split_count)", source=VARY, key="mass-fraction")
    center = f * total
    split = (total - center) / n
    return [("cutterhead.center_mass", float(np.round(center, 9))),
            ("cutterhead.split_mass", float(np.round(split, 9)))]


PSEUDO_PARAMETERS = {
    "mass-fraction": PseudoParameter(
        "mass-fraction", "center block share of the 64 000 kg cutterhead [T5]; splits share the rest",
        _mass_fraction),
}


def check_path(path: str, source: str = VARY) -> None:
    """Unknown parameter paths -> InputError with a did-you-mean suggestion."""
    if path in PSEUDO_PARAMETERS:
        return
    known = parameter_paths()
    if path in known:
        return
    close = difflib.get_close_matches(path, known + list(PSEUDO_PARAMETERS), n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    raise InputError(f"unknown parameter{hint}", source=source, key=path)


def parse_vary(text: str) -> tuple[str, list[Any]]:
    """``PATH=V1,V2,...`` or ``PATH=START:STOP:N`` -> (path, values); bad syntax -> InputError."""
    path, sep, raw = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise InputError(f"expected PATH=V1,V2,... or PATH=START:STOP:N, got {text!r}", source=VARY)
    raw = raw.strip()
    if not raw:
        raise InputError("empty grid: no values given", source=VARY, key=path)
    pieces = _split_top(raw, ":")
    if len(pieces) > 1 and not raw.startswith(("[", "{", '"', "'")):
        if len(pieces) != 3:
            raise InputError(f"a range is START:STOP:N, got {raw!r}", source=VARY, key=path)
        start, stop, num = (parse_value(p) for p in pieces)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (start, stop)):
            raise InputError(f"range START and STOP must be numbers, got {raw!r}", source=VARY, key=path)
        if isinstance(num, bool) or not isinstance(num, int):
            raise InputError(f"range N must be an integer, got {pieces[2].strip()!r}", source=VARY, key=path)
        if num < 1:
            raise InputError(f"empty grid: N = {num} values", source=VARY, key=path)
        if num > MAX_CASES:
            raise InputError(f"N = {num} values, more than the {MAX_CASES} cases a sweep takes (use a smaller N)",
                             source=VARY, key=path)
        if num == 1 and start != stop:
            raise InputError("a range of N = 1 needs START = STOP", source=VARY, key=path)
        values = np.linspace(float(start), float(stop), num)
        if isinstance(start, int) and isinstance(stop, int) and np.all(values == np.round(values)):
            out: list[Any] = [int(v) for v in np.round(values)]
        else:
            out = [float(v) for v in values]
    else:
        items = [p.strip() for p in _split_top(raw, ",")]
        if len(items) > MAX_CASES:
            raise InputError(f"{len(items)} values, more than the {MAX_CASES} cases a sweep takes", source=VARY,
                             key=path)
        if any(not p for p in items):
            raise InputError(f"empty value in {raw!r}", source=VARY, key=path)
        out = [parse_value(p) for p in items]
    canon = [repr(float(v)) if isinstance(v, int | float) and not isinstance(v, bool) else toml_value(v)
             for v in out]
    if len(set(canon)) != len(canon):
        dup = next(c for c in canon if canon.count(c) > 1)
        raise InputError(f"value {dup} is listed twice", source=VARY, key=path)
    return path, out


@dataclass(frozen=True)
class Case:
    """One case: its coordinates (name -> value, in the sweep's parameter order) and overrides."""

    coords: tuple[tuple[str, Any], ...]
    overrides: tuple[str, ...]

    @property
    def key(self) -> str:
        """The case's identity: its sorted ``PATH=VALUE`` overrides."""
        return "; ".join(sorted(self.overrides))

    def coord(self, name: str) -> Any:
        return dict(self.coords)[name]


def make_case(params: Sequence[tuple[str, Any]], base: Machine) -> Case:
    """A case from (parameter, value) pairs; pseudo-parameters expand into machine values."""
    overrides: dict[str, str] = {}
    for name, value in params:
        pairs = PSEUDO_PARAMETERS[name].expand(value, base) if name in PSEUDO_PARAMETERS else [(name, value)]
        for path, v in pairs:
            overrides[path] = f"{path}={toml_value(v)}"
    return Case(coords=tuple((n, v) for n, v in params), overrides=tuple(overrides.values()))


def grid_cases(varies: Sequence[tuple[str, Sequence[Any]]], base: Machine) -> list[Case]:
    """The Cartesian product of ``(path, values)`` (first parameter slowest)."""
    names = [p for p, _ in varies]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise InputError("is varied twice", source=VARY, key=name)
        check_path(name)
        if len(varies[i][1]) == 0:
            raise InputError("empty grid: no values", source=VARY, key=name)
    _check_count(math.prod(len(v) for _, v in varies))
    return [make_case(list(zip(names, combo, strict=True)), base)
            for combo in itertools.product(*(v for _, v in varies))]


def _check_count(n: int) -> None:
    if n > MAX_CASES:
        raise InputError(f"the grid has {n} cases, more than the {MAX_CASES} a sweep takes (vary fewer values, "
                         "or split the sweep into several stores)", source=VARY)


def read_cases_csv(path: str | Path) -> tuple[list[str], list[list[Any]]]:
    """Columns (parameter paths) and rows of values of a ``--cases`` CSV file."""
    header, numbered = _read_cases_rows(path)
    return header, [values for _, values in numbered]


def _read_cases_rows(path: str | Path) -> tuple[list[str], list[tuple[int, list[Any]]]]:
    """Columns and ``(line number, values)`` rows of a cases CSV file."""
    p = Path(path)
    text = read_input_text(p, "cases CSV file", key="cases")
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1) if any(c.strip() for c in r)]
    if not rows:
        raise InputError("empty file: no header and no cases", source=str(p), key="cases")
    header = [h.strip() for h in rows[0][1]]
    if any(not h for h in header) or len(set(header)) != len(header):
        raise InputError("the header needs one distinct parameter path per column", source=str(p))
    for h in header:
        check_path(h, str(p))
    if len(rows) == 1:
        raise InputError("empty grid: the file lists no cases", source=str(p), key="cases")
    if len(rows) - 1 > MAX_CASES:
        raise InputError(f"lists {len(rows) - 1} cases, more than the {MAX_CASES} a sweep takes (split it into "
                         "several stores)", source=str(p), key="cases")
    values = []
    for i, row in rows[1:]:
        if len(row) != len(header):
            raise InputError(f"has {len(row)} cells, the header {len(header)}", source=str(p), key=f"line {i}")
        values.append((i, [parse_value(c) for c in row]))
    return header, values


def build_cases(base: Machine, vary: Sequence[str] = (), cases_file: str | Path | None = None) -> list[Case]:
    """Cases of ``vary`` texts and/or a cases CSV file (their product when both are given).

    Parameters
    ----------
    base : Machine
        The base machine (pseudo-parameters such as ``mass-fraction`` read it).
    vary : sequence of str
        ``PATH=V1,V2,...`` or ``PATH=START:STOP:N`` texts (the grammar above); several make the
        Cartesian grid, the first slowest.
    cases_file : str or Path, optional
        A CSV with one column per parameter path and one row per case.

    Returns
    -------
    list of Case
        Each with its coordinates and its ``PATH=VALUE`` overrides.

    Examples
    --------
    >>> from tbmdyn import load_machine
    >>> from tbmdyn.studies import build_cases
    >>> [c.key for c in build_cases(load_machine(), ["operation.speed_rpm=4,5"])]
    ['operation.speed_rpm=4', 'operation.speed_rpm=5']
    """
    if not vary and cases_file is None:
        raise InputError("nothing to vary: give vary PATH=VALUES or a cases CSV file", source=VARY)
    varies = [parse_vary(v) for v in vary]
    grid = grid_cases(varies, base) if varies else [Case((), ())]
    if cases_file is None:
        return grid
    header, rows = _read_cases_rows(cases_file)
    clash = set(header) & {p for p, _ in varies}
    if clash:
        raise InputError("is both in the cases file and in vary", source=VARY, key=sorted(clash)[0])
    _check_count(len(rows) * len(grid))
    out = []
    for lineno, row in rows:
        try:
            listed = make_case(list(zip(header, row, strict=True)), base)
            case_machine(base, listed.overrides)
        except InputError as exc:  # blame the file and its line, not vary
            key = f"line {lineno}" + (f": {exc.key}" if exc.key else "")
            raise InputError(exc.reason, source=str(cases_file), key=key) from None
        for g in grid:
            out.append(make_case([*listed.coords, *g.coords], base))
    keys = [c.key for c in out]
    if len(set(keys)) != len(keys):
        raise InputError("lists the same case twice", source=str(cases_file), key="cases")
    return out


def case_machine(base: Machine | dict[str, Any], overrides: Sequence[str], *, source: str = VARY) -> Machine:
    """The base machine (or its :func:`~tbmdyn.machine.loader.machine_data`) with a case's
    ``PATH=VALUE`` overrides, validated the way :func:`~tbmdyn.machine.loader.load_machine`
    validates; every error names ``source``."""
    data = copy.deepcopy(base if isinstance(base, dict) else machine_data(base))
    keys = apply_overrides(data, overrides, source=source)
    return validate_machine(data, source=source, set_paths=keys, set_source=source)


def case_seed(base_seed: int, case: Case | Sequence[str]) -> int:
    """Seed of a case: 31 bits of SHA-256 of the base seed and the sorted overrides (0 .. 2**31-1)."""
    overrides = case.overrides if isinstance(case, Case) else tuple(case)
    text = f"{int(base_seed)}\n" + "\n".join(sorted(overrides))
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:4], "little") & 0x7FFFFFFF
